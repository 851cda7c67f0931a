"""Writing one shard atomically and reproducibly.

A shard is written under a temporary ``*.tar.<pid>-<random>.part`` name and renamed when complete; tar members carry a fixed
mtime, owner and order, so the same records always give the same bytes.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import webdataset as wds

from ..hashing import sha256_of
from .atomic import atomic_file, remove_temporaries

FIXED_MTIME = 0
OWNER = "demon"
PART_SUFFIX = ".part"


def shard_name(name: str, split: str, index: int) -> str:
    return f"{name}-{split}-{index:06d}.tar"


def write_shard(path: Path, records: list[dict]) -> dict:
    """Write ``records`` (``Sample.encode()`` dicts) to ``path``; return its size and hash.

    The data is flushed to disk under the ``.part`` name before the rename, so a shard that
    exists under its final name is always complete.
    """
    path = Path(path)
    with atomic_file(path, PART_SUFFIX, "wb") as file:
        sink = wds.TarWriter(file, user=OWNER, group=OWNER, mtime=FIXED_MTIME, format="PAX_FORMAT", encoder=False)
        try:
            for record in records:
                sink.write(record)
        except BaseException:
            # Close the tar stream while its file is still open: left to the garbage collector,
            # it would flush its buffer into the closed file and print a stray traceback.
            with contextlib.suppress(OSError, ValueError):
                sink.close()
            raise
        sink.close()
    return {"samples": len(records), "bytes": path.stat().st_size, "sha256": sha256_of(path)}


def remove_partial_shards(directory: Path, names: list[str]) -> None:
    """Delete ``.part`` leftovers of an interrupted run for the given shard names."""
    for name in names:
        remove_temporaries(Path(directory) / name, PART_SUFFIX)
