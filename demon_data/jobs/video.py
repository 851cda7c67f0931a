"""The video filter job (``filter-sun3d``, ``filter-rgbd``, any registered video source): a
unit is one sequence.

A unit reads its sequence with the source's reader (:mod:`demon_data.sources.registry`),
counts what the reader assumed about it (``assumed: <line>``), runs
:mod:`demon_data.pairs.engine` on it, resamples each kept pair to DeMoN's intrinsics
(or keeps it native) and encodes it. Bad input is counted as a skipped sequence or frame;
with ``strict`` the first one stops the run with a one-line error naming the file.
"""

from __future__ import annotations

import collections
import dataclasses
import time

import numpy as np

from ..errors import InputError, count_skip
from ..executors import Job, UnitResult
from ..pairs.engine import decision_lines, filter_sequence
from ..pairs.presets import FilterSettings
from ..pairs.samples import filter_generator, make_sample, stores_source_depth
from ..scene_record import MIN_ROTATION
from ..pairs.testset import diverse_pairs, quotas
from ..pairs.views import count_source_views, sample_groups
from ..sources import assumptions
from ..sources.frames import SequenceError
from ..sources.registry import get_source
from ..writers import FROM_SOURCES, VIDEO_FILTER, Example, Writer, register_writer
from .params import ViewsParams, added


@dataclasses.dataclass(frozen=True, kw_only=True)
class VideoParams(ViewsParams):
    """The ``sequences`` of video ``source`` under ``root`` (read with the source's ``reader``
    options) through the filter's ``settings``, resampled to ``size`` (None: native); a test
    split keeps ``test_quota[unit]`` diverse samples of sequence ``unit``; ``strict`` stops at
    the first bad file; the criteria run on ``device``. ``scene_views`` K: scene records of at
    most K views instead of pairs, thinned by the baseline criterion or ``scene_min_rotation``
    degrees (:mod:`demon_data.jobs.video_scenes`)."""

    source: str
    root: str
    sequences: tuple[str, ...]
    reader: dict
    settings: FilterSettings
    size: tuple[int, int] | None
    split: str = "train"
    seed: int = 0
    strict: bool = False
    device: str = "cpu"
    test_quota: tuple[int, ...] | None = None
    scene_views: int | None = added(None)
    scene_min_rotation: float = added(MIN_ROTATION)

    @classmethod
    def planned(cls, test_pairs: int, **fields) -> "VideoParams":
        """The parameters with a test split's ``test_pairs`` samples spread over the sequences."""
        params = cls(**fields)
        if params.split != "test":
            return params
        return dataclasses.replace(params, test_quota=tuple(quotas(test_pairs, len(params.sequences))))


def job(params: VideoParams) -> Job:
    source = get_source(params.source)
    return WRITER.job(source.shard_name, params.split, num_units=len(params.sequences), units_per_shard=1,
                      params=params, unit_names=list(params.sequences),
                      progress_counters=("frames", "candidates", "pairs kept"))


