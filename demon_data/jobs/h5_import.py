"""The ``import-h5`` job: a unit is a run of consecutive groups of one DeMoN h5 file."""

from __future__ import annotations

import collections
import dataclasses
import os
import sys
import time

from ..errors import InputError, count_skip
from ..executors import Job, UnitResult
from ..sources import demon_h5, licences
from ..writers import RERUN, Example, Writer, register_writer
from .params import WriterParams

#: What the job skips and counts (``groups skipped: <reason>``).
SKIPPED_UNITS = ("groups",)

#: Upper bound on the samples one work unit decodes and holds.
SAMPLES_PER_UNIT = 32


@dataclasses.dataclass(frozen=True, kw_only=True)
class H5ImportParams(WriterParams):
    """The h5 ``files`` (``bytes``: their sizes) in work ``units`` (:func:`plan_units`), each
    group's viewpoint pairs (``pairs``: ``all`` or ``first``) at ``size`` (None: the file's);
    ``strict`` stops at the first malformed group."""

    files: tuple[str, ...]
    bytes: tuple[int, ...]
    units: tuple[tuple[int, int, int], ...]
    pairs: str = "all"
    size: tuple[int, int] | None = None
    strict: bool = False


def job(params: H5ImportParams, name: str, split: str, units_per_shard: int) -> Job:
    return WRITER.job(name, split, num_units=len(params.units), units_per_shard=units_per_shard, params=params,
                      progress_counters=("groups", "samples"),
               unit_names=[f"{os.path.basename(params.files[f])}:{s}-{e}" for f, s, e in params.units])


def _group_pair_count(h5, group: str, mode: str) -> int:
    """Samples a group will give (1 where it is malformed: the unit reports it)."""
    if mode == "first":
        return 1
    try:
        return max(1, len(demon_h5.viewpoint_pairs(h5, group, "")))
    except demon_h5.GroupError:
        return 1


def plan_units(files: list[str], mode: str, limit: int = SAMPLES_PER_UNIT) -> list[list[int]]:
    """Work units ``[file index, first group, end group]``: runs of consecutive groups of one
    file holding at most ``limit`` samples (a larger group is a unit of its own)."""
    units = []
    for index, path in enumerate(files):
        with demon_h5.open_file(path) as h5:
            groups = demon_h5.list_groups(h5)
            start, total = 0, 0
            for position, group in enumerate(groups):
                count = _group_pair_count(h5, group, mode)
                if position > start and total + count > limit:
                    units.append([index, start, position])
                    start, total = position, 0
                total += count
            if groups:
                units.append([index, start, len(groups)])
    return units


_OPEN: dict[str, tuple] = {}


def _open(path: str):
    """The open file and its group list, kept per worker process."""
    if path not in _OPEN:
        for old, _ in _OPEN.values():
            old.close()
        _OPEN.clear()
        h5 = demon_h5.open_file(path)
        _OPEN[path] = (h5, demon_h5.list_groups(h5))
    return _OPEN[path]


def import_unit(params: dict, unit: int, *, record: bool = False):
    """Work unit: the groups ``[start, end)`` of one file as encoded samples (``params``:
    :meth:`H5ImportParams.to_dict`); it judges nothing, so ``record`` adds no lines."""
    params = H5ImportParams.read(params)
    file_index, start, end = params.units[unit]
    path = params.files[file_index]
    h5, groups = _open(path)
    generator = {key: value for key, value in params.to_dict().items() if key in ("pairs", "size")}
    counters, examples = collections.Counter(), {}
    records, decode, encode = [], 0.0, 0.0
    for group in groups[start:end]:
        counters["groups"] += 1
        began = time.perf_counter()
        try:
            samples = demon_h5.group_samples(h5, path, group, params.pairs, params.size, generator)
        except demon_h5.GroupError as error:
            if params.strict:
                raise InputError(str(error)) from None
            count_skip(counters, examples, f"groups skipped: {error.reason}", error)
            print(f"demon-data: skipped {error}", file=sys.stderr)
            continue
        middle = time.perf_counter()
        records.extend(sample.encode(params.codec) for sample in samples)
        counters["samples"] += len(samples)
        counters["samples without motion"] += sum(not s.motion_known for s in samples)
        decode += middle - began
        encode += time.perf_counter() - middle
    return UnitResult(records, dict(counters), {"decode": decode, "encode": encode}, examples)


WRITER = register_writer(Writer(
    id="h5-import", unit=import_unit, licence=licences.DEMON_H5, rebuild=RERUN, examples=(
        Example("import-h5", ("import-h5", "{inputs}/sun3d_train.h5", "{inputs}/rgbd_train.h5",
                              "--samples-per-shard", "32")),
    ),
))


def default_split(files: list[str]) -> str:
    stems = [os.path.splitext(os.path.basename(f))[0] for f in files]
    return "test" if all(stem.endswith("_test") for stem in stems) else "train"
