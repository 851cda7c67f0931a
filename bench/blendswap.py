"""render-blendswap throughput: pairs per minute with the command's defaults against Blender's own
defaults (--scene-settings on the demo kitchen, a .blend saved with Blender's factory Cycles
settings: 4096 adaptive samples, denoised, 12 bounces), same pairs, same exposure probes, same
machine, in this process; 1 pair at 128 x 96 by default (the baseline takes minutes per pair at
256 x 192 on 2 cores). The settings each run rendered its views at are read from Blender as it
renders, and the run stops where the baseline's are not the factory ones. It prints pairs per
minute and pairs per CPU-minute.

With ``--real DIR`` (a folder holding bedroom.blend, e.g. ../shared/realscenes/engineer_sleep)
it measures a real interior at 256 x 192 instead: the command's defaults against a reference
setting (16 samples with OpenImageDenoise, 3 bounces, the scene synchronised anew for every view),
same pairs (same seed), annotated automatically. It prints pairs per minute and pairs per
CPU-minute (process time, which a shared machine disturbs less than the wall clock).

    .venv/bin/python bench/blendswap.py [--pairs 1] [--size 128x96]      # bench/results/blendswap.md
    .venv/bin/python bench/blendswap.py --real ../shared/realscenes/engineer_sleep [--pairs 4]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

# bench/ holds a render.py of its own: keep this folder off the path so "render" is the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from demon_data.cli import main  # noqa: E402


#: The settings render-blendswap used before the real-scene levers (bench --real's baseline).
REFERENCE_SETTINGS = ("--samples", "16", "--bounces", "3", "--denoise", "--no-persistent-data")


def timed_run(scenes: Path, out: Path, pairs: int, size: str, *extra, annotations: Path | None = None,
              cpu: bool = False):
    """Seconds of one in-process run (with ``cpu``: ``(wall, process CPU)`` seconds)."""
    start, start_cpu = time.perf_counter(), time.process_time()
    status = main(["render-blendswap", "--scenes", str(scenes), "--annotations", str(annotations or scenes / "annotations"),
                   "--out", str(out), "--n", str(pairs), "--size", size, "--workers", "0", "--quiet", *extra])
    if status != 0:
        raise SystemExit(f"render-blendswap failed ({status})")
    wall = time.perf_counter() - start
    return (wall, time.process_time() - start_cpu) if cpu else wall


def annotate_real(scene: Path, directory: Path) -> Path:
    """The proposal ``annotate`` makes for ``scene/bedroom.blend``, written to ``directory``."""
    from demon_data.blendswap.opened_scene import open_scene
    from demon_data.blendswap.proposal import propose
    from demon_data.hashing import sha256_of

    opened = open_scene(scene / "bedroom.blend")
    proposal = propose(opened.space, opened.bounds, opened.cameras + opened.panoramic, "bedroom.blend",
                       sha256_of(scene / "bedroom.blend"), 1.0)
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "bedroom.json").write_text(proposal.annotation.dumps())
    return directory


def measure_real(scene: Path, pairs: int = 4, size: str = "256x192") -> list[dict]:
    """Pairs per minute and per CPU-minute on a real interior: defaults vs REFERENCE_SETTINGS."""
    with tempfile.TemporaryDirectory() as directory:
        annotations = annotate_real(scene, Path(directory) / "annotations")
        ours = timed_run(scene, Path(directory) / "ours", pairs, size, annotations=annotations, cpu=True)
        baseline = timed_run(scene, Path(directory) / "baseline", pairs, size, *REFERENCE_SETTINGS,
                             annotations=annotations, cpu=True)
    name = f"render-blendswap {scene.name} {size}"
    return [{"stage": f"{name}, pairs/min (vs 16 samples, per-view sync)", "ours": 60 * pairs / ours[0],
             "baseline": 60 * pairs / baseline[0]},
            {"stage": f"{name}, pairs per CPU-minute (vs 16 samples, per-view sync)", "ours": 60 * pairs / ours[1],
             "baseline": 60 * pairs / baseline[1]}]


#: The Cycles settings a view renders at, as read from Blender (render_views' scene).
CYCLES_FIELDS = ("samples", "use_adaptive_sampling", "adaptive_threshold", "use_denoising", "max_bounces",
                 "diffuse_bounces", "glossy_bounces")


@contextmanager
def rendered_settings():
    """The set of Cycles settings (``CYCLES_FIELDS`` values) the views rendered in the block were
    rendered at, read from the scene as ``BlenderRenderer.render`` starts (the exposure probes,
    which render apart, are left out)."""
    from render.blender import BlenderRenderer

    seen, render = set(), BlenderRenderer.render

    def recording(self, state, *args, **kwargs):
        seen.add(tuple(getattr(state.cycles, name) for name in CYCLES_FIELDS))
        return render(self, state, *args, **kwargs)

    BlenderRenderer.render = recording
    try:
        yield seen
    finally:
        BlenderRenderer.render = render


def factory_settings() -> tuple:
    """Blender's factory Cycles settings (``CYCLES_FIELDS``): what a new file renders with."""
    import bpy

    from render import blender_state

    blender_state.reset()
    return tuple(getattr(bpy.context.scene.cycles, name) for name in CYCLES_FIELDS)


