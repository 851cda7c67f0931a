"""The ``render-blendswap`` job: a unit is one annotated .blend scene and a block of its pairs.

The unit checks the scene file against its annotation (sha256), opens it with its own
materials and lights, ready to render as its author meant (with the scene-file renderer its
render settings name, :func:`.renderers.scene_file_renderer_for`), exports the triangles camera
rays meet for the camera checks, sets the scene's exposure (:mod:`demon_data.blendswap.exposure`)
and renders pairs sampled with :class:`demon_data.blendswap.sampling.PairSampler` whose views
carry enough information (:func:`render_informative`), and encodes them: samples of a key view
and N - 1 source views (:meth:`PairSampler.sample_views`; N = 2: pairs), or with
``--scene-views K`` one scene record of at most K views per unit
(:meth:`PairSampler.sample_scenes`, :mod:`demon_data.jobs.rendered_scenes`). A scene that
changed, does not open or fails its annotation's checks is skipped with its reason.
"""

from __future__ import annotations

import collections
import dataclasses
import json

import numpy as np
import trimesh  # noqa: F401  (the units' scene meshes: the pool's forkserver loads it once for all workers)

from render.render_settings import RenderSettings

from ..annotations.checks import scene_problems
from ..annotations.format import Annotation, parse_annotation
from ..blendswap.exposure import scene_exposure
from ..blendswap.information import information_rejection
from ..blendswap.sampling import PairOptions, SampledPair, measure_free_space, scene_sampler
from ..blendswap.shortfall import SceneYield, scene_yields
from ..blendswap.space import SceneSpace, scene_meshes
from ..blendswap.scene_cameras import SceneCamera
from ..errors import count_skip
from ..executors import Job, UnitResult, counters_of_scene, rejection_counters, scene_counters, timed, unit_rng
from ..geometry import np as geometry
from ..hashing import sha256_of
from ..recent import RecentResults
from ..sample import Sample, View, pair_scores
from ..scenes.camera_sampler import Rejections
from ..scenes.renderer import SceneLoadError
from ..shards.contents import manifest_scene_counts
from ..sources import licences
from ..writers import FROM_OPTIONS, Example, Writer, register_writer
from .params import RenderedScenesParams
from .renderers import scene_file_renderer_for, worker_threads

SOURCE = "blendswap"


#: What the job skips and counts (``blocks skipped: <reason>``, a block being a unit).
SKIPPED_UNITS = ("blocks",)


@dataclasses.dataclass(frozen=True)
class BlendScene:
    """An annotated scene: its .blend ``file``, the ``annotation_file`` and its content (JSON)."""

    file: str
    annotation_file: str
    annotation: dict


@dataclasses.dataclass(frozen=True)
class Block:
    """A work unit: ``pairs`` samples of scene number ``scene``, numbered from ``first``."""

    scene: int
    first: int
    pairs: int


@dataclasses.dataclass(frozen=True, kw_only=True)
class BlendswapParams(RenderedScenesParams):
    """The ``blocks`` of the annotated ``scenes``, drawn with ``cameras`` at ``size`` and
    rendered with ``render``; ``keep_scene_settings`` keeps each scene's own Cycles settings,
    ``auto_exposure`` exposes a scene from probe renders (unless its annotation sets it),
    ``persistent_data`` keeps the synchronised scene in Cycles between a unit's views.
    ``scene_views`` K: scene records of at most K views instead (a block of one each)."""

    scenes: tuple[BlendScene, ...]
    blocks: tuple[Block, ...]
    size: tuple[int, int] = (256, 192)
    keep_scene_settings: bool = False
    auto_exposure: bool = True
    persistent_data: bool = True
    render: RenderSettings = dataclasses.field(default_factory=RenderSettings)
    cameras: PairOptions = dataclasses.field(default_factory=PairOptions)


def job(params: BlendswapParams, units_per_shard: int) -> Job:
    names = [params.scenes[block.scene].annotation["name"] for block in params.blocks]
    return WRITER.job("blendswap", "train", num_units=len(params.blocks), units_per_shard=units_per_shard,
                      params=params, unit_names=[f"{name}:{block.first}" for name, block in zip(names, params.blocks)],
                      progress_counters=(f"{params.noun}s",) if params.scene_views else ("pairs",))


