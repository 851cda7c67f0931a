"""Benchmark of ``render-scenes11``: pairs per minute, time per stage, image quality, baseline.

    .venv/bin/python bench/render.py [--pairs 24] [--workers 2] [--memory-scenes 500]

about 8 minutes on 2 cores. It prints

- pairs/min at 256 x 192 with Cycles (default settings) and Workbench, through the real
  executor (``--workers`` processes, one render thread each), with the time per stage. The
  wall-clock rate depends on what else runs on the machine, so the CPU seconds per pair
  (workers included, their start-up too) and the rate they give on idle cores are printed
  beside it;
- the fixed cost per Cycles render (scene sync, BVH, EXR write), measured as a 1-sample
  render of the same view, so that "path tracing" = render - fixed;
- PSNR of the Cycles images against a ``--reference-samples`` render of the same views;
- a straightforward baseline on ``--baseline-pairs`` pairs: one fresh Blender scene per pair,
  Blender's default render settings at the same size (Cycles), and the ratio to it;
- with ``--memory-scenes N``: resident memory of one process over N tiny scenes (64 x 48, 1 sample).

``measure(quick)`` gives the same figures as rows for ``bench/run.py``.
"""

from __future__ import annotations

import dataclasses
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

from demon_data.cli import OneLineErrorParser, build_parser  # noqa: E402
from demon_data.errors import exit_on_bad_input  # noqa: E402
from demon_data.commands import common  # noqa: E402
from demon_data.commands.render_scenes11 import job_params  # noqa: E402
from demon_data.jobs.scenes11 import job  # noqa: E402
from demon_data.executors import ExecutorOptions, run_job, unit_rng  # noqa: E402
from render.render_settings import RenderSettings  # noqa: E402
from demon_data.scenes.cameras import Scenes11CameraSampler  # noqa: E402
from demon_data.scenes.scenes11 import Scenes11SceneOptions, sample_scene  # noqa: E402
from demon_data.shards.reader import iter_pair_samples  # noqa: E402


#: The reference Cycles options: the defaults with the light tree on (bench/cycles_levers.py).
CYCLES_LIGHT_TREE = ("--light-tree",)


