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
import time

import numpy as np

from ..errors import InputError, count_skip
from ..executors import Job, UnitResult
from ..pairs.engine import filter_sequence
from ..pairs.presets import FilterSettings
from ..pairs.samples import make_sample, make_views_sample
from ..pairs.testset import diverse_pairs, quotas
from ..pairs.views import SOURCE_VIEWS, view_groups
from ..sources import assumptions
from ..sources.frames import SequenceError
from ..sources.registry import get_source


def job(params: dict) -> Job:
    """``params``: source, root, sequences, reader (the source's options), settings
    (FilterSettings.as_dict()), size (None: native), split, seed, strict, device, test_quota,
    for N > 2 views ``views`` (N): samples of a key frame and N - 1 partners, and
    ``depth_all`` where every view's depth is stored."""
    source = get_source(params["source"])
    return Job(name=source.shard_name, split=params["split"], num_units=len(params["sequences"]), units_per_shard=1,
               unit_fn=filter_unit, unit_id="video-filter", params=params, unit_names=params["sequences"],
               progress_counters=("frames", "candidates", "pairs kept"))


def job_params(source: str, root: str, sequences: list[str], reader: dict, settings: FilterSettings,
               size, split: str, seed: int, strict: bool, device: str, test_pairs: int, views: int = 2,
               depth_all: bool = False) -> dict:
    """The parameters of a filter job; a test split spreads ``test_pairs`` samples over the
    sequences. Pairs (``views`` 2) without ``depth_all`` (every view's depth) keep the
    parameters, and so the bytes, they always had."""
    params = {
        "source": source, "root": root, "sequences": sequences, "reader": reader, "settings": settings.as_dict(),
        "size": None if size is None else list(size), "split": split, "seed": seed, "strict": strict,
        "device": device, "test_quota": quotas(test_pairs, len(sequences)) if split == "test" else None,
    }
    return {**params, **({"views": views} if views > 2 else {}), **({"depth_all": True} if depth_all else {})}


def filter_unit(params: dict, unit: int):
    """Work unit: filter sequence ``params['sequences'][unit]`` into encoded pair records."""
    start = time.perf_counter()
    name = params["sequences"][unit]
    counters, examples = collections.Counter(sequences=1), {}
    try:
        sequence = get_source(params["source"]).read(params["root"], name, params["reader"])
    except SequenceError as error:
        if params["strict"]:
            raise InputError(str(error)) from None
        count_skip(counters, examples, f"sequences skipped: {error.reason}", error)
        return UnitResult([], dict(counters), {"read": time.perf_counter() - start}, examples)
    read_done = time.perf_counter()
    counters.update(assumptions.counted(sequence.assumptions))
    settings = FilterSettings.from_dict(params["settings"])
    result = filter_sequence(sequence, settings, np.random.SeedSequence([params["seed"], unit]),
                             strict=params["strict"], device=params.get("device", "cpu"))
    counters.update(result.counters)
    views = params.get("views", 2)
    pairs = result.pairs if views == 2 else view_groups(result.pairs, views, counters)
    if params["split"] == "test":
        quota = params["test_quota"][unit]
        pairs = diverse_pairs(pairs, quota) if views == 2 else diverse_pairs(pairs, quota, lambda group: group.frames)
        counters["test pairs" if views == 2 else "test samples"] += len(pairs)
        counters["test quota unfilled"] += params["test_quota"][unit] - len(pairs)
    filtered = time.perf_counter()
    records, keys = [], set()
    for pair in pairs:
        sample = (make_sample if views == 2 else make_views_sample)(sequence, pair, result.frames, params)
        if sample.key in keys:  # released-code groups of different bins can repeat a pair
            counters["duplicate pairs dropped"] += 1
            continue
        keys.add(sample.key)
        records.append(sample.encode(params.get("codec")))
    counters["samples"] += len(records)
    if views > 2:
        counters[SOURCE_VIEWS] += (views - 1) * len(records)
    counters["frames decoded"] = result.frames.decodes
    return UnitResult(records, dict(counters), {
        "read": read_done - start, "filter": filtered - read_done, "encode": time.perf_counter() - filtered},
        result.examples)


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
