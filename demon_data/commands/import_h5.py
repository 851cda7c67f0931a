"""``demon-data import-h5``: DeMoN's released h5 files to pair shards with exact ground truth."""

from __future__ import annotations

import os
import sys

DESCRIPTION = """\
Convert the authors' h5 files (sun3d_train_*.h5, rgbd_*, mvs_*, scenes11_train.h5,
{sun3d,rgbd,mvs,scenes11,nyu2}_test.h5) into pair shards: one sample per viewpoint pair
of each group (--pairs first: only the first, as DeMoN's test reader does). Images are
decoded from WebP, depth from raw LZ4 blocks of float16 (ray_length becomes camera z),
cameras from the 17 numbers; depth2 is kept. nyu2 files have no motion (R, t null).
metric_scale follows the file name (sun3d, rgbd, nyu2: metres; mvs, scenes11: not).
Groups are read one block at a time, so a 10 GB file needs little memory. A malformed
group is skipped and counted, with a line naming file and group (--strict: an error)."""

#: Upper bound on the samples one work unit decodes and holds.
SAMPLES_PER_UNIT = 32


def register(subparsers) -> None:
    from demon_data.commands.common import add_executor_arguments, add_output_arguments, add_size_argument

    parser = subparsers.add_parser("import-h5", help="DeMoN's h5 files -> pair shards", description=DESCRIPTION)
    parser.add_argument("files", nargs="+", metavar="FILE.h5", help="DeMoN h5 files")
    add_output_arguments(parser, samples_per_shard=256)
    parser.add_argument("--pairs", choices=("all", "first"), default="all",
                        help="all viewpoint pairs of a group (default) or only the first (DeMoN's test phase)")
    add_size_argument(parser, allow_native=True)
    parser.add_argument("--name", default="demon_h5", help="shard name prefix (default demon_h5)")
    parser.add_argument("--split", default=None,
                        help="split in the shard names (default: test if every file name ends in _test, else train)")
    parser.add_argument("--strict", action="store_true", help="stop at the first malformed group")
    add_executor_arguments(parser)
    parser.set_defaults(func=run)


# ---------------------------------------------------------------- planning


def _group_pair_count(h5, group: str, mode: str) -> int:
    """Samples a group will give (1 where it is malformed: the unit reports it)."""
    from demon_data.sources import demon_h5

    if mode == "first":
        return 1
    try:
        return max(1, len(demon_h5.viewpoint_pairs(h5, group, "")))
    except demon_h5.GroupError:
        return 1


def plan_units(files: list[str], mode: str, limit: int = SAMPLES_PER_UNIT) -> list[list[int]]:
    """Work units ``[file index, first group, end group]``: runs of consecutive groups of one
    file holding at most ``limit`` samples (a larger group is a unit of its own)."""
    from demon_data.sources import demon_h5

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


# ---------------------------------------------------------------- the work unit

_OPEN: dict[str, tuple] = {}


def _open(path: str):
    """The open file and its group list, kept per worker process."""
    from demon_data.sources import demon_h5

    if path not in _OPEN:
        for old, _ in _OPEN.values():
            old.close()
        _OPEN.clear()
        h5 = demon_h5.open_file(path)
        _OPEN[path] = (h5, demon_h5.list_groups(h5))
    return _OPEN[path]


def import_unit(params: dict, unit: int):
    """Work unit: the groups ``[start, end)`` of one file as encoded samples."""
    import collections
    import time

    from demon_data.errors import InputError
    from demon_data.executors import UnitResult
    from demon_data.sources import demon_h5

    file_index, start, end = params["units"][unit]
    path = params["files"][file_index]
    h5, groups = _open(path)
    size = None if params["size"] is None else tuple(params["size"])
    counters = collections.Counter()
    records, decode, encode = [], 0.0, 0.0
    for group in groups[start:end]:
        counters["groups"] += 1
        began = time.perf_counter()
        try:
            samples = demon_h5.group_samples(h5, path, group, params["pairs"], size)
        except demon_h5.GroupError as error:
            if params["strict"]:
                raise InputError(str(error)) from None
            counters[f"groups skipped: {error.reason}"] += 1
            print(f"demon-data: skipped {error}", file=sys.stderr)
            continue
        middle = time.perf_counter()
        for sample in samples:
            sample.generator = sample.generator or {"pairs": params["pairs"], "size": params["size"]}
            records.append(sample.encode())
        counters["samples"] += len(samples)
        counters["samples without motion"] += sum(not s.motion_known for s in samples)
        decode += middle - began
        encode += time.perf_counter() - middle
    return UnitResult(records, dict(counters), {"decode": decode, "encode": encode})


# ---------------------------------------------------------------- the command


def default_split(files: list[str]) -> str:
    stems = [os.path.splitext(os.path.basename(f))[0] for f in files]
    return "test" if all(stem.endswith("_test") for stem in stems) else "train"


def run(args) -> int:
    from demon_data.commands.common import run_with_executor, units_per_shard
    from demon_data.errors import InputError
    from demon_data.executors import Job

    files = [os.path.abspath(f) for f in args.files]
    for position, path in enumerate(files):
        if not os.path.isfile(path):
            raise InputError(f"{path}: no such file")
        if path in files[:position]:
            raise InputError(f"{path}: given twice (its samples would repeat)")
    units = plan_units(files, args.pairs)
    if not units:
        raise InputError(f"{', '.join(args.files)}: no sample groups in these files")
    params = {"files": files, "bytes": [os.path.getsize(f) for f in files], "units": units,
              "pairs": args.pairs, "size": None if args.size is None else list(args.size), "strict": args.strict}
    job = Job(name=args.name, split=args.split or default_split(files), num_units=len(units),
              units_per_shard=units_per_shard(args.samples_per_shard, SAMPLES_PER_UNIT),
              unit_fn=import_unit, unit_id="h5-import", params=params, progress_counters=("groups", "samples"),
              unit_names=[f"{os.path.basename(files[f])}:{s}-{e}" for f, s, e in units])
    report = run_with_executor(job, args)
    if args.strict and report.failed_units:
        error = report.failed_units[0]["error"]
        raise InputError(error.split(": ", 1)[1] if ": " in error else error)
    return 1 if report.failed_units else 0