def gradient_energy(samples, count: int) -> float:
    """Mean magnitude of the grey-level gradient of both images of the first ``count``
    samples, on 2 x 2 block means (path-tracing noise then adds little)."""
    values = []
    for sample, _ in zip(samples, range(count)):
        for image in (view.image for view in sample.views):
            height, width = (n // 2 * 2 for n in image.shape[:2])
            grey = image[:height, :width].astype(np.float64).mean(-1).reshape(height // 2, 2, width // 2, 2).mean((1, 3))
            values.append(np.hypot(np.diff(grey / 255, axis=1)[:-1], np.diff(grey / 255, axis=0)[:, :-1]).mean())
    return float(np.mean(values))


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float(10 * np.log10(255.0**2 / mse))


def _cpu_seconds() -> float:
    """CPU time of this process and its finished children (the pool's workers, once joined)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def throughput(out: Path, pairs: int, pairs_per_scene: int, workers: int, *options) -> dict:
    """Run the command's job on the executor; rates, stage timings and the first sample."""
    args = build_parser().parse_args(
        ["render-scenes11", "--n", str(pairs), "--out", str(out), "--pairs-per-scene", str(pairs_per_scene), *options]
    )
    params = job_params(args)
    cpu_before = _cpu_seconds()
    start = time.perf_counter()
    report = run_job(job(params, common.units_per_shard(256, pairs_per_scene)), out,
                     ExecutorOptions(workers=workers, progress=False))
    seconds = time.perf_counter() - start
    cpu = (_cpu_seconds() - cpu_before) / report.samples
    return {
        "params": params,
        "report": report,
        "wall_rate": 60 * report.samples / seconds,
        "cpu_per_pair": cpu,
        "idle_rate": 60 * workers / cpu,
        "seconds": seconds,
        "load": os.getloadavg()[0],
        "first": next(iter(iter_pair_samples(str(out)))),
    }


def print_run(name: str, run: dict, workers: int) -> None:
    report = run["report"]
    worker = sum(report.timings.values())
    render = report.timings.get("render", 0.0)
    print(f"{name}: {report.samples} pairs in {run['seconds']:.1f} s wall = {run['wall_rate']:.1f} pairs/min "
          f"(load average {run['load']:.1f}); {run['cpu_per_pair']:.2f} CPU s per pair, "
          f"i.e. {run['idle_rate']:.1f} pairs/min on {workers} idle cores")
    print("  worker seconds per stage: " + ", ".join(f"{k} {v:.1f}" for k, v in report.timings.items()))
    print(f"  outside Blender's rendering: {100 * (1 - render / max(worker, 1e-9)):.1f} % of worker time")
    print("  " + ", ".join(f"{k} {v}" for k, v in report.counters.items()))


def render_in_process(scene, cameras, settings):
    from demon_data.jobs.scenes11 import render_scene

    timings = {}
    views = render_scene(scene, cameras, settings, timings)
    return views, timings["render"]


def baseline(scene, pairs, width, height, threads):
    """One fresh Blender scene per pair with Blender's default render settings (Cycles)."""
    from render import blender_render, blender_state, exr

    cpu_before = time.process_time()
    start = time.perf_counter()
    views = []
    with tempfile.TemporaryDirectory() as directory:
        for pair in pairs:
            state = blender_state.build_scene(scene)
            blender_render.assign(state, blender_render.output_fields(width, height))
            state.render.threads_mode = "FIXED"  # same cores as our run, all else default
            state.render.threads = threads
            cameras = [pair.camera1, pair.camera2]
            paths = blender_render.render_views(state, cameras, RenderSettings(), directory)
            views += [exr.read_render(p, c) for p, c in zip(paths, cameras)]
    seconds = time.perf_counter() - start
    cpu = (time.process_time() - cpu_before) / len(pairs)
    return {"views": views, "wall_rate": 60 * len(pairs) / seconds, "cpu_per_pair": cpu,
            "idle_rate": 60 * threads / cpu, "seconds": seconds}


def memory_over_scenes(count: int) -> list[tuple[int, float]]:
    """Resident memory (MB) of this process while it builds and renders ``count`` tiny scenes."""
    from demon_data.jobs.scenes11 import render_scene

    settings = RenderSettings(samples=1, threads=1)
    readings = []
    for index in range(count):
        rng = unit_rng(1, index)
        scene = sample_scene(rng, Scenes11SceneOptions(), f"m{index}")
        pairs = Scenes11CameraSampler(scene, 64, 48).sample_pairs(rng, 1)
        render_scene(scene, [pairs[0].camera1, pairs[0].camera2], settings, {})
        if index % 50 == 0 or index == count - 1:
            rss = int(Path("/proc/self/statm").read_text().split()[1]) * resource.getpagesize() / 2**20
            readings.append((index + 1, rss))
            print(f"  after {index + 1} scenes: {rss:.0f} MB resident")
    return readings


def run_all(pairs=24, pairs_per_scene=12, workbench_pairs=96, workers=2, reference_samples=256,
            baseline_pairs=2, seed=0, report=print) -> dict:
    """Every measurement of the benchmark; ``report`` prints as it goes."""
    from demon_data.jobs.scenes11 import sample_unit

    torch.set_num_threads(1)
    threads = workers  # in-process renders use as many threads as the pool had workers
    common = (pairs_per_scene, workers, "--seed", str(seed))
    with tempfile.TemporaryDirectory() as directory:
        cycles = throughput(Path(directory) / "cycles", pairs, *common)
        print_run("cycles (defaults)", cycles, workers)
        cycles_light_tree = throughput(Path(directory) / "cycles-light-tree", pairs, *common, *CYCLES_LIGHT_TREE)
        print_run("cycles (reference: defaults with " + " ".join(CYCLES_LIGHT_TREE) + ")", cycles_light_tree, workers)
        workbench = throughput(Path(directory) / "workbench", workbench_pairs, *common, "--engine", "workbench")
        print_run("workbench (textures baked)", workbench, workers)
        flat = throughput(Path(directory) / "flat", workbench_pairs, *common, "--engine", "workbench",
                          "--workbench-texture-size", "0")
        print_run("workbench (flat colours)", flat, workers)
        texture = {name: gradient_energy(iter_pair_samples(str(Path(directory) / name)), pairs)
                   for name in ("cycles", "workbench", "flat")}
    report("texture content (mean grey gradient on 2 x 2 block means) of the first "
           f"{pairs} pairs: " + ", ".join(f"{k} {v:.4f}" for k, v in texture.items()))
    params = cycles["params"]
    scene, _, groups = sample_unit(params, 0)  # unit 0 exactly as the worker drew it
    scene_pairs = [group[0] for group in groups]
    cameras = [scene_pairs[0].camera1, scene_pairs[0].camera2]
    width, height = params.size
    settings = dataclasses.replace(params.render, seed=seed, threads=threads)
    _, default_seconds = render_in_process(scene, cameras, settings)
    one = dataclasses.replace(params.render, samples=1, seed=seed, threads=threads)
    _, fixed_seconds = render_in_process(scene, cameras, one)
    report(f"per view ({threads} threads): render {default_seconds / 2:.2f} s, of which fixed "
           f"(sync, BVH, 1 sample, EXR write) {fixed_seconds / 2:.2f} s")
    reference_settings = RenderSettings(samples=reference_samples, max_bounces=4, diffuse_bounces=4,
                                        glossy_bounces=4, seed=seed, threads=threads)
    reference, reference_seconds = render_in_process(scene, cameras, reference_settings)
    ours = [view.image for view in cycles["first"].views]
    quality = [psnr(a, r.image) for a, r in zip(ours, reference)]
    report(f"PSNR of our views vs {reference_samples} samples, 4 bounces "
           f"({reference_seconds / 2:.1f} s/view): " + ", ".join(f"{q:.2f} dB" for q in quality))
    base = baseline(scene, scene_pairs[:baseline_pairs], width, height, threads)
    base_quality = [psnr(v.image, r.image) for v, r in zip(base["views"][:2], reference)]
    report(f"baseline (fresh scene per pair, Blender's default Cycles settings, {threads} threads): "
           f"{baseline_pairs} pairs in {base['seconds']:.1f} s = {base['wall_rate']:.2f} pairs/min, "
           f"{base['cpu_per_pair']:.1f} CPU s per pair; PSNR vs reference "
           + ", ".join(f"{q:.2f} dB" for q in base_quality))
    report(f"ratio ours / baseline (cycles): {cycles['wall_rate'] / base['wall_rate']:.1f}x in wall-clock "
           f"pairs/min, {base['cpu_per_pair'] / cycles['cpu_per_pair']:.1f}x in CPU seconds per pair")
    return {"cycles": cycles, "cycles_light_tree": cycles_light_tree, "workbench": workbench, "flat": flat,
            "texture": texture, "baseline": base, "psnr": quality, "baseline_psnr": base_quality,
            "reference_samples": reference_samples, "workers": workers}


def measure(quick: bool = True) -> list[dict]:
    """Rows for ``bench/run.py`` (quick: 4 Cycles pairs, 8 Workbench pairs, 1 baseline pair)."""
    import importlib.util

    if importlib.util.find_spec("bpy") is None:
        raise ImportError("bench/render.py needs bpy")
    sizes = dict(pairs=4, pairs_per_scene=2, workbench_pairs=8, reference_samples=64, baseline_pairs=1) if quick else {}
    result = run_all(**sizes, report=lambda line: print(line, file=sys.stderr))
    cycles, workbench, base = result["cycles"], result["workbench"], result["baseline"]
    cores = result["workers"]
    return [
        {"stage": f"render-scenes11 cycles 256x192, pairs/min on {cores} idle cores from CPU s (vs fresh scene "
                  "per pair, Blender defaults)", "ours": cycles["idle_rate"], "baseline": base["idle_rate"]},
        {"stage": "render-scenes11 cycles, wall-clock pairs/min on this loaded machine (same baseline)",
         "ours": cycles["wall_rate"], "baseline": base["wall_rate"]},
        {"stage": f"render-scenes11 workbench, pairs/min on {cores} idle cores (vs the same baseline)",
         "ours": workbench["idle_rate"], "baseline": base["idle_rate"]},
        {"stage": f"render-scenes11 cycles PSNR dB vs {result['reference_samples']} samples (vs Blender defaults)",
         "ours": float(np.mean(result["psnr"])), "baseline": float(np.mean(result["baseline_psnr"]))},
        {"stage": f"render-scenes11 cycles, pairs/min on {cores} idle cores from CPU s (vs the light tree on, "
                  "same run; target 45)", "ours": cycles["idle_rate"], "baseline": result["cycles_light_tree"]["idle_rate"]},
        {"stage": f"render-scenes11 workbench textured, pairs/min on {cores} idle cores from CPU s (vs flat "
                  "colours, same run; target 200)", "ours": workbench["idle_rate"], "baseline": result["flat"]["idle_rate"]},
        {"stage": "render-scenes11 texture content, mean gradient: workbench textured (vs cycles, same scenes)",
         "ours": result["texture"]["workbench"], "baseline": result["texture"]["cycles"]},
        {"stage": "render-scenes11 texture content, mean gradient: workbench flat colours (vs cycles)",
         "ours": result["texture"]["flat"], "baseline": result["texture"]["cycles"]},
    ]


def main():
    parser = OneLineErrorParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=common.count, default=24)
    parser.add_argument("--pairs-per-scene", type=common.count, default=12)
    parser.add_argument("--workbench-pairs", type=common.count, default=96,
                        help="more pairs: worker start-up is a smaller share")
    parser.add_argument("--workers", type=common.count, default=2)
    parser.add_argument("--reference-samples", type=common.count, default=256)
    parser.add_argument("--baseline-pairs", type=common.count, default=2)
    parser.add_argument("--memory-scenes", type=common.non_negative, default=0)
    parser.add_argument("--seed", type=common.non_negative, default=0)
    args = parser.parse_args()
    run_all(args.pairs, args.pairs_per_scene, args.workbench_pairs, args.workers, args.reference_samples,
            args.baseline_pairs, args.seed)
    if args.memory_scenes:
        print(f"memory over {args.memory_scenes} tiny scenes (64 x 48, 1 sample), one process:")
        memory_over_scenes(args.memory_scenes)


if __name__ == "__main__":
    with exit_on_bad_input(Path(__file__).name):
        main()
