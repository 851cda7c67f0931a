"""The ``render-scenes11`` job: a unit is one sampled Scenes11 scene and its camera pairs.

The unit samples the scene and its checked camera pairs (no Blender), builds the scene in
Blender once, renders every view of every sample, reads them back and encodes the samples.
Everything random comes from ``unit_rng(seed, unit)``, so a unit's output depends only on
``(params, unit)``. The renderer is the one its render settings name (:mod:`.renderers`);
Blender imports bpy when :func:`render_scene` first builds a scene.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from typing import ClassVar

import numpy as np

from render.render_settings import RenderSettings

from ..executors import Job, UnitResult, rejection_counters, timed, unit_rng
from ..geometry import np as geometry
from ..sample import Sample, View, pair_scores
from ..scenes.assets import find_assets
from ..scenes.camera_sampler import Rejections
from ..scenes.cameras import Scenes11CameraOptions, Scenes11CameraSampler
from ..scenes.scenes11 import Scenes11SceneOptions, find_textures, sample_scene
from ..sources import licences
from ..writers import FROM_OPTIONS, Example, Writer, register_writer
from .params import RenderedScenesParams
from .renderers import renderer_for, worker_threads

SOURCE = "scenes11"


@dataclasses.dataclass(frozen=True, kw_only=True)
class Scenes11Params(RenderedScenesParams):
    """``samples`` samples (pairs, or N views), ``samples_per_scene`` of them per scene (a
    unit), drawn from the ``split``'s random stream (``seed_stream``), with ``assets`` and
    ``textures`` (folders, or None) mixed in, rendered with ``render``. Releases before N views
    named the counts ``pairs`` and ``pairs_per_scene``. ``scene_views`` K: one scene record of
    at most K views per scene instead (:mod:`demon_data.jobs.rendered_scenes`)."""

    FORMER: ClassVar[dict[str, str]] = {**RenderedScenesParams.FORMER, "pairs": "samples",
                                        "pairs_per_scene": "samples_per_scene"}

    samples: int
    samples_per_scene: int
    size: tuple[int, int] = (256, 192)
    split: str = "train"
    seed_stream: tuple[int, ...] = ()
    assets: str | None = None
    textures: str | None = None
    render: RenderSettings = dataclasses.field(default_factory=RenderSettings)
    scene: Scenes11SceneOptions = dataclasses.field(default_factory=Scenes11SceneOptions)
    cameras: Scenes11CameraOptions = dataclasses.field(default_factory=Scenes11CameraOptions)


def job(params: Scenes11Params, units_per_shard: int) -> Job:
    return WRITER.job("scenes11", params.split, num_units=math.ceil(params.samples / params.samples_per_scene),
                      units_per_shard=units_per_shard, params=params)


def samples_in_unit(params: Scenes11Params, unit: int) -> int:
    return min(params.samples_per_scene, params.samples - unit * params.samples_per_scene)


def sample_unit(params: Scenes11Params, unit: int, skipped: Counter | None = None, record: bool = False):
    """Scene ``unit`` and its checked cameras (no Blender): ``(scene, sampler, groups)``, each
    group the ``views - 1`` camera pairs of one sample, sharing the key camera; with ``record``
    the sampler's rejections keep each decision's line.

    Unreadable assets are replaced and counted in ``skipped`` when it is given, else raise.
    """
    width, height = params.size
    rng = unit_rng(params.seed, unit, *params.seed_stream)
    assets = find_assets(params.assets) if params.assets else ()
    textures = find_textures(params.textures) if params.textures else ()
    scene = sample_scene(rng, params.scene, f"{unit:06d}", assets, params.assets, textures, skipped=skipped)
    sampler = Scenes11CameraSampler(scene, width, height, params.cameras, Rejections(lines=[] if record else None))
    if params.scene_views:
        return scene, sampler, sampler.sample_scenes(rng, 1, params.scene_views, params.source_separation)
    groups = sampler.sample_views(rng, samples_in_unit(params, unit), params.views, params.source_separation)
    return scene, sampler, groups


def scenes11_unit(params: dict, unit: int, *, record: bool = False) -> UnitResult:
    """Render the samples of Scenes11 scene ``unit`` (``params``: :meth:`Scenes11Params.to_dict`);
    with ``record``, each camera proposal's decision too."""
    params = Scenes11Params.read(params)
    timings: dict[str, float] = {}
    skipped = Counter()
    with timed(timings, "sample"):
        scene, sampler, groups = sample_unit(params, unit, skipped, record)
    settings = dataclasses.replace(params.render, seed=params.seed, threads=worker_threads())
    cameras = [c for group in groups for c in (group[0].camera1, *(p.camera2 for p in group))]
    views = render_scene(scene, cameras, settings, timings) if cameras else []
    records = []
    recorded = params.to_dict()
    options = {key: recorded[key] for key in ("scene", "cameras", "render", "assets", "textures")}
    with timed(timings, "encode"):
        for index, group in enumerate(groups):
            rendered = views[index * (len(group) + 1):(index + 1) * (len(group) + 1)]
            generator = {"seed": params.seed, "scene_unit": unit, **params.numbered(index), "options": options,
                         "scene": scene.summary()}
            records.append(scene_sample(params, index, scene, group, rendered, generator).encode(params.codec))
    counters = {f"{params.noun}s": len(records), "scenes": 1, **skipped, **rejection_counters(sampler.rejections)}
    lines = [{"scene": scene.name, **line} for line in sampler.rejections.lines or ()]
    return UnitResult(records=records, counters=counters, timings=timings, decisions=lines)


