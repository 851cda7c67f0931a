"""The ``filter-colmap`` job: a unit is one camera group of a COLMAP model through the pair filter."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..executors import Job, UnitResult
from ..pairs.engine import SequenceFilter, decision_lines
from ..pairs.presets import FilterSettings
from ..pairs.samples import filter_generator, make_sample, stores_source_depth
from ..pairs.view_selection import ranked_sources, view_scores
from ..pairs.views import ViewGroup, count_source_views, preferred_groups, sample_groups
from ..sample import is_pair_count
from ..scene_record import MIN_ROTATION
from ..sources import colmap, licences
from ..writers import RERUN, Example, Writer, register_writer
from .params import ViewsParams, added

#: The rejection of candidates that share no 3-D point with the key view (``--views``):
#: ``rejected: shared points``.
NO_SHARED_POINTS = "shared points"

#: Memory for decoded frames (numpy arrays and tensors, about 23 bytes a pixel); every image
#: is a candidate of every other, so the cache should hold the whole model where it can.
CACHE_BYTES = 2 << 30


@dataclasses.dataclass(frozen=True, kw_only=True)
class ColmapParams(ViewsParams):
    """The sparse ``model``, its ``images`` and ``depth`` maps (``depth_type``) of ``scene``;
    ``units``: the image ids of each camera group; samples at ``size`` (None: each camera's
    own) through the filter's ``settings``; for N > 2 views a key image and its N - 1
    best-scoring partners. ``scene_views`` K: scene records of at most K views instead, grown
    by covisibility and thinned by the baseline criterion or ``scene_min_rotation`` degrees
    (:mod:`demon_data.jobs.colmap_scenes`)."""

    model: str
    images: str
    depth: str
    depth_type: str = "geometric"
    scene: str
    units: tuple[tuple[int, ...], ...]
    size: tuple[int, int] | None
    split: str = "train"
    settings: FilterSettings
    seed: int = 0
    strict: bool = False
    device: str = "cpu"
    scene_views: int | None = added(None)
    scene_min_rotation: float = added(MIN_ROTATION)


def job(params: ColmapParams) -> Job:
    return WRITER.job("mvs", params.split, num_units=len(params.units), units_per_shard=1, params=params,
                      progress_counters=("candidates", "pairs kept"),
                      unit_names=[f"{params.scene} camera group {i}" for i in range(len(params.units))])


def cache_frames(sequence) -> int:
    """Decoded frames to keep: the whole sequence if it fits in :data:`CACHE_BYTES`."""
    width, height = sequence.size
    return max(8, min(len(sequence.frames), CACHE_BYTES // (23 * width * height)))


def colmap_unit(params: dict, unit: int, *, record: bool = False):
    """Work unit: filter one group of images of the model into encoded samples (``params``:
    :meth:`ColmapParams.to_dict`); with ``record``, every candidate's decision too."""
    params = ColmapParams.read(params)
    start = time.perf_counter()
    model = colmap.read_model(params.model)
    sequence = colmap.colmap_sequence(model, list(params.units[unit]), params.images, params.depth, params.scene,
                                      params.size, params.depth_type)
    read = time.perf_counter()
    if params.scene_views:
        from .colmap_scenes import scene_unit

        return scene_unit(sequence, point_scores(model, sequence)[1], params, unit, record, (start, read))
    seed = np.random.SeedSequence([params.seed, unit])
    pair_filter = SequenceFilter(sequence, params.settings, seed, strict=params.strict, device=params.device,
                                 cache_frames=cache_frames(sequence), record=record)
    groups, lines = camera_group_samples(model, sequence, pair_filter, params.views)
    counters, frames = pair_filter.counters, pair_filter.frames
    filtered = time.perf_counter()
    counters["sequences"] += 1
    generator = filter_generator(params.settings, params.size, params.split, params.seed, params.views,
                                 depth_type=params.depth_type)
    source_depth = stores_source_depth(params.settings, params.depth_all)
    # Frames are resampled when decoded, so the samples keep them as they are.
    records = [make_sample(sequence, group, frames, None, source_depth, generator, metric_scale=False)
               .encode(params.codec) for group in groups]
    count_source_views(counters, params.views, len(records))
    counters["samples"] += len(records)
    counters["frames decoded"] = frames.decodes
    return UnitResult(records, dict(counters), {"read": read - start, "filter": filtered - read,
                                                "encode": time.perf_counter() - filtered}, pair_filter.examples,
                      lines)


