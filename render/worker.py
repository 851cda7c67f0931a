"""Executor unit functions of the rendering commands (bpy is imported inside, on first use).

A unit of ``render-scenes11`` is one scene: sample it and its camera pairs (no Blender),
build it in Blender once, render both views of every pair, read them back and encode
PairSample records. Everything random comes from ``unit_rng(seed, unit)``, so a unit's
output depends only on ``(params, unit)``.
"""

from __future__ import annotations

import os
import re
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

SOURCE = "scenes11"

if "bpy" not in sys.modules:
    # A spawned worker inherits its parent's sys.path. Where the parent had imported bpy, that
    # path holds Blender's bundled script folders, whose pure-Python "bpy" package would
    # shadow the compiled module and fail on "import _bpy"; drop them until bpy loads.
    sys.path[:] = [p for p in sys.path if not re.search(r"[/\\]bpy[/\\][0-9.]+[/\\]scripts", p)]


@contextmanager
def timed(timings: dict, stage: str):
    """Add the seconds spent in the block to ``timings[stage]``."""
    start = time.perf_counter()
    yield
    timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - start


def worker_threads() -> int:
    """Render threads: the executor's per-worker count, else every core (in-process runs).

    Mesa's software OpenGL (Workbench) reads its own thread count when Blender first opens
    a context; it gets the same number.
    """
    threads = int(os.environ.get("DEMON_WORKER_THREADS", 0)) or len(os.sched_getaffinity(0))
    os.environ.setdefault("LP_NUM_THREADS", str(threads))
    return threads


def pairs_in_unit(params: dict, unit: int) -> int:
    return min(params["pairs_per_scene"], params["pairs"] - unit * params["pairs_per_scene"])


def sample_unit(params: dict, unit: int):
    """Scene ``unit`` and its checked camera pairs (no Blender): ``(scene, sampler, pairs)``."""
    from demon_data.executors import unit_rng
    from demon_data.scenes.assets import find_assets
    from demon_data.scenes.cameras import CameraOptions, CameraSampler
    from demon_data.scenes.scenes11 import SceneOptions, find_textures, sample_scene

    width, height = params["size"]
    rng = unit_rng(params["seed"], unit, *params.get("seed_stream", ()))
    assets = find_assets(params["assets"]) if params.get("assets") else ()
    textures = find_textures(params["textures"]) if params.get("textures") else ()
    scene = sample_scene(rng, SceneOptions(**params["scene"]), f"{unit:06d}", assets, params.get("assets"), textures)
    sampler = CameraSampler(scene, width, height, CameraOptions(**params["cameras"]))
    return scene, sampler, sampler.sample_pairs(rng, pairs_in_unit(params, unit))


def scenes11_unit(params: dict, unit: int):
    """Render the pairs of Scenes11 scene ``unit``; see :func:`demon_data.commands.render_scenes11.job`."""
    from demon_data.executors import UnitResult
    from demon_data.scenes import RenderSettings

    timings: dict[str, float] = {}
    with timed(timings, "sample"):
        scene, sampler, pairs = sample_unit(params, unit)
    settings = RenderSettings(**params["render"], seed=params["seed"], threads=worker_threads())
    cameras = [c for p in pairs for c in (p.camera1, p.camera2)]
    views = render_description(scene, cameras, settings, timings) if cameras else []
    records = []
    with timed(timings, "encode"):
        for index, pair in enumerate(pairs):
            sample = pair_sample(params, unit, index, scene, pair, views[2 * index], views[2 * index + 1])
            records.append(sample.encode())
    counters = {"pairs": len(records), "scenes": 1, **{f"rejected_{k}": v for k, v in sorted(sampler.rejections.items())}}
    return UnitResult(records=records, counters=counters, timings=timings)


def render_description(scene, cameras, settings, timings: dict) -> list:
    """Build ``scene`` in Blender, render ``cameras`` and read the views back."""
    from render import blender_render, blender_state, exr

    with timed(timings, "build"):
        state = blender_state.build_scene(scene)
        blender_render.configure(state, settings, cameras[0].width, cameras[0].height)
    scratch = "/dev/shm" if Path("/dev/shm").is_dir() else None
    with tempfile.TemporaryDirectory(prefix="demon-render-", dir=scratch) as directory:
        paths = blender_render.render_views(state, cameras, settings, directory, timings)
        with timed(timings, "readback"):
            return [exr.read_render(path, camera, settings.normals) for path, camera in zip(paths, cameras)]


def pair_sample(params, unit, index, scene, pair, view1, view2):
    """One PairSample with the motion, the filter scores and the generating options."""
    from demon_data.geometry import np as geometry
    from demon_data.sample import PairSample, pose_matrix

    c1, c2 = pair.camera1, pair.camera2
    r12, t12 = geometry.relative_motion(c1.R, c1.t, c2.R, c2.t)
    size = view2.depth.shape
    scores = {
        "rotation_deg": float(np.degrees(geometry.rotation_angle(r12))),
        "triangulation_deg": float(np.degrees(geometry.median_triangulation_angle(view1.depth, c1.K, r12, t12))),
        "visible": float(geometry.visible_fraction(view1.depth, c1.K, r12, t12, size, depth2=view2.depth)),
        "sky1": float(np.isinf(view1.depth).mean()),
        "sky2": float(np.isinf(view2.depth).mean()),
    }
    generator = {
        "seed": params["seed"],
        "scene_unit": unit,
        "pair": index,
        "options": {key: params[key] for key in ("scene", "cameras", "render", "assets", "textures")},
        "scene": scene.summary(),
    }
    return PairSample(
        image1=view1.image,
        image2=view2.image,
        depth1=view1.depth,
        K=np.asarray(c1.K),
        R=r12,
        t=t12,
        source=SOURCE,
        scene=scene.name,
        frames=(f"{index:02d}a", f"{index:02d}b"),
        pose1=pose_matrix(c1.R, c1.t),
        pose2=pose_matrix(c2.R, c2.t),
        metric_scale=False,
        motion_known=True,
        depth2=view2.depth if params.get("depth2") else None,
        normals1=view1.normals if params["render"].get("normals") else None,
        scores={key: round(value, 6) for key, value in scores.items()},
        generator=generator,
    )