_EXAMPLE = ("render-scenes11", "--n", "4", "--seed", "8", "--size", "64x48", "--samples", "2", "--pairs-per-scene", "2",
            "--samples-per-shard", "2")
WRITER = register_writer(Writer(
    id="scenes11", unit=scenes11_unit, licence=licences.SCENES11, rebuild=FROM_OPTIONS, unit_field="scene_unit",
    examples=(Example("scenes11-cycles", _EXAMPLE), Example("scenes11-cycles-views3", (*_EXAMPLE, "--views", "3")),
              Example("scenes11-workbench", (*_EXAMPLE, "--engine", "workbench")),
              Example("scenes11-scenes", ("render-scenes11", "--n", "2", "--seed", "8", "--size", "64x48", "--samples",
                                          "2", "--scene-views", "4", "--samples-per-shard", "1"))),
))


def render_scene(scene, cameras, settings, timings: dict) -> list:
    """Build the scene description ``scene`` in Blender, render ``cameras`` and read the views back."""
    renderer = renderer_for(settings)
    state = renderer.build(scene, cameras[0].width, cameras[0].height, timings)
    return renderer.render(state, cameras, timings)


def scene_sample(params: Scenes11Params, index, scene, group, rendered, generator: dict) -> Sample:
    """Sample ``index``: the key view (view 1, its normals with ``render.normals``) and the source
    views of ``group`` (its pairs), each with its scores against the key view; source depth with
    ``depth_all``; with ``scene_views``, the scene record of every view (:mod:`.rendered_scenes`)."""
    if params.scene_views:
        from .rendered_scenes import scene_record

        return scene_record(group, rendered, generator, min_visible=params.cameras.min_visible,
                            normals=params.render.normals, source=SOURCE, scene=scene.name, metric_scale=False)
    key, key_camera = rendered[0], group[0].camera1
    views = [View(key.image, np.asarray(key_camera.K), f"{index:02d}a", np.asarray(key_camera.R),
                  np.asarray(key_camera.t), key.depth, key.normals if params.render.normals else None)]
    for number, (pair, view) in enumerate(zip(group, rendered[1:]), 1):
        c1, c2 = pair.camera1, pair.camera2
        r12, t12 = geometry.relative_motion(c1.R, c1.t, c2.R, c2.t)
        views.append(View(view.image, np.asarray(c2.K), f"{index:02d}{chr(ord('a') + number)}", np.asarray(c2.R),
                          np.asarray(c2.t), view.depth if params.depth_all else None,
                          scores=pair_scores(key.depth, view.depth, c1.K, r12, t12)))
    return Sample(views=views, source=SOURCE, scene=scene.name, metric_scale=False, motion_known=True,
                  generator=generator)