_DENSE = "{inputs}/colmap/plane-scene/dense"
_EXAMPLE = ("filter-colmap", "--model", f"{_DENSE}/sparse", "--images", f"{_DENSE}/images", "--depth",
            f"{_DENSE}/stereo/depth_maps", "--size", "64x48")
WRITER = register_writer(Writer(
    id="colmap", unit=colmap_unit, licence=licences.COLMAP, rebuild=RERUN,
    examples=(Example("filter-colmap", _EXAMPLE), Example("filter-colmap-views3", (*_EXAMPLE, "--views", "3")),
              Example("filter-colmap-scenes", (*_EXAMPLE, "--scene-views", "4"))),
))


def camera_group_samples(model: colmap.Model, sequence, pair_filter: SequenceFilter,
                         views: int) -> tuple[list[ViewGroup], list[dict]]:
    """The samples of one camera group: each pair the filter keeps, or for N > 2 views each
    key image with the N - 1 best partners by the view-selection score that pass every
    criterion, their partners' scores with that score and the points they share; and the
    decision lines where the filter records (each candidate's with its view-selection score)."""
    if is_pair_count(views):
        result = pair_filter.run()
        lines = [] if result.decisions is None else decision_lines(sequence, result.decisions, result.pairs,
                                                                   result.sharpness)
        return sample_groups(result.pairs, views, pair_filter.counters), lines
    preferences, measures = source_preferences(model, sequence, pair_filter)
    groups = preferred_groups(pair_filter, preferences, views, pair_filter.counters)
    for group in groups:
        for pair in group.partners:
            pair.scores.update(measures[group.i, pair.j])
    if pair_filter.decisions is None:
        return groups, []
    lines = decision_lines(sequence, pair_filter.decisions)
    for line in lines:
        line["measurements"].update(measures.get(tuple(line["index"]), {}))
    return groups, lines


def source_preferences(model: colmap.Model, sequence, pair_filter: SequenceFilter) -> tuple[dict, dict]:
    """``(preferences, measures)``: each reference frame's candidate source views, best MVS
    view-selection score first (:mod:`demon_data.pairs.view_selection`), and by ``(i, j)`` the
    ``view_score`` and ``shared_points`` a partner's scores keep. Usable frames within the
    filter's window that share no 3-D point with the reference are candidates rejected as
    :data:`NO_SHARED_POINTS` (before the filter's own criteria)."""
    score, shared = point_scores(model, sequence)
    window = pair_filter.settings.window
    preferences = {}
    for i in pair_filter.usable[:: pair_filter.settings.stride]:
        others = {j for j in pair_filter.usable if j != i and (window is None or abs(j - i) <= window)}
        preferences[i] = [j for j in ranked_sources(score, shared, i) if j in others]
        for j in sorted(others - set(preferences[i])):
            pair_filter.reject(i, j, NO_SHARED_POINTS, {"shared_points": int(shared[i, j])})
    measures = {(i, j): {"view_score": round(float(score[i, j]), 6), "shared_points": int(shared[i, j])}
                for i, ranked in preferences.items() for j in ranked}
    return preferences, measures


def point_scores(model: colmap.Model, sequence) -> tuple[np.ndarray, np.ndarray]:
    """``(score, shared)`` of the sequence's frames by their index: the MVS view-selection
    score and the 3-D points two frames both observe (:func:`~demon_data.pairs.view_selection.view_scores`)."""
    by_name = {image.name: image for image in model.images.values()}
    observed = [by_name[frame.name].point3D_ids for frame in sequence.frames]
    centres = np.array([-np.asarray(frame.R).T @ np.asarray(frame.t) for frame in sequence.frames])
    return view_scores(centres, observed, model.points)
