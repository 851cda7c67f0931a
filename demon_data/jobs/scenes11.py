"""The ``render-scenes11`` job: a unit is one sampled Scenes11 scene and its camera pairs.

The unit samples the scene and its checked camera pairs (no Blender), builds the scene in
Blender once, renders both views of every pair, reads them back and encodes PairSample
records. Everything random comes from ``unit_rng(seed, unit)``, so a unit's output depends
only on ``(params, unit)``. The renderer is the one its render settings name (:mod:`.renderers`);
Blender imports bpy when :func:`render_scene` first builds a scene.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from render.blender import worker_threads
from render.settings import RenderSettings

from ..executors import Job, UnitResult, rejection_counters, timed, unit_rng
from ..geometry import np as geometry
from ..sample import MultiViewSample, PairSample, View, pair_scores, pose_matrix
from ..scenes.assets import find_assets
from ..scenes.cameras import Scenes11CameraOptions, CameraSampler
from ..scenes.scenes11 import Scenes11SceneOptions, find_textures, sample_scene
from ..sources.licences import SCENES11
from .renderers import renderer_for

#: The terms of what this writer's samples are made from (``demon-data card``).
LICENCE = SCENES11

SOURCE = "scenes11"


def job(params: dict, units_per_shard: int) -> Job:
    """``params``: from :func:`demon_data.commands.render_scenes11.job_params`."""
    return Job(
        name="scenes11",
        split=params.get("split", "train"),
        num_units=math.ceil(params["pairs"] / params["pairs_per_scene"]),
        units_per_shard=units_per_shard,
        unit_fn=scenes11_unit,
        unit_id="scenes11",
        params=params,
    )


def pairs_in_unit(params: dict, unit: int) -> int:
    return min(params["pairs_per_scene"], params["pairs"] - unit * params["pairs_per_scene"])


def sample_unit(params: dict, unit: int, skipped: Counter | None = None):
    """Scene ``unit`` and its checked camera pairs (no Blender): ``(scene, sampler, pairs)``;
    with ``params["views"]`` (N > 2) each item of ``pairs`` is a list of N - 1 pairs sharing
    the key camera.

    Unreadable assets are replaced and counted in ``skipped`` when it is given, else raise.
    """
    width, height = params["size"]
    rng = unit_rng(params["seed"], unit, *params.get("seed_stream", ()))
    assets = find_assets(params["assets"]) if params.get("assets") else ()
    textures = find_textures(params["textures"]) if params.get("textures") else ()
    options = Scenes11SceneOptions(**params["scene"])
    scene = sample_scene(rng, options, f"{unit:06d}", assets, params.get("assets"), textures, skipped=skipped)
    sampler = CameraSampler(scene, width, height, Scenes11CameraOptions(**params["cameras"]))
    if "views" in params:
        views = params["views"]
        return scene, sampler, sampler.sample_views(rng, pairs_in_unit(params, unit), views["count"],
                                                    views["source_separation"])
    return scene, sampler, sampler.sample_pairs(rng, pairs_in_unit(params, unit))


def scenes11_unit(params: dict, unit: int) -> UnitResult:
    """Render the pairs of Scenes11 scene ``unit``."""
    timings: dict[str, float] = {}
    skipped = Counter()
    with timed(timings, "sample"):
        scene, sampler, pairs = sample_unit(params, unit, skipped)
    settings = RenderSettings(**params["render"], seed=params["seed"], threads=worker_threads())
    groups = pairs if "views" in params else [[pair] for pair in pairs]
    cameras = [c for group in groups for c in (group[0].camera1, *(p.camera2 for p in group))]
    views = render_scene(scene, cameras, settings, timings) if cameras else []
    records = []
    with timed(timings, "encode"):
        for index, group in enumerate(groups):
            rendered = views[index * (len(group) + 1):(index + 1) * (len(group) + 1)]
            if "views" in params:
                sample = views_sample(params, unit, index, scene, group, rendered)
            else:
                sample = pair_sample(params, unit, index, scene, group[0], *rendered)
            records.append(sample.encode(params.get("codec")))
    counters = {"pairs" if "views" not in params else "samples": len(records), "scenes": 1, **skipped,
                **rejection_counters(sampler.rejections)}
    return UnitResult(records=records, counters=counters, timings=timings)


def render_scene(scene, cameras, settings, timings: dict) -> list:
    """Build the scene description ``scene`` in Blender, render ``cameras`` and read the views back."""
    renderer = renderer_for(settings)
    state = renderer.build(scene, cameras[0].width, cameras[0].height, timings)
    return renderer.render(state, cameras, timings)


def _generator(params, unit, scene, **where) -> dict:
    return {
        "seed": params["seed"],
        "scene_unit": unit,
        **where,
        "options": {key: params[key] for key in ("scene", "cameras", "render", "assets", "textures")},
        "scene": scene.summary(),
    }


def views_sample(params, unit, index, scene, group, rendered) -> MultiViewSample:
    """One N-view sample: the key view (view 1) and the source views of ``group`` (its pairs),
    each source with its scores against the key view; source depth with ``depth2``."""
    key = rendered[0]
    views = [View(key.image, np.asarray(group[0].camera1.K), f"{index:02d}a", np.asarray(group[0].camera1.R),
                  np.asarray(group[0].camera1.t), key.depth,
                  key.normals if params["render"].get("normals") else None)]
    for number, (pair, view) in enumerate(zip(group, rendered[1:]), 1):
        c1, c2 = pair.camera1, pair.camera2
        r12, t12 = geometry.relative_motion(c1.R, c1.t, c2.R, c2.t)
        views.append(View(view.image, np.asarray(c2.K), f"{index:02d}{chr(ord('a') + number)}", np.asarray(c2.R),
                          np.asarray(c2.t), view.depth if params.get("depth2") else None,
                          scores=pair_scores(key.depth, view.depth, c1.K, r12, t12)))
    return MultiViewSample(views=views, source=SOURCE, scene=scene.name, metric_scale=False, motion_known=True,
                           generator=_generator(params, unit, scene, sample=index, views=params["views"]))


def pair_sample(params, unit, index, scene, pair, view1, view2):
    """One PairSample with the motion, the filter scores and the generating options."""
    c1, c2 = pair.camera1, pair.camera2
    r12, t12 = geometry.relative_motion(c1.R, c1.t, c2.R, c2.t)
    generator = _generator(params, unit, scene, pair=index)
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
        scores=pair_scores(view1.depth, view2.depth, c1.K, r12, t12),
        generator=generator,
    )
