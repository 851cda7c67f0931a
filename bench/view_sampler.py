"""The train-time view sampler's items per second against what the trainer consumes, one run.

    .venv/bin/python bench/view_sampler.py [--shards SCENES] [--size 256x192] [--batch 8] [--views 2]

Without --shards it writes scenes first: of the real TUM recording (``../shared/realdata/tum``,
``filter-rgbd --scene-views 32`` at --size) where it is there, else of two synthetic videos.
Measured in one process, one torch thread per stage as a DataLoader worker has: the plain
sampler (:class:`demon_data.view_sampler.ViewSampler`, items of --views views decoded), the
trainer's scene stream (pairs resampled to --size and augmented, in batches), and then, in a
fresh process, a training step of the compact DeMoN at --size and --batch (bench/train.py's
joint step): the samples per second the trainer consumes. The goal: the sampler at least 10x
the trainer.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from demon_data.cli import OneLineErrorParser  # noqa: E402
from demon_data.commands.common import bounded, count  # noqa: E402
from demon_data.errors import InputError, exit_on_bad_input  # noqa: E402

TUM = ROOT / ".." / "shared" / "realdata" / "tum"


def _train_bench():
    spec = importlib.util.spec_from_file_location("bench_train", Path(__file__).with_name("train.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def write_scenes(out: str, size: str) -> str:
    """Scenes to sample from: the real TUM recording's where present, else synthetic video's."""
    if (TUM / "rgbd_dataset_freiburg1_rpy").is_dir():
        argv = ["filter-rgbd", "--root", str(TUM), "--scene-views", "32"]
    else:
        from demon_data.sources import sun3d
        from demon_data.synth import video

        for seed, name in enumerate(("room/take", "hall/take")):
            K, images, depths, R, t = video.video_with_faults(48, (320, 240), step=0.02, seed=seed)
            sun3d.write_sequence(f"{out}/sun3d", name, images, depths, K, R, t)
        argv = ["filter-sun3d", "--root", f"{out}/sun3d", "--scene-views", "16"]
    command = [sys.executable, "-m", "demon_data.cli", *argv, "--size", size, "--out", f"{out}/scenes", "--quiet"]
    result = subprocess.run(command, capture_output=True, text=True, cwd=ROOT)
    if result.returncode:
        raise InputError(f"writing scenes: {(result.stderr.strip().splitlines() or ['failed'])[-1]}")
    return f"{out}/scenes"


def _rate(items, count: int) -> float:
    next(items)
    start = time.perf_counter()
    for _ in range(count):
        next(items)
    return count / (time.perf_counter() - start)


def sampler_rates(shards: str, size, batch: int, views: int, items: int) -> dict:
    """Items per second of the plain sampler and samples per second of the trainer's scene stream."""
    import torch

    from demon_data.shards.reader import resolve_shards
    from demon_data.view_limits import ViewLimits
    from demon_data.view_sampler import ViewSampler, read_scenes
    from demon_model.scene_stream import ScenePairStream

    torch.set_num_threads(1)
    scenes = read_scenes(resolve_shards(shards))
    plain = _rate(ViewSampler(scenes, ViewLimits(), views).items(seed=0), items)
    stream = ScenePairStream(ViewSampler(scenes, ViewLimits(), 2), batch, size)
    batches = _rate(iter(stream), max(1, items // batch))
    return {"scenes": len(scenes), "plain": plain, "stream": batches * batch}


def measure(quick: bool = True, shards: str | None = None, size_text: str = "256x192", batch: int = 8,
            views: int = 2) -> list[dict]:
    """Rows for bench/run.py: the sampler and the scene stream against the trainer's consumption."""
    from demon_model.data import network_size

    size = network_size(size_text)
    with tempfile.TemporaryDirectory() as tmp:
        shards = shards or write_scenes(tmp, size_text)
        rates = sampler_rates(shards, size, batch, views, 40 if quick else 200)
        trained, _, _, _ = _train_bench().train_rate(shards, size, batch, 2 if quick else 3, 0.25)
    return [
        {"stage": f"view sampler, {views}-view items/s, 1 process (vs what the compact model trains on at "
                  f"{size_text} batch {batch})", "ours": rates["plain"], "baseline": trained},
        {"stage": f"scene pair stream {size_text} samples/s, 1 process (vs what the compact model trains on)",
         "ours": rates["stream"], "baseline": trained},
    ]


if __name__ == "__main__":
    parser = OneLineErrorParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--shards", help="scene shards (default: written first, see above)")
    parser.add_argument("--size", default="256x192", help="network input WxH (default 256x192)")
    parser.add_argument("--batch", type=count, default=8, help="training batch (default 8)")
    parser.add_argument("--views", type=bounded(int, 2), default=2, help="views per sampler item (default 2)")
    parser.add_argument("--full", action="store_true", help="200 items instead of 40, 3 training steps instead of 2")
    arguments = parser.parse_args()
    with exit_on_bad_input(Path(__file__).name):
        rows = measure(not arguments.full, arguments.shards, arguments.size, arguments.batch, arguments.views)
    for row in rows:
        print(f"{row['stage']}: {row['ours']:.1f} against {row['baseline']:.2f} ({row['ours'] / row['baseline']:.1f}x)")
