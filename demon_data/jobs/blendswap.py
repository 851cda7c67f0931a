"""The ``render-blendswap`` job: a unit is one annotated .blend scene and a block of its pairs.

The unit checks the scene file against its annotation (sha256), opens it in Blender with its
own materials and lights, prepared for Cycles (the renderer its render settings name,
:mod:`.renderers`), exports the triangles camera rays meet for the camera checks, sets the
scene's exposure (:mod:`demon_data.blendswap.exposure`) and renders pairs sampled with :class:`demon_data.blendswap.sampling.PairSampler` whose views carry
enough information (:func:`render_informative`), and encodes them; with ``params["views"]``
samples of a key view and N - 1 source views (:meth:`PairSampler.sample_views`). A scene that
changed, does not open or fails its annotation's checks is skipped with its reason.
"""

from __future__ import annotations

import collections
from dataclasses import replace

import numpy as np

from render.blender import worker_threads
from render.blendswap import SceneLoadError, scene_cameras, scene_triangles
from render.settings import RenderSettings

from ..annotations.checks import scene_problems
from ..annotations.format import Annotation, parse_annotation
from ..blendswap.exposure import scene_exposure
from ..blendswap.framing import framing_of
from ..blendswap.information import information_rejection
from ..blendswap.sampling import PairOptions, PairSampler, SampledPair
from ..blendswap.space import SceneSpace
from ..blendswap.stage import SceneCamera
from ..errors import count_skip
from ..executors import Job, UnitResult, rejection_counters, timed, unit_rng
from ..geometry import np as geometry
from ..sample import MultiViewSample, PairSample, View, pair_scores, pose_matrix
from ..shards.writer import sha256_of
from ..sources.licences import BLENDSWAP
from .renderers import renderer_for

#: The terms of what this writer's samples are made from (``demon-data card``).
LICENCE = BLENDSWAP

SOURCE = "blendswap"


#: What the job skips and counts (``blocks skipped: <reason>``, a block being a unit).
SKIPPED_UNITS = ("blocks",)


def job(params: dict, units_per_shard: int) -> Job:
    """``params``: from :func:`demon_data.commands.render_blendswap.job_params`."""
    names = [params["scenes"][b["scene"]]["annotation"]["name"] for b in params["blocks"]]
    return Job(
        name="blendswap",
        split="train",
        num_units=len(params["blocks"]),
        units_per_shard=units_per_shard,
        unit_fn=blendswap_unit,
        unit_id="blendswap",
        params=params,
        unit_names=[f"{name}:{block['first']}" for name, block in zip(names, params["blocks"])],
        progress_counters=("pairs",),
    )


def blendswap_unit(params: dict, unit: int) -> UnitResult:
    """Render the pair block ``unit``."""
    block = params["blocks"][unit]
    entry = params["scenes"][block["scene"]]
    annotation = parse_annotation(entry["annotation"], entry["annotation_file"])
    timings: dict[str, float] = {}
    settings = RenderSettings(**params["render"], seed=params["seed"], threads=worker_threads())
    renderer = renderer_for(settings)
    with timed(timings, "load"):
        if sha256_of(entry["file"]) != annotation.sha256:
            return _skipped("scene_changed", f"{entry['file']}: changed since it was annotated (sha256 differs "
                                             f"from {entry['annotation_file']})")
        try:
            opened = renderer.open(entry["file"])
        except SceneLoadError as error:
            return _skipped("unreadable_blend", str(error))
        state, fixes = opened.state, opened.fixes
        mesh, _, _ = scene_triangles(state, fixes.see_through)
        # The scene's cameras where the annotation frames views by them, read before a render moves the active one.
        cameras = [SceneCamera(*camera) for camera in scene_cameras(state)] if annotation.framing else []
    with timed(timings, "sample"):
        space = SceneSpace(mesh) if len(mesh.faces) else None
        problems = scene_problems(annotation, space, mesh.bounds if space else None, entry["annotation_file"])
        if problems:
            return _skipped(problems[0].reason, problems[0].message)
        width, height = params["size"]
        options = PairOptions(**params["cameras"])
        try:
            framing = framing_of(annotation, space, cameras)
        except ValueError as error:
            return _skipped("framing_camera_missing", f"{entry['annotation_file']}: {error}")
        sampler = PairSampler(space, annotation, width, height, options, framing=framing)
    with timed(timings, "exposure"):
        exposure = scene_exposure(renderer, state, sampler, annotation, params["seed"], block["scene"],
                                  params.get("auto_exposure", True))
    renderer.configure(state, width, height, replace(annotation.overrides, exposure=exposure["stops"]),
                       params["keep_scene_settings"], params.get("persistent_data", True))
    rng, views = unit_rng(params["seed"], unit), params.get("views")
    if views is None:
        draw = lambda count: [[pair] for pair in sampler.sample_pairs(rng, count)]  # noqa: E731
    else:
        draw = lambda count: sampler.sample_views(rng, count, views["count"], views["source_separation"])  # noqa: E731
    rendered = render_informative(renderer, state, draw, block["pairs"], timings, options, sampler.rejections)
    records = []
    rendering = {"exposure": exposure, "scene_fixes": fixes.summary}
    with timed(timings, "encode"):
        for index, (group, group_views) in enumerate(rendered):
            if views is None:
                sample = pair_sample(params, unit, block["first"] + index, annotation, group[0], *group_views,
                                     rendering)
            else:
                sample = views_sample(params, unit, block["first"] + index, annotation, group, group_views,
                                      rendering)
            records.append(sample.encode(params.get("codec")))
    counters = {"blocks": 1, "pairs" if views is None else "samples": len(records),
                **rejection_counters(sampler.rejections)}
    return UnitResult(records=records, counters=counters, timings=timings)


