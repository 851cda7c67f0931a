"""The ``select-nyu`` job: a unit is one labeled frame and the next sufficiently different raw frame."""

from __future__ import annotations

import collections
import dataclasses
import sys
import time

import h5py  # noqa: F401  (the units read the labeled file: the pool's forkserver loads it once for all workers)

from .. import decision_lines as record_lines
from ..errors import count_skip
from ..executors import Job, UnitResult
from ..sources import licences, nyu
from ..writers import RERUN, Example, Writer, register_writer
from .params import WriterParams


#: What the job skips and counts: labeled frames whose raw input is missing or unreadable
#: (``labeled frames skipped: <reason>``); frames with no raw frame over the threshold are
#: ``rejected: ...``, a criterion, not bad input.
SKIPPED_UNITS = ("labeled frames",)


@dataclasses.dataclass(frozen=True, kw_only=True)
class NyuParams(WriterParams):
    """The ``labeled`` file and the ``raw`` scene folders; ``indices``: the labeled frames
    (0-based) to pair, each with the next raw frame over ``threshold`` within ``max_offset``;
    ``depth``: ``raw`` or ``inpainted``; ``size`` None: NYU's own."""

    labeled: str
    raw: str
    indices: tuple[int, ...]
    threshold: float = nyu.DEFAULT_THRESHOLD
    max_offset: int = 60
    depth: str = "raw"
    size: tuple[int, int] | None = None


def job(params: NyuParams, units_per_shard: int) -> Job:
    return WRITER.job("nyu", "test", num_units=len(params.indices), units_per_shard=units_per_shard, params=params,
                      progress_counters=("pairs",), unit_names=[f"labeled {i + 1}" for i in params.indices])


_LABELED: dict = {}


def _labeled(path: str, depth: str):
    """The labeled file, opened once per worker process."""
    key = (path, depth)
    if key not in _LABELED:
        _LABELED[key] = nyu.LabeledFile(path, depth)
    return _LABELED[key]


def select_unit(params: dict, unit: int, *, record: bool = False):
    """Work unit: the test pair of one labeled frame (``params``: :meth:`NyuParams.to_dict`);
    with ``record``, its decision: the pair's frames and measurements, or the criterion that
    left the labeled frame without one."""
    params = NyuParams.read(params)
    start = time.perf_counter()
    index = params.indices[unit]
    counters, examples = collections.Counter({"labeled frames": 1}), {}
    recorded = params.to_dict()
    generator = {key: recorded[key] for key in ("threshold", "max_offset", "depth", "size")}
    try:
        sample, selection = nyu.select_pair(_labeled(params.labeled, params.depth), index, params.raw,
                                            params.threshold, params.max_offset, params.size, generator)
    except nyu.NoDifferentFrame as error:
        counters[f"rejected: {error.reason}"] += 1
        line = record_lines.rejected(error.reason, source="nyu", labeled_index=index + 1, frames=None,
                                     measurements={})
        return UnitResult([], dict(counters), {"select": time.perf_counter() - start}, decisions=[line] if record else [])
    except nyu.PairSkipped as error:
        count_skip(counters, examples, f"labeled frames skipped: {error.reason}", error)
        print(f"demon-data: skipped {error}", file=sys.stderr)
        return UnitResult([], dict(counters), {"select": time.perf_counter() - start}, examples)
    counters.update({f"raw frames skipped: {k}": v for k, v in selection.skipped.items() if v})
    counters[f"offset {selection.offset:03d}"] += 1
    counters["pairs"] += 1
    chosen = time.perf_counter()
    lines = [_kept_line(sample, selection, index)] if record else []
    return UnitResult([sample.encode(params.codec)], dict(counters),
                      {"select": chosen - start, "encode": time.perf_counter() - chosen}, decisions=lines)


WRITER = register_writer(Writer(
    id="nyu", unit=select_unit, licence=licences.NYU_V2, rebuild=RERUN, examples=(
        Example("select-nyu", ("select-nyu", "--labeled", "{inputs}/nyu_depth_v2_labeled.mat", "--raw",
                               "{inputs}/nyu-raw", "--samples-per-shard", "1")),
    ),
))


def _kept_line(sample, selection, index: int) -> dict:
    """The decision line of labeled frame ``index``'s pair: its raw frames, the chosen frame's
    difference and offset, and the raw frames passed over on the way, by reason."""
    skipped = {f"skipped_{reason}": count for reason, count in selection.skipped.items()}
    return record_lines.kept(source="nyu", scene=sample.scene, labeled_index=index + 1,
                             frames=sample.extra["raw_files"],
                             measurements={"difference": selection.difference, "offset": selection.offset, **skipped})


def offset_summary(counters: dict) -> str:
    """The distribution of chosen frame offsets: count per offset and the median."""
    offsets = sorted((int(k.split()[1]), v) for k, v in counters.items() if k.startswith("offset "))
    if not offsets:
        return "  chosen frame offsets: none"
    flat = [o for o, v in offsets for _ in range(v)]
    table = ", ".join(f"{o}: {v}" for o, v in offsets)
    return f"  chosen frame offsets (raw frames ahead: pairs): {table}; median {flat[len(flat) // 2]}, max {flat[-1]}"
