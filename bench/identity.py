"""Same seeds, same bytes: every writer's shards made by one checkout, hashed, and compared with
another's (a restructuring must leave every output byte-identical).

    python bench/identity.py --repo ../base --out /tmp/before      # the checkout before a change
    python bench/identity.py --out /tmp/after --against /tmp/before/hashes.json

The inputs (synthetic SUN3D and TUM videos, real TUM frames in the SUN3D, TUM, 7-Scenes and
ScanNet layouts, a COLMAP reconstruction, NYU files and DeMoN h5 files) are made once under
``--inputs`` by this checkout, so both runs read the same files. Each writer runs as
``python -m demon_data`` from ``--repo``. Exit 1 naming every writer whose shards differ.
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
REAL_TUM = HERE.parent / "shared" / "realdata" / "tum"
SMALL = ["--workers", "0", "--quiet"]
VIDEO = ["--size", "64x48", "--stride", "3", "--window", "8", "--seed", "1"]
REAL = ["--size", "64x48"]


def _real_frames():
    """The usable frames of the real TUM folder, undistorted, with their poses."""
    import numpy as np

    from demon_data.sources import tum

    root = REAL_TUM
    sequence = tum.read_sequence(str(root), tum.list_sequences(str(root))[0])
    frames = [frame for frame in sequence.frames if frame.usable]
    images, depths = zip(*(sequence.load(frame) for frame in frames))
    R = np.stack([frame.R for frame in frames])
    t = np.stack([frame.t for frame in frames])
    return sequence.K, list(images), list(depths), R, t, sequence.size


def make_inputs(base: Path) -> None:
    sys.path.insert(0, str(HERE / "tests"))
    from faults import make_inputs as fault_inputs
    from test_colmap_filter import write_reconstruction
    from test_nyu_select import rgb, texture, write_labeled, write_raw_scene

    from demon_data.sources import scannet, sevenscenes, sun3d, tum

    import numpy as np

    fault_inputs(base)
    write_reconstruction(base / "colmap")
    frames = [rgb(texture(3), shift) for shift in (-9.0, 0.0, 0.0, 0.5, 4.0, 9.0)]
    names = write_raw_scene(str(base / "nyu-raw" / "bedroom_0001a"), frames)
    rng = np.random.default_rng(0)
    height, width = frames[0].shape[:2]
    depths = rng.uniform(0.5, 9.0, (2, height, width)).astype(np.float32)
    write_labeled(str(base / "nyu_depth_v2_labeled.mat"), [rgb(texture(5)), rgb(texture(6))], depths, depths,
                  [f"bedroom_0001a/{names[1]}", f"bedroom_0001a/{names[4]}"], ["bedroom_0001"] * 2)
    if REAL_TUM.is_dir():
        K, images, depths, R, t, size = _real_frames()
        sun3d.write_sequence(str(base / "real-sun3d"), "real/tum", images, depths, K, R, t)
        tum.write_sequence(str(base / "real-tum"), "rgbd_dataset_freiburg1_real", images, depths, R, t)
        sevenscenes.write_sequence(str(base / "real-7scenes"), "real/seq-01", images, depths, R, t, K=K)
        scannet.write_sequence(str(base / "real-scannet"), "scene0000_00", images, depths, R, t, K, K, size)
    (base / "done").write_text("")


def writers(inputs: Path) -> dict[str, list[str]]:
    """Each writer's command (without ``--out``), pairs and N views."""
    scenes11 = ["render-scenes11", "--n", "4", "--seed", "8", "--size", "64x48", "--samples", "2",
                "--pairs-per-scene", "2", "--samples-per-shard", "2"]
    blendswap = ["render-blendswap", "--scenes", str(inputs / "scenes"), "--annotations",
                 str(inputs / "scenes" / "annotations"), "--n", "4", "--pairs-per-scene", "4", "--pairs-per-unit",
                 "2", "--samples-per-shard", "2", "--size", "64x48", "--samples", "1", "--seed", "3"]
    dense = inputs / "colmap" / "plane-scene" / "dense"
    colmap = ["filter-colmap", "--model", str(dense / "sparse"), "--images", str(dense / "images"), "--depth",
              str(dense / "stereo" / "depth_maps"), "--size", "64x48"]
    commands = {
        "synth": ["synth", "--n", "12", "--seed", "4", "--size", "64x48", "--pairs-per-scene", "2",
                  "--samples-per-shard", "4"],
        "synth-views3": ["synth", "--n", "6", "--seed", "4", "--size", "64x48", "--pairs-per-scene", "2",
                         "--views", "3", "--depth-all"],
        "scenes11-cycles": scenes11,
        "scenes11-cycles-views3": [*scenes11, "--views", "3"],
        "scenes11-workbench": [*scenes11, "--engine", "workbench"],
        "blendswap": blendswap,
        "blendswap-views3": [*blendswap, "--views", "3", "--depth-all"],
        "filter-sun3d": ["filter-sun3d", "--root", str(inputs / "sun3d"), *VIDEO],
        "filter-rgbd": ["filter-rgbd", "--root", str(inputs / "tum"), *VIDEO],
        "filter-colmap": colmap,
        "filter-colmap-views3": [*colmap, "--views", "3"],
        "select-nyu": ["select-nyu", "--labeled", str(inputs / "nyu_depth_v2_labeled.mat"), "--raw",
                       str(inputs / "nyu-raw"), "--samples-per-shard", "1"],
        "import-h5": ["import-h5", str(inputs / "sun3d_train.h5"), str(inputs / "rgbd_train.h5"),
                      "--samples-per-shard", "32"],
    }
    if (inputs / "real-tum").is_dir():
        commands.update({
            "real-filter-rgbd": ["filter-rgbd", "--root", str(inputs / "real-tum"), *REAL],
            "real-filter-rgbd-views3": ["filter-rgbd", "--root", str(inputs / "real-tum"), *REAL, "--views", "3"],
            "real-filter-sun3d": ["filter-sun3d", "--root", str(inputs / "real-sun3d"), *REAL],
            "real-filter-7scenes": ["filter-7scenes", "--root", str(inputs / "real-7scenes"), *REAL],
            "real-filter-scannet": ["filter-scannet", "--root", str(inputs / "real-scannet"), *REAL],
            "real-filter-rgbd-native": ["filter-rgbd", "--root", str(REAL_TUM), "--size", "native", "--stride", "4",
                                        "--window", "8"],
        })
    return commands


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
    if not (args.inputs / "done").exists():
        args.inputs.mkdir(parents=True, exist_ok=True)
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