def yields(params: BlendswapParams, report) -> list[SceneYield]:
    """What each scene of a run's shards (``report``: :class:`demon_data.executors.RunReport`,
    shards already complete included) yielded against what its blocks asked, and its main
    rejection; units that failed ask nothing (the summary names them). None known (empty) where
    a shard's entry does not count its samples by scene (a manifest older than those counts)."""
    counts = manifest_scene_counts({"shards": report.entries})
    if counts is None:
        return []
    asked: dict[str, int] = {}
    for entry in report.entries:
        failed = {failure["unit"] for failure in entry.get("failed_units", ())}
        for unit in (unit for unit in range(*entry["units"]) if unit not in failed):
            block = params.blocks[unit]
            name = params.scenes[block.scene].annotation["name"]
            asked[name] = asked.get(name, 0) + block.pairs
    reasons = {name: {key.split(": ", 1)[1]: count for key, count in counters_of_scene(name, report.counters).items()
                      if key.startswith(("rejected: ", "blocks skipped: "))} for name in asked}
    return scene_yields(asked, counts.get(SOURCE, {}), reasons)  # in the scenes' order, as their blocks are


#: The exposures of the scenes this process rendered blocks of last. The probes are drawn by the
#: run's seed and the scene, not the block (renders do not depend on what a worker rendered
#: before), so every block of a scene gets the same exposure: its probes are rendered once.
_EXPOSURES = RecentResults(4)


def blendswap_unit(params: dict, unit: int, *, record: bool = False) -> UnitResult:
    """Render the sample block ``unit`` (``params``: :meth:`BlendswapParams.to_dict`); with
    ``record``, each camera proposal's and rendered sample's decision too."""
    params = BlendswapParams.read(params)
    block = params.blocks[unit]
    entry = params.scenes[block.scene]
    annotation = parse_annotation(entry.annotation, entry.annotation_file)
    timings: dict[str, float] = {}
    renderer = scene_file_renderer_for(dataclasses.replace(params.render, seed=params.seed, threads=worker_threads()))
    with timed(timings, "load"):
        if sha256_of(entry.file) != annotation.sha256:
            return _skipped(annotation, "scene_changed", f"{entry.file}: changed since it was annotated (sha256 "
                                                         f"differs from {entry.annotation_file})")
        try:
            opened = renderer.open(entry.file)
        except SceneLoadError as error:
            return _skipped(annotation, "unreadable_blend", str(error))
        state = opened.state
        mesh, stops = scene_meshes(renderer, opened)
        # The scene's cameras (framing and the content criterion's reference), read before a render moves the active one.
        cameras = [SceneCamera(*camera) for camera in renderer.cameras(state)]
    with timed(timings, "sample"):
        space = SceneSpace(mesh) if len(mesh.faces) else None
        width, height = params.size
        free = None if space is None else measure_free_space(space if stops is mesh else SceneSpace(stops), annotation,
                                                             params.cameras)
        problems = scene_problems(annotation, space, free, entry.annotation_file)
        if problems:
            return _skipped(annotation, problems[0].reason, problems[0].message)
        try:
            sampler = scene_sampler(space, free, annotation, cameras, width, height, params.cameras,
                                    Rejections(lines=[] if record else None))
        except ValueError as error:
            return _skipped(annotation, "framing_camera_missing", f"{entry.annotation_file}: {error}")
    recorded = params.to_dict()
    with timed(timings, "exposure"):
        run_and_scene = (json.dumps({k: v for k, v in recorded.items() if k != "blocks"}, sort_keys=True), block.scene)
        exposure = dict(_EXPOSURES.get(run_and_scene, lambda: scene_exposure(
            renderer, state, sampler, annotation, params.seed, block.scene, params.auto_exposure)))
    renderer.configure(state, width, height, dataclasses.replace(annotation.overrides, exposure=exposure["stops"]),
                       params.keep_scene_settings, params.persistent_data)
    rng = unit_rng(params.seed, unit)
    draw = lambda count: _draw(sampler, rng, count, params)  # noqa: E731
    rendered = render_informative(renderer, state, draw, block.pairs, timings, params.cameras, sampler.rejections)
    records = []
    options = {key: recorded[key] for key in ("cameras", "render", "keep_scene_settings", "auto_exposure",
                                              "persistent_data")}
    rendering = {"exposure": exposure, "scene_fixes": opened.changes}
    with timed(timings, "encode"):
        for index, (group, group_views) in enumerate(rendered, block.first):
            generator = {"seed": params.seed, "unit": unit, **params.numbered(index),
                         **_aims(group), "options": options, "annotation": annotation.to_json(), **rendering}
            records.append(scene_sample(params, index, annotation, group, group_views, generator).encode(params.codec))
    rejected = rejection_counters(sampler.rejections)
    counters = {"blocks": 1, f"{params.noun}s": len(records), **rejected,
                **scene_counters(annotation.scene_name, rejected)}
    lines = [{"scene": annotation.scene_name, **line} for line in sampler.rejections.lines or ()]
    return UnitResult(records=records, counters=counters, timings=timings, decisions=lines)