def render_informative(renderer, state, draw, wanted: int, timings: dict, options, rejections, rounds: int = 3):
    """Up to ``wanted`` ``(group, views)``: ``draw(count)`` samples groups of pairs sharing camera
    1 (a pair alone, or an N-view sample's key-source pairs), rendered as camera 1 then each
    pair's camera 2; a group is kept when all its views pass the information check."""
    kept = []
    for _ in range(rounds):
        with timed(timings, "sample"):
            groups = draw(wanted - len(kept))
        if not groups:
            break
        cameras = [c for group in groups for c in (group[0].camera1, *(pair.camera2 for pair in group))]
        views = iter(renderer.render(state, cameras, timings))
        for group in groups:
            group_views = [next(views) for _ in range(len(group) + 1)]
            reason = next(filter(None, (information_rejection(view.image, options.max_clipped, options.min_gradient)
                                        for view in group_views)), None)
            if reason is None:
                kept.append((group, group_views))
            else:
                rejections[reason] += 1
        if len(kept) == wanted:
            break
    return kept


def _skipped(reason: str, message: str) -> UnitResult:
    """A block not rendered because its scene is bad; ``message`` names the file."""
    counters, examples = collections.Counter(blocks=1), {}
    count_skip(counters, examples, f"blocks skipped: {reason.replace('_', ' ')}", message)
    return UnitResult(counters=dict(counters), examples=examples)


def _generator(params: dict, unit: int, annotation: Annotation, rendering: dict | None, target, aims,
               **where) -> dict:
    return {
        "seed": params["seed"],
        "unit": unit,
        **where,
        "target": [round(float(v), 6) for v in target],
        "aims": [[round(float(v), 6) for v in aim] for aim in aims],
        "options": {key: params.get(key) for key in ("cameras", "render", "keep_scene_settings", "auto_exposure",
                                                     "persistent_data")},
        "annotation": annotation.to_json(),
        **(rendering or {}),
    }


def views_sample(params: dict, unit: int, index: int, annotation: Annotation, group: list[SampledPair], views,
                 rendering: dict | None = None) -> MultiViewSample:
    """An N-view sample: the key view (camera 1 of ``group``'s pairs) and a source view per
    pair, each with its scores against the key view, lengths as in :func:`pair_sample`."""
    scale = annotation.metres_per_unit or 1.0
    cameras = [group[0].camera1, *(pair.camera2 for pair in group)]
    depths = [(view.depth * scale).astype(np.float32) for view in views]
    samples = []
    for number, (camera, view, depth) in enumerate(zip(cameras, views, depths)):
        t = np.asarray(camera.t) * scale
        scores = {}
        if number:
            r12, t12 = geometry.relative_motion(cameras[0].R, np.asarray(cameras[0].t) * scale, camera.R, t)
            scores = pair_scores(depths[0], depth, cameras[0].K, r12, t12)
        samples.append(View(view.image, np.asarray(camera.K), f"{index:04d}{chr(ord('a') + number)}",
                            np.asarray(camera.R), t, depth if number == 0 or params.get("depth2") else None,
                            view.normals if number == 0 and params["render"].get("normals") else None, scores))
    return MultiViewSample(
        views=samples, source=SOURCE, scene=annotation.scene_name, metric_scale=annotation.metres_per_unit is not None,
        motion_known=True, generator=_generator(params, unit, annotation, rendering, group[0].target,
                                                [group[0].aims[0], *(pair.aims[1] for pair in group)], sample=index,
                                                views=params["views"]))


def pair_sample(params: dict, unit: int, index: int, annotation: Annotation, pair: SampledPair, view1, view2,
                rendering: dict | None = None) -> PairSample:
    """The pair with its motion and scores; lengths in metres when the annotation gives the unit.

    ``index`` numbers the pair within its scene (the frame names), ``unit`` is the work unit;
    ``rendering`` (the scene's exposure and what was changed for Cycles) joins the generator meta.
    """
    scale = annotation.metres_per_unit or 1.0
    c1, c2 = pair.camera1, pair.camera2
    t1, t2 = np.asarray(c1.t) * scale, np.asarray(c2.t) * scale
    depth1 = (view1.depth * scale).astype(np.float32)
    depth2 = (view2.depth * scale).astype(np.float32)
    r12, t12 = geometry.relative_motion(c1.R, t1, c2.R, t2)
    k = np.asarray(c1.K)
    generator = _generator(params, unit, annotation, rendering, pair.target, pair.aims, pair=index)
    return PairSample(
        image1=view1.image,
        image2=view2.image,
        depth1=depth1,
        K=k,
        R=r12,
        t=t12,
        source=SOURCE,
        scene=annotation.scene_name,
        frames=(f"{index:04d}a", f"{index:04d}b"),
        pose1=pose_matrix(c1.R, t1),
        pose2=pose_matrix(c2.R, t2),
        metric_scale=annotation.metres_per_unit is not None,
        motion_known=True,
        depth2=depth2 if params.get("depth2") else None,
        normals1=view1.normals if params["render"].get("normals") else None,
        scores=pair_scores(depth1, depth2, k, r12, t12),
        generator=generator,
    )
