"""What the fault tests compare: shard bytes, manifest entries, leftovers."""

import json
from pathlib import Path


def tars(directory: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted(Path(directory).glob("*.tar"))}


def shard_entries(directory: Path) -> list[dict]:
    """The manifest's shard entries without their (run-dependent) timings."""
    shards = json.loads((Path(directory) / "manifest.json").read_text())["shards"]
    return [{key: value for key, value in shard.items() if key != "timings"} for shard in shards]


def leftovers(directory: Path) -> list[str]:
    """Temporary files an interrupted write leaves (shard ``.part``, manifest ``.tmp``)."""
    return sorted(path.name for path in Path(directory).iterdir() if path.name.endswith((".part", ".tmp")))


def same_output(a: Path, b: Path) -> bool:
    """Byte-identical shards and manifest shard entries, complete manifests, no leftovers."""
    complete = all(json.loads((Path(d) / "manifest.json").read_text())["complete"] for d in (a, b))
    return complete and tars(a) == tars(b) and shard_entries(a) == shard_entries(b) and not leftovers(a) + leftovers(b)
