"""The ``synth`` job: a unit is one procedural scene and its samples (pairs, or N views with
``views``), ray-cast and encoded."""

from __future__ import annotations

import dataclasses
import math
import time

from ..executors import Job, UnitResult, rejection_counters, unit_rng
from ..geometry import np as gn
from ..sample import Sample, View
from ..scenes.camera_sampler import Rejections
from ..scenes.description import Camera
from ..scenes.source_views import SourceViews
from ..sources import licences
from ..synth.cameras import (SynthCameraOptions, propose_pair_and_key, propose_source, rejection_reason,
                             source_rejection)
from ..synth.raycast import render_depth
from ..synth.scene import SynthSceneOptions, sample_scene
from ..writers import FROM_OPTIONS, Example, Writer, register_writer
from .params import RendererParams, as_json
from .raycasters import SynthRayCaster

PREVIEW_SIZE = (32, 24)


@dataclasses.dataclass(frozen=True, kw_only=True)
class SynthParams(RendererParams):
    """``n`` samples, ``pairs_per_scene`` of them per scene (a unit), at ``size`` with
    ``supersample``^2 rays per pixel; ``normals``: the key view's normals (every rendered
    view's with ``depth_all``, N > 2)."""

    n: int
    pairs_per_scene: int = 4
    size: tuple[int, int] = (256, 192)
    supersample: int = 2
    normals: bool = False
    scene: SynthSceneOptions = dataclasses.field(default_factory=SynthSceneOptions)
    cameras: SynthCameraOptions = dataclasses.field(default_factory=SynthCameraOptions)


def job(params: SynthParams, units_per_shard: int) -> Job:
    return WRITER.job("synth", "train", num_units=math.ceil(params.n / params.pairs_per_scene),
                      units_per_shard=units_per_shard, params=params)


def synth_unit(params: dict, unit: int, *, record: bool = False) -> UnitResult:
    """Scene ``unit`` of a synth job (``params``: :meth:`SynthParams.to_dict`); with ``record``,
    each camera proposal's decision too."""
    params = SynthParams.read(params)
    rng = unit_rng(params.seed, unit)
    scene = sample_scene(rng, params.scene)
    k = gn.demon_intrinsics(*params.size)
    preview_k = gn.demon_intrinsics(*PREVIEW_SIZE)
    first = unit * params.pairs_per_scene
    count = min(params.pairs_per_scene, params.n - first)
    result = UnitResult(counters={"scenes": 1})
    rejections = Rejections(lines=[] if record else None)
    for index in range(count):
        rejections.draw = index
        started = time.perf_counter()
        poses = _accepted_views(rng, scene, params, preview_k, rejections)
        result.add_time("camera_sampling", time.perf_counter() - started)
        if poses is None:
            rejections.reject(f"{params.noun}_given_up", "sample")
            continue
        started = time.perf_counter()
        sample = _render_sample(scene, poses, k, params, unit, index)
        rendered = time.perf_counter()
        result.records.append(sample.encode(params.codec))
        result.add_time("raycast", rendered - started)
        result.add_time("encode", time.perf_counter() - rendered)
        result.count(f"{params.noun}s")
    result.counters.update(rejection_counters(rejections))
    result.decisions = [{"scene": f"{unit:06d}", **line} for line in rejections.lines or ()]
    return result


WRITER = register_writer(Writer(
    id="synth", unit=synth_unit, licence=licences.SYNTH, rebuild=FROM_OPTIONS, unit_field="unit", examples=(
        Example("synth", ("synth", "--n", "12", "--seed", "4", "--size", "64x48", "--pairs-per-scene", "2",
                          "--samples-per-shard", "4")),
        Example("synth-views3", ("synth", "--n", "6", "--seed", "4", "--size", "64x48", "--pairs-per-scene", "2",
                                 "--views", "3", "--depth-all")),
    ),
))


def _preview(scene, pose, preview_k):
    return render_depth(scene, *pose, preview_k, PREVIEW_SIZE)[0]


def _accepted_views(rng, scene, params: SynthParams, preview_k, rejections: Rejections):
    """The key camera's and ``params.views - 1`` source cameras' poses, or None: each try draws
    a key camera with a first source camera (as a pair), then further sources for that key."""
    options = params.cameras
    for _ in range(options.max_attempts):
        pose, key = propose_pair_and_key(rng, scene, options)
        preview1 = _preview(scene, pose[:2], preview_k)
        measured = {}
        reason = rejection_reason(scene, pose, preview1, _preview(scene, pose[2:], preview_k), preview_k,
                                  PREVIEW_SIZE, options, measured)
        if reason is None:
            sources, measures = _further_sources(rng, scene, params, key, [pose[2:]], preview1, preview_k, rejections)
            if sources is not None:
                rejections.keep([pose[:2], *sources], measured, measures or None)
                return [pose[:2], *sources]
            reason = "further_sources_given_up"
        rejections.reject(reason, "pair", (pose[:2], pose[2:]), measured)
    return None


def _further_sources(rng, scene, params: SynthParams, key, sources, preview1, preview_k, rejections: Rejections):
    """``sources`` extended to ``params.views - 1`` source cameras for ``key`` within
    ``max_attempts`` proposals for all further sources (or None), and what was measured of
    each further source kept. The separation is tested before the checks, which render a
    preview."""
    options = params.cameras
    measures = []

    def check(pose) -> bool:
        measured = {}
        reason = source_rejection(scene, key, pose, preview1, _preview(scene, pose, preview_k), preview_k,
                                  PREVIEW_SIZE, options, measured)
        if reason is not None:
            rejections.reject(reason, "source", ((key.R, key.t), pose), measured)
            return False
        measures.append(measured)
        return True

    tries = (propose_source(rng, key, options) for _ in range(options.max_attempts))
    growth = SourceViews((key.R, key.t), key.eye, params.source_separation, rejections,
                         centre=lambda pose: gn.camera_center(*pose), line=lambda pose: (pose, {}))
    return (sources if growth.grow(sources, params.views - 1, lambda: tries, check) else None), measures


def _render_sample(scene, poses, k, params: SynthParams, unit, index) -> Sample:
    """Views 1..N of sample ``index``: view 1 the key view with its depth (and normals), the
    others with theirs where ``depth_all`` asks for every view's depth."""
    renderer = SynthRayCaster(params.supersample)
    cameras = [Camera(r, t, k, *params.size) for r, t in poses]
    rendered = renderer.render(scene, cameras[:1]) + renderer.render(scene, cameras[1:], depth=params.depth_all)
    views = [View(image=view.image, K=k, frame=f"{len(poses) * index + number}", R=camera.R, t=camera.t,
                  depth=view.depth, normals=view.normals if params.normals else None)
             for number, (camera, view) in enumerate(zip(cameras, rendered))]
    generator = {"seed": params.seed, "unit": unit, **params.numbered(index), "scene": as_json(params.scene),
                 "cameras": as_json(params.cameras), "supersample": params.supersample}
    return Sample(views=views, source="synth", scene=f"{unit:06d}", metric_scale=True, motion_known=True,
                  generator=generator)