_EXAMPLE = ("render-blendswap", "--scenes", "{inputs}/scenes", "--annotations", "{inputs}/scenes/annotations", "--n", "4",
            "--pairs-per-scene", "4", "--pairs-per-unit", "2", "--samples-per-shard", "2", "--size", "64x48",
            "--samples", "1", "--seed", "3")
WRITER = register_writer(Writer(
    id="blendswap", unit=blendswap_unit, licence=licences.BLENDSWAP, rebuild=FROM_OPTIONS, unit_field="unit",
    examples=(Example("blendswap", _EXAMPLE), Example("blendswap-views3", (*_EXAMPLE, "--views", "3", "--depth-all")),
              Example("blendswap-scenes", ("render-blendswap", "--scenes", "{inputs}/scenes", "--annotations",
                                           "{inputs}/scenes/annotations", "--n", "2", "--scene-views", "4",
                                           "--samples-per-shard", "1", "--size", "64x48", "--samples", "1",
                                           "--seed", "3"))),
))


def _draw(sampler, rng, count: int, params: BlendswapParams) -> list[list[SampledPair]]:
    """Up to ``count`` samples' pairs: N-view samples, or scenes with ``scene_views``."""
    if params.scene_views:
        return sampler.sample_scenes(rng, count, params.scene_views, params.source_separation)
    return sampler.sample_views(rng, count, params.views, params.source_separation)


def render_informative(renderer, state, draw, wanted: int, timings: dict, options, rejections, rounds: int = 3):
    """Up to ``wanted`` ``(group, views)``: ``draw(count)`` samples groups of pairs sharing camera
    1 (a sample's key-source pairs), rendered as camera 1 then each pair's camera 2; a group is
    kept when all its views pass the information check (else ``rejections`` overrules the
    sampler's decision to keep it)."""
    kept = []
    for _ in range(rounds):
        with timed(timings, "sample"):
            groups = draw(wanted - len(kept))
        if not groups:
            break
        cameras = [c for group in groups for c in (group[0].camera1, *(pair.camera2 for pair in group))]
        views = iter(renderer.render(state, cameras, timings))
        lines = rejections.last_kept if rejections.recording else [None] * len(groups)
        for group, line in zip(groups, lines):
            group_views = [next(views) for _ in range(len(group) + 1)]
            reason = next(filter(None, (information_rejection(view.image, options.max_clipped, options.min_gradient)
                                        for view in group_views)), None)
            if reason is None:
                kept.append((group, group_views))
            else:
                rejections.overrule(line, reason)
        if len(kept) == wanted:
            break
    return kept


def _skipped(annotation: Annotation, reason: str, message: str) -> UnitResult:
    """A block of ``annotation``'s scene not rendered because the scene is bad; ``message`` names the file."""
    counters, examples = collections.Counter(blocks=1), {}
    counter = f"blocks skipped: {reason.replace('_', ' ')}"
    count_skip(counters, examples, counter, message)
    return UnitResult(counters={**counters, **scene_counters(annotation.scene_name, {counter: 1})}, examples=examples)


def _aims(group: list[SampledPair]) -> dict:
    """The sampled look-at target and each view's noisy aim, rounded for the generator meta."""
    aims = [group[0].aims[0], *(pair.aims[1] for pair in group)]
    return {"target": [round(float(v), 6) for v in group[0].target],
            "aims": [[round(float(v), 6) for v in aim] for aim in aims]}


def scene_sample(params: BlendswapParams, index: int, annotation: Annotation, group: list[SampledPair], views,
                 generator: dict) -> Sample:
    """Sample ``index`` of its scene (the frame names): the key view (camera 1 of ``group``'s
    pairs, its normals with ``render.normals``) and a source view per pair (its depth with
    ``depth_all``), each with its scores against the key view; lengths in metres when the
    annotation gives the unit; with ``scene_views``, the scene record of every view
    (:mod:`.rendered_scenes`), its frames ``{index:04d}_00``, ``{index:04d}_01``, ..."""
    if params.scene_views:
        from .rendered_scenes import scene_record

        return scene_record(group, views, generator, min_visible=params.cameras.min_visible,
                            normals=params.render.normals, frame=f"{index:04d}_", scale=annotation.metres_per_unit,
                            source=SOURCE, scene=annotation.scene_name,
                            metric_scale=annotation.metres_per_unit is not None)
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
                            np.asarray(camera.R), t, depth if number == 0 or params.depth_all else None,
                            view.normals if number == 0 and params.render.normals else None, scores))
    return Sample(views=samples, source=SOURCE, scene=annotation.scene_name,
                  metric_scale=annotation.metres_per_unit is not None, motion_known=True, generator=generator)
