"""The ``filter-colmap`` job: a unit is one camera group of a COLMAP model through the pair filter."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..executors import Job, UnitResult
from ..pairs.engine import SequenceFilter
from ..pairs.presets import FilterSettings
from ..pairs.samples import filter_generator, make_sample, stores_source_depth
from ..pairs.view_selection import ranked_sources, view_scores
from ..pairs.views import ViewGroup, count_source_views, preferred_groups
from ..sample import is_pair_count
from ..sources import colmap
from .params import ViewsParams

#: The rejection counter of candidates that share no 3-D point with the key view (``--views``).
NO_SHARED_POINTS = "rejected: shared points"

#: Memory for decoded frames (numpy arrays and tensors, about 23 bytes a pixel); every image
#: is a candidate of every other, so the cache should hold the whole model where it can.
CACHE_BYTES = 2 << 30


@dataclasses.dataclass(frozen=True, kw_only=True)
class ColmapParams(ViewsParams):
    """The sparse ``model``, its ``images`` and ``depth`` maps (``depth_type``) of ``scene``;
    ``units``: the image ids of each camera group; samples at ``size`` (None: each camera's
    own) through the filter's ``settings``; for N > 2 views a key image and its N - 1
    best-scoring partners."""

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


def job(params: ColmapParams) -> Job:
    return Job(name="mvs", split=params.split, num_units=len(params.units), units_per_shard=1,
               unit_fn=colmap_unit, unit_id="colmap", params=params.to_dict(), params_type=ColmapParams,
               progress_counters=("candidates", "pairs kept"),
               unit_names=[f"{params.scene} camera group {i}" for i in range(len(params.units))])


def cache_frames(sequence) -> int:
    """Decoded frames to keep: the whole sequence if it fits in :data:`CACHE_BYTES`."""
    width, height = sequence.size
    return max(8, min(len(sequence.frames), CACHE_BYTES // (23 * width * height)))


def colmap_unit(params: dict, unit: int):
    """Work unit: filter one group of images of the model into encoded samples (``params``:
    :meth:`ColmapParams.to_dict`)."""
    params = ColmapParams.read(params)
    start = time.perf_counter()
    model = colmap.read_model(params.model)
    sequence = colmap.colmap_sequence(model, list(params.units[unit]), params.images, params.depth, params.scene,
                                      params.size, params.depth_type)
    read = time.perf_counter()
    seed = np.random.SeedSequence([params.seed, unit])
    pair_filter = SequenceFilter(sequence, params.settings, seed, strict=params.strict, device=params.device,
                                 cache_frames=cache_frames(sequence))
    groups = camera_group_samples(model, sequence, pair_filter, params.views)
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
                                                "encode": time.perf_counter() - filtered}, pair_filter.examples)


def camera_group_samples(model: colmap.Model, sequence, pair_filter: SequenceFilter, views: int) -> list[ViewGroup]:
    """The samples of one camera group: each pair the filter keeps, or for N > 2 views each
    key image with the N - 1 best partners by the view-selection score that pass every
    criterion, their partners' scores with that score and the points they share."""
    if is_pair_count(views):
        return [ViewGroup(pair.i, [pair]) for pair in pair_filter.run().pairs]
    preferences, measures = source_preferences(model, sequence, pair_filter)
    groups = preferred_groups(pair_filter, preferences, views, pair_filter.counters)
    for group in groups:
        for pair in group.partners:
            pair.scores.update(measures[group.i, pair.j])
    return groups


def source_preferences(model: colmap.Model, sequence, pair_filter: SequenceFilter) -> tuple[dict, dict]:
    """``(preferences, measures)``: each reference frame's candidate source views, best MVS
    view-selection score first (:mod:`demon_data.pairs.view_selection`), and by ``(i, j)`` the
    ``view_score`` and ``shared_points`` a partner's scores keep. Usable frames within the
    filter's window that share no 3-D point with the reference are candidates rejected as
    :data:`NO_SHARED_POINTS`."""
    by_name = {image.name: image for image in model.images.values()}
    observed = [by_name[frame.name].point3D_ids for frame in sequence.frames]
    centres = np.array([-np.asarray(frame.R).T @ np.asarray(frame.t) for frame in sequence.frames])
    score, shared = view_scores(centres, observed, model.points)
    window, counters = pair_filter.settings.window, pair_filter.counters
    preferences = {}
    for i in pair_filter.usable[:: pair_filter.settings.stride]:
        others = {j for j in pair_filter.usable if j != i and (window is None or abs(j - i) <= window)}
        preferences[i] = [j for j in ranked_sources(score, shared, i) if j in others]
        counters["candidates"] += len(others) - len(preferences[i])
        counters[NO_SHARED_POINTS] += len(others) - len(preferences[i])
    measures = {(i, j): {"view_score": round(float(score[i, j]), 6), "shared_points": int(shared[i, j])}
                for i, ranked in preferences.items() for j in ranked}
    return preferences, measures