def described(settings: tuple) -> str:
    values = dict(zip(CYCLES_FIELDS, settings))
    adaptive = f" adaptive ({values['adaptive_threshold']:g})" if values["use_adaptive_sampling"] else ""
    return (f"{values['samples']} samples{adaptive}{', denoised' if values['use_denoising'] else ''}, "
            f"{values['max_bounces']} bounces ({values['diffuse_bounces']} diffuse, {values['glossy_bounces']} glossy)")


def measure(quick: bool = True, pairs: int = 1, size: str | None = None) -> list[dict]:
    """Pairs per minute and per CPU-minute, ours and Blender's defaults, in one call (quick: 64 x 48; else 128 x 96)."""
    import importlib.util

    if importlib.util.find_spec("bpy") is None:
        raise ImportError("bpy is not installed")
    size = size or ("64x48" if quick else "128x96")
    factory = factory_settings()
    with tempfile.TemporaryDirectory() as directory:
        scenes = Path(directory) / "scenes"
        assert main(["make-demo-scenes", "--out", str(scenes), "--rooms", "kitchen", "--quiet"]) == 0
        with rendered_settings() as ours_settings:
            ours = timed_run(scenes, Path(directory) / "ours", pairs, size, cpu=True)
        with rendered_settings() as baseline_settings:
            baseline = timed_run(scenes, Path(directory) / "baseline", pairs, size, "--scene-settings", cpu=True)
    if baseline_settings != {factory}:
        raise SystemExit(f"bench/blendswap.py: the baseline rendered at {sorted(baseline_settings)}, not Blender's "
                         f"factory settings {factory}")
    name = f"render-blendswap {size}, {pairs} pair{'s' * (pairs > 1)}"
    versus = f"vs Blender's default Cycles settings: {described(factory)}; ours {described(*ours_settings)}"
    return [{"stage": f"{name}, pairs/min ({versus})", "ours": 60 * pairs / ours[0], "baseline": 60 * pairs / baseline[0]},
            {"stage": f"{name}, pairs per CPU-minute ({versus})", "ours": 60 * pairs / ours[1],
             "baseline": 60 * pairs / baseline[1]}]


def run() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=None)
    parser.add_argument("--size", default=None)
    parser.add_argument("--real", type=Path, default=None, help="folder with bedroom.blend (a real interior)")
    args = parser.parse_args()
    if args.real is not None:
        rows = measure_real(args.real, args.pairs or 4, args.size or "256x192")
    else:
        rows = measure(quick=False, pairs=args.pairs or 1, size=args.size or "128x96")
    for row in rows:
        print(f"{row['stage']}: ours {row['ours']:.2f}, baseline {row['baseline']:.3g}, "
              f"ratio {row['ours'] / row['baseline']:.1f}x")


if __name__ == "__main__":
    run()
