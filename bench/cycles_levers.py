"""What each Cycles setting gives ``render-scenes11``: CPU seconds per view and PSNR, side by side.

    .venv/bin/python bench/cycles_levers.py [--pairs 4] [--reference-samples 64] [--seed 0]

One Scenes11 scene (unit 0 of the command's default job) and its first ``--pairs`` camera
pairs are rendered at 256 x 192 on one thread, as a worker renders them, once per setting:
a reference (``reference``: 12 samples, 2 bounces, no reuse, light tree on), each lever on
its own on top of it, and the combination the command uses. Each row gives the median over ``--rounds``
interleaved rounds of the CPU seconds per view (process time; on a machine shared with
other work even it varies by up to 2x between runs, hence the rounds), the ratio to ``reference``
measured in the same run, and the mean PSNR against a ``--reference-samples`` render with 4
bounces of the same views. The PSNR target is 32 dB; the speed target is 45 pairs/min on
the 2 cores, i.e. at most 2 * 60 / 45 = 2.67 CPU seconds per pair, sampling and encoding
included.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from demon_data.cli import build_parser  # noqa: E402
from demon_data.commands.render_scenes11 import job_params  # noqa: E402
from render.render_settings import RenderSettings  # noqa: E402

#: The reference Cycles settings each lever changes (12 samples, 2 bounces, no reuse, light tree on).
REFERENCE = RenderSettings(samples=12, max_bounces=2, diffuse_bounces=1, glossy_bounces=1, persistent_data=False,
                        adaptive_threshold=0.0, light_tree=True, threads=1)
LEVERS = {
    "persistent data (one scene sync for all views)": dict(persistent_data=True),
    "adaptive sampling, threshold 0.05, 4 to 12 samples": dict(adaptive_threshold=0.05, adaptive_min_samples=4),
    "adaptive sampling, threshold 0.02, 4 to 16 samples": dict(adaptive_threshold=0.02, adaptive_min_samples=4,
                                                               samples=16),
    "light paths: 1 bounce, no glossy bounce": dict(max_bounces=1, diffuse_bounces=1, glossy_bounces=0),
    "light tree off (one sun and the sky)": dict(light_tree=False),
    "8 samples + OpenImageDenoise": dict(samples=8, denoise=True),
    "10 samples": dict(samples=10),
    "light tree off + persistent data": dict(light_tree=False, persistent_data=True),
}


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float(10 * np.log10(255.0**2 / mse))


def render(scene, cameras, settings):
    """The views of ``cameras`` rendered in one build of ``scene``; CPU seconds per view."""
    from demon_data.jobs.scenes11 import render_scene

    start = time.process_time()
    views = render_scene(scene, cameras, settings, {})
    return views, (time.process_time() - start) / len(cameras)


def study(pairs: int = 4, reference_samples: int = 64, seed: int = 0, rounds: int = 3, report=print) -> list[dict]:
    from demon_data.jobs.scenes11 import sample_unit

    params = job_params(build_parser().parse_args(["render-scenes11", "--n", "12", "--out", "unused",
                                                   "--seed", str(seed)]))
    scene, _, groups = sample_unit(params, 0)
    scene_pairs = [group[0] for group in groups]
    cameras = [c for p in scene_pairs[:pairs] for c in (p.camera1, p.camera2)]
    reference, _ = render(scene, cameras, dataclasses.replace(
        REFERENCE, samples=reference_samples, max_bounces=4, diffuse_bounces=4, glossy_bounces=4))
    current = dataclasses.replace(params.render, threads=1)
    settings = {"reference": REFERENCE, **{name: dataclasses.replace(REFERENCE, **change) for name, change in LEVERS.items()},
                "the command's defaults now": current}
    seconds = {name: [] for name in settings}
    quality = {}
    for _ in range(rounds):  # interleaved, so that a burst of load hits every setting alike
        for name, chosen in settings.items():
            views, cpu = render(scene, cameras, chosen)
            seconds[name].append(cpu)
            quality[name] = float(np.mean([psnr(v.image, r.image) for v, r in zip(views, reference)]))
    rows = [{"setting": name, "cpu_per_view": float(np.median(seconds[name])), "psnr": quality[name]} for name in settings]
    for row in rows:
        report(f"{row['setting']:58s} {row['cpu_per_view']:6.2f} CPU s/view  "
               f"{rows[0]['cpu_per_view'] / row['cpu_per_view']:5.2f}x  {row['psnr']:6.2f} dB")
    return rows


def measure(quick: bool = True) -> list[dict]:
    """Rows for ``bench/run.py``: CPU seconds per view of each setting against ``reference``."""
    import importlib.util

    if importlib.util.find_spec("bpy") is None:
        raise ImportError("bench/cycles_levers.py needs bpy")
    rows = study(pairs=2 if quick else 4, rounds=2 if quick else 3, report=lambda line: print(line, file=sys.stderr))
    reference = rows[0]
    table = [{"stage": f"cycles 256x192 CPU s/view: {row['setting']} ({row['psnr']:.1f} dB; reference "
                       f"{reference['psnr']:.1f} dB)", "ours": row["cpu_per_view"], "baseline": reference["cpu_per_view"],
              "higher_is_better": False} for row in rows[1:]]
    return table


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=4)
    parser.add_argument("--reference-samples", type=int, default=64)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    print(f"{'setting':58s} CPU s/view  vs reference  PSNR")
    study(args.pairs, args.reference_samples, args.seed, args.rounds)


if __name__ == "__main__":
    main()
