"""Benchmark of ``render-scenes11``: pairs per minute, time per stage, image quality, baseline.

Run: ``.venv/bin/python bench/render.py`` (about 10 minutes on 2 cores). It prints

- pairs/min at 256 x 192 with Cycles (default settings) and Workbench, through the real
  executor (``--workers`` processes, one render thread each), with the time per stage;
- the fixed cost per Cycles render (scene sync, BVH, EXR write), measured as a 1-sample
  render of the same view, so that "path tracing" = render - fixed;
- PSNR of the Cycles images against a ``--reference-samples`` render of the same views;
- a straightforward baseline on ``--baseline-pairs`` pairs: one fresh Blender scene per pair,
  Blender's default render settings at the same size (Cycles), and the ratio to it;
- with ``--memory-scenes N``: a worker's resident memory over N tiny scenes (64 x 48, 1 sample).
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

# This file is bench/render.py: keep its folder off the path so "render" is the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402
import torch  # noqa: E402

from demon_data.cli import build_parser  # noqa: E402
from demon_data.commands.render_scenes11 import job, job_params  # noqa: E402
from demon_data.executors import run_job, unit_rng  # noqa: E402
from demon_data.scenes import RenderSettings  # noqa: E402
from demon_data.scenes.cameras import CameraSampler  # noqa: E402
from demon_data.scenes.scenes11 import SceneOptions, sample_scene  # noqa: E402
from demon_data.shards.reader import iter_pair_samples  # noqa: E402
from render.worker import sample_unit  # noqa: E402


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float(10 * np.log10(255.0**2 / mse))


def run_command(out: Path, pairs: int, pairs_per_scene: int, workers: int, *options):
    args = build_parser().parse_args(
        ["render-scenes11", "--n", str(pairs), "--out", str(out), "--pairs-per-scene", str(pairs_per_scene), *options]
    )
    params = job_params(args)
    cpu_before = _cpu_seconds()
    start = time.perf_counter()
    report = run_job(job(params, 256), out, workers=workers, progress=False)
    seconds = time.perf_counter() - start
    return params, report, seconds, _cpu_seconds() - cpu_before


def _cpu_seconds() -> float:
    """CPU time of this process and its finished children (the pool's workers, once joined)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def print_run(name, report, seconds, cpu, cores):
    rate = 60 * report.samples / seconds
    worker = sum(report.timings.values())
    render = report.timings.get("render", 0.0)
    print(f"{name}: {report.samples} pairs in {seconds:.1f} s wall = {rate:.1f} pairs/min "
          f"(load average {os.getloadavg()[0]:.1f}); {cpu / report.samples:.2f} CPU s per pair, "
          f"i.e. {60 * cores * report.samples / cpu:.1f} pairs/min on {cores} idle cores")
    print("  worker seconds per stage: " + ", ".join(f"{k} {v:.1f}" for k, v in report.timings.items()))
    print(f"  outside Blender's rendering: {100 * (1 - render / max(worker, 1e-9)):.1f} % of worker time")
    print("  " + ", ".join(f"{k} {v}" for k, v in report.counters.items()))
    return rate, cpu / report.samples


def render_in_process(scene, cameras, settings):
    from render.worker import render_description

    timings = {}
    views = render_description(scene, cameras, settings, timings)
    return views, timings["render"]


def baseline(scene, pairs, width, height, threads):
    """One fresh Blender scene per pair with Blender's default render settings (Cycles)."""
    from render import blender_render, blender_state, exr

    start = time.perf_counter()
    views = []
    with tempfile.TemporaryDirectory() as directory:
        for pair in pairs:
            state = blender_state.build_scene(scene)
            blender_render.configure_output(state, width, height)
            state.render.threads_mode = "FIXED"  # same cores as our run, all else default
            state.render.threads = threads
            cameras = [pair.camera1, pair.camera2]
            paths = blender_render.render_views(state, cameras, RenderSettings(), directory)
            views += [exr.read_render(p, c) for p, c in zip(paths, cameras)]
    return views, time.perf_counter() - start


def memory_over_scenes(count: int) -> list[tuple[int, float]]:
    """Resident memory (MB) of this process while it builds and renders ``count`` tiny scenes."""
    from render.worker import render_description

    settings = RenderSettings(samples=1, threads=1)
    readings = []
    for index in range(count):
        rng = unit_rng(1, index)
        scene = sample_scene(rng, SceneOptions(), f"m{index}")
        pairs = CameraSampler(scene, 64, 48).sample_pairs(rng, 1)
        render_description(scene, [pairs[0].camera1, pairs[0].camera2], settings, {})
        if index % 50 == 0 or index == count - 1:
            rss = int(Path("/proc/self/statm").read_text().split()[1]) * resource.getpagesize() / 2**20
            readings.append((index + 1, rss))
            print(f"  after {index + 1} scenes: {rss:.0f} MB resident")
    return readings


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=24)
    parser.add_argument("--workbench-pairs", type=int, default=96, help="more pairs: worker start-up is a larger share")
    parser.add_argument("--pairs-per-scene", type=int, default=12)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--reference-samples", type=int, default=256)
    parser.add_argument("--baseline-pairs", type=int, default=2)
    parser.add_argument("--memory-scenes", type=int, default=0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    threads = args.workers  # in-process renders below use as many threads as the pool had workers
    with tempfile.TemporaryDirectory() as directory:
        common = (args.pairs, args.pairs_per_scene, args.workers, "--seed", str(args.seed))
        params, report, seconds, cpu = run_command(Path(directory) / "cycles", *common)
        cycles_rate, cycles_cpu = print_run("cycles (defaults)", report, seconds, cpu, args.workers)
        ours = [s for s in iter_pair_samples(str(Path(directory) / "cycles"))][:1]
        workbench = (args.workbench_pairs, *common[1:])
        _, report, seconds, cpu = run_command(Path(directory) / "workbench", *workbench, "--engine", "workbench")
        print_run("workbench", report, seconds, cpu, args.workers)

    scene, _, pairs = sample_unit(params, 0)  # unit 0 exactly as the worker drew it
    cameras = [pairs[0].camera1, pairs[0].camera2]
    width, height = params["size"]
    settings = RenderSettings(**params["render"], seed=params["seed"], threads=threads)
    _, default_seconds = render_in_process(scene, cameras, settings)
    one = RenderSettings(**{**params["render"], "samples": 1}, seed=params["seed"], threads=threads)
    _, fixed_seconds = render_in_process(scene, cameras, one)
    print(f"per view ({threads} threads): render {default_seconds / 2:.2f} s, of which fixed "
          f"(sync, BVH, 1 sample, EXR write) {fixed_seconds / 2:.2f} s")
    reference_settings = RenderSettings(samples=args.reference_samples, max_bounces=4, diffuse_bounces=4,
                                        glossy_bounces=4, seed=params["seed"], threads=threads)
    reference, reference_seconds = render_in_process(scene, cameras, reference_settings)
    images = [ours[0].image1, ours[0].image2]
    quality = [psnr(a, r.image) for a, r in zip(images, reference)]
    print(f"PSNR of our views vs {args.reference_samples} samples, 4 bounces "
          f"({reference_seconds / 2:.1f} s/view): " + ", ".join(f"{q:.2f} dB" for q in quality))

    cpu_before = time.process_time()
    base_views, base_seconds = baseline(scene, pairs[: args.baseline_pairs], width, height, threads)
    base_cpu = (time.process_time() - cpu_before) / args.baseline_pairs
    base_rate = 60 * args.baseline_pairs / base_seconds
    base_quality = [psnr(v.image, r.image) for v, r in zip(base_views[:2], reference)]
    print(f"baseline (fresh scene per pair, Blender's default Cycles settings, {threads} threads): "
          f"{args.baseline_pairs} pairs in {base_seconds:.1f} s = {base_rate:.2f} pairs/min, {base_cpu:.1f} CPU s per pair; "
          "PSNR vs reference " + ", ".join(f"{q:.2f} dB" for q in base_quality))
    print(f"ratio ours / baseline (cycles): {cycles_rate / base_rate:.1f}x in wall-clock pairs/min, "
          f"{base_cpu / cycles_cpu:.1f}x in CPU seconds per pair")
    if args.memory_scenes:
        print(f"memory over {args.memory_scenes} tiny scenes (64 x 48, 1 sample), one process:")
        memory_over_scenes(args.memory_scenes)


if __name__ == "__main__":
    main()