def filter_unit(params: dict, unit: int, *, record: bool = False):
    """Work unit: filter sequence ``sequences[unit]`` into encoded samples (``params``:
    :meth:`VideoParams.to_dict`); with ``record``, every candidate's decision too."""
    params = VideoParams.read(params)
    start = time.perf_counter()
    name = params.sequences[unit]
    counters, examples = collections.Counter(sequences=1), {}
    try:
        sequence = get_source(params.source).read(params.root, name, params.reader)
    except SequenceError as error:
        if params.strict:
            raise InputError(str(error)) from None
        count_skip(counters, examples, f"sequences skipped: {error.reason}", error)
        return UnitResult([], dict(counters), {"read": time.perf_counter() - start}, examples)
    read_done = time.perf_counter()
    counters.update(assumptions.counted(sequence.assumptions))
    if params.scene_views:
        return _scene_unit(sequence, params, unit, counters, examples, record, (start, read_done))
    result = filter_sequence(sequence, params.settings, np.random.SeedSequence([params.seed, unit]),
                             strict=params.strict, device=params.device, record=record)
    counters.update(result.counters)
    groups = sample_groups(result.pairs, params.views, counters)
    if params.split == "test":
        quota = params.test_quota[unit]
        groups = diverse_pairs(groups, quota, lambda group: group.frames)
        counters[f"test {params.noun}s"] += len(groups)
        counters["test quota unfilled"] += quota - len(groups)
    filtered = time.perf_counter()
    source_depth = stores_source_depth(params.settings, params.depth_all)
    generator = filter_generator(params.settings, params.size, params.split, params.seed, params.views)
    records, keys = [], set()
    for group in groups:
        sample = make_sample(sequence, group, result.frames, params.size, source_depth, generator, params.root)
        if sample.key in keys:  # released-code groups of different bins can repeat a pair
            counters["duplicate pairs dropped"] += 1
            continue
        keys.add(sample.key)
        records.append(sample.encode(params.codec))
    counters["samples"] += len(records)
    count_source_views(counters, params.views, len(records))
    counters["frames decoded"] = result.frames.decodes
    return UnitResult(records, dict(counters), {
        "read": read_done - start, "filter": filtered - read_done, "encode": time.perf_counter() - filtered},
        result.examples, decision_lines(sequence, result.decisions, result.pairs, result.sharpness) if record else [])


def _scene_unit(sequence, params: VideoParams, unit: int, counters, examples, record: bool, times) -> UnitResult:
    """Work unit of ``--scene-views``: the sequence's scene records."""
    from .video_scenes import scene_records

    records, skipped, lines = scene_records(sequence, params, np.random.SeedSequence([params.seed, unit]), counters,
                                            examples, record)
    start, read_done = times
    return UnitResult(records, dict(counters), {"read": read_done - start, "scenes": time.perf_counter() - read_done},
                      {**examples, **skipped}, lines)


_SMALL = ("--size", "64x48", "--stride", "3", "--window", "8", "--seed", "1")
_REAL = ("--size", "64x48")
#: The real TUM frames in each layout (made where they are present), and as they are.
_REAL_EXAMPLES = (
    Example("real-filter-rgbd", ("filter-rgbd", "--root", "{inputs}/real-tum", *_REAL), needs="real-tum"),
    Example("real-filter-rgbd-views3", ("filter-rgbd", "--root", "{inputs}/real-tum", *_REAL, "--views", "3"),
            needs="real-tum"),
    Example("real-filter-sun3d", ("filter-sun3d", "--root", "{inputs}/real-sun3d", *_REAL), needs="real-tum"),
    Example("real-filter-7scenes", ("filter-7scenes", "--root", "{inputs}/real-7scenes", *_REAL), needs="real-tum"),
    Example("real-filter-scannet", ("filter-scannet", "--root", "{inputs}/real-scannet", *_REAL), needs="real-tum"),
    Example("real-filter-rgbd-native", ("filter-rgbd", "--root", "{real_tum}", "--size", "native", "--stride", "4",
                                        "--window", "8"), needs="real-tum"),
)
WRITER = register_writer(Writer(
    id=VIDEO_FILTER, unit=filter_unit, licence=None, rebuild=FROM_SOURCES, examples=(
        Example("filter-sun3d", ("filter-sun3d", "--root", "{inputs}/sun3d", *_SMALL)),
        Example("filter-rgbd", ("filter-rgbd", "--root", "{inputs}/tum", *_SMALL)),
        *_REAL_EXAMPLES,
    ),
))


# -- checking sequences before the run ----------------------------------------------------------

def check_metadata(source: str, root: str, reader: dict, names: list[str]) -> None:
    """Under --strict: read every sequence's lists and poses first, so that bad metadata stops
    the run before any work with a one-line error (pixel data is checked as it is decoded)."""
    source = get_source(source)
    for name in names:
        try:
            sequence = source.read(root, name, reader)
        except SequenceError as error:
            raise InputError(str(error)) from None
        bad = next((f.problem for f in sequence.frames if f.problem), None)
        if bad:
            raise InputError(bad[1])
