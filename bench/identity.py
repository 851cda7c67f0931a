"""Same seeds, same bytes: every writer's shards made by one checkout, hashed, and compared with
another's (a restructuring must leave every output byte-identical).

    python bench/identity.py --repo ../base --out /tmp/before      # the checkout before a change
    python bench/identity.py --out /tmp/after --against /tmp/before/hashes.json

The runs are the registered writers' examples (``Writer.examples``, declared with each writer
in its job module), on the inputs ``tests/writer_examples.py`` makes (synthetic SUN3D and TUM
videos, real TUM frames in the SUN3D, TUM, 7-Scenes and ScanNet layouts, a COLMAP
reconstruction, NYU files and DeMoN h5 files) once under ``--inputs`` by this checkout, so
both runs read the same files. Each writer runs as ``python -m demon_data`` from ``--repo``.
Exit 1 naming every writer whose shards differ.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent
sys.path[0] = str(HERE)  # bench/render.py would shadow the package render
sys.path.insert(1, str(HERE / "tests"))
SMALL = ["--workers", "0", "--quiet"]


def writers(inputs: Path) -> dict[str, list[str]]:
    """Each registered writer's example runs (``Writer.examples``), by name: their commands
    without ``--out``."""
    from realdata import TUM_ROOT

    from demon_data.writers import all_writers

    return {example.name: example.command(inputs, TUM_ROOT.resolve())
            for writer in all_writers() for example in writer.examples if example.runs_on(inputs)}


def shard_hashes(directory: Path) -> dict[str, str]:
    return {path.name: hashlib.sha256(path.read_bytes()).hexdigest() for path in sorted(directory.glob("*.tar"))}


def run(repo: Path, inputs: Path, out: Path, only: list[str] | None) -> dict:
    environment = {**os.environ, "PYTHONPATH": str(repo)}
    if not (inputs / "scenes").is_dir():
        subprocess.run([sys.executable, "-m", "demon_data", "make-demo-scenes", "--out", str(inputs / "scenes"),
                        "--rooms", "kitchen", "--quiet"], cwd=repo, env=environment, check=True)
    results = {}
    for name, argv in writers(inputs).items():
        if only and name not in only:
            continue
        target = out / name
        started = time.time()
        process = subprocess.run([sys.executable, "-m", "demon_data", *argv, *SMALL, "--out", str(target)],
                                 cwd=repo, env=environment, capture_output=True, text=True)
        hashes = shard_hashes(target) if target.is_dir() else {}
        results[name] = {"status": process.returncode, "shards": hashes}
        print(f"{name}: exit {process.returncode}, {len(hashes)} shards, {time.time() - started:.0f} s", flush=True)
        if process.returncode:
            print("   ", (process.stderr or process.stdout).strip().splitlines()[-1:], flush=True)
    return results


def differences(now: dict, before: dict) -> list[str]:
    return [name for name in sorted(set(now) & set(before)) if now[name] != before[name]]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repo", type=Path, default=HERE, help="the checkout whose writers run (default: this one)")
    parser.add_argument("--inputs", type=Path, default=Path("/tmp/demon-identity-inputs"),
                        help="where the inputs are made once (default /tmp/demon-identity-inputs)")
    parser.add_argument("--out", type=Path, required=True, help="folder of the outputs and hashes.json")
    parser.add_argument("--against", type=Path, help="hashes.json of another checkout to compare with")
    parser.add_argument("--only", nargs="+", help="writers to run (default: all)")
    args = parser.parse_args(argv)
    from writer_examples import make_inputs

    make_inputs(args.inputs)
    results = run(args.repo.resolve(), args.inputs, args.out, args.only)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "hashes.json").write_text(json.dumps(results, indent=1))
    if args.against is None:
        return 0
    changed = differences(results, json.loads(args.against.read_text()))
    print("identical" if not changed else f"differ: {', '.join(changed)}")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
