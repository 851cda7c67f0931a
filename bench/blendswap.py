"""render-blendswap throughput: pairs per minute with the command's defaults against Blender's own
defaults (--scene-settings: the demo .blend keeps Cycles' factory sampling, 4096 adaptive samples
with denoising, 12 bounces), same pairs, same machine, one demo room, 128 x 96 by default (the
baseline takes minutes per view at 256 x 192 on 2 cores), in this process.

    .venv/bin/python bench/blendswap.py [--pairs 1] [--size 128x96]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

# bench/ holds a render.py of its own: keep this folder off the path so "render" is the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from demon_data.cli import main  # noqa: E402


def timed_run(scenes: Path, out: Path, pairs: int, size: str, *extra) -> float:
    start = time.perf_counter()
    status = main(["render-blendswap", "--scenes", str(scenes), "--annotations", str(scenes / "annotations"),
                   "--out", str(out), "--n", str(pairs), "--size", size, "--workers", "0", "--quiet", *extra])
    if status != 0:
        raise SystemExit(f"render-blendswap failed ({status})")
    return time.perf_counter() - start


def measure(quick: bool = True, pairs: int = 1, size: str | None = None) -> list[dict]:
    """Pairs per minute, ours and the baseline, in one call (quick: 64 x 48; else 128 x 96)."""
    import importlib.util

    if importlib.util.find_spec("bpy") is None:
        raise ImportError("bpy is not installed")
    size = size or ("64x48" if quick else "128x96")
    with tempfile.TemporaryDirectory() as directory:
        scenes = Path(directory) / "scenes"
        assert main(["make-demo-scenes", "--out", str(scenes), "--rooms", "kitchen", "--quiet"]) == 0
        ours = timed_run(scenes, Path(directory) / "ours", pairs, size)
        baseline = timed_run(scenes, Path(directory) / "baseline", pairs, size, "--scene-settings")
    return [{"stage": f"render-blendswap pairs/min at {size} (vs Blender's default Cycles settings)",
             "ours": 60 * pairs / ours, "baseline": 60 * pairs / baseline}]


def run() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=1)
    parser.add_argument("--size", default="128x96")
    args = parser.parse_args()
    row = measure(quick=False, pairs=args.pairs, size=args.size)[0]
    print(f"{row['stage']}: ours {row['ours']:.2f}, baseline {row['baseline']:.2f}, "
          f"ratio {row['ours'] / row['baseline']:.1f}x")


if __name__ == "__main__":
    run()
