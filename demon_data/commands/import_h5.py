"""``demon-data import-h5``: DeMoN's released h5 files to pair shards with exact ground truth."""

from __future__ import annotations

import os

DESCRIPTION = """\
Convert the authors' h5 files (sun3d_train_*.h5, rgbd_*, mvs_*, scenes11_train.h5,
{sun3d,rgbd,mvs,scenes11,nyu2}_test.h5) into pair shards: one sample per viewpoint pair
of each group (--pairs first: only the first, as DeMoN's test reader does). Images are
decoded from WebP, depth from raw LZ4 blocks of float16 (ray_length becomes camera z),
cameras from the 17 numbers; depth2 is kept. nyu2 files have no motion (R, t null).
metric_scale follows the file name (sun3d, rgbd, nyu2: metres; mvs, scenes11: not).
Groups are read one block at a time, so a 10 GB file needs little memory. A malformed
group is skipped and counted, with a line naming file and group (--strict: an error);
the summary names the first group of each reason, and a run in which every group was
skipped exits 2. Samples are pairs (sample format 1) and there is no --views: the files
list viewpoint pairs, each one sample, as DeMoN read them."""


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
    add_executor_arguments(parser, decisions=False)
    parser.set_defaults(func=run)


def run(args) -> int:
    from demon_data.commands.common import check_something_usable, print_skips, run_with_executor, units_per_shard
    from demon_data.errors import InputError
    from demon_data.jobs import h5_import

    files = [os.path.abspath(f) for f in args.files]
    for position, path in enumerate(files):
        if not os.path.isfile(path):
            raise InputError(f"{path}: no such file")
        if path in files[:position]:
            raise InputError(f"{path}: given twice (its samples would repeat)")
    units = h5_import.plan_units(files, args.pairs)
    if not units:
        raise InputError(f"{', '.join(args.files)}: no sample groups in these files")
    params = h5_import.H5ImportParams(files=tuple(files), bytes=tuple(os.path.getsize(f) for f in files),
                                      units=tuple(map(tuple, units)), pairs=args.pairs, size=args.size,
                                      strict=args.strict, codec=args.codec)
    job = h5_import.job(params, args.name, args.split or h5_import.default_split(files),
                        units_per_shard(args.samples_per_shard, h5_import.SAMPLES_PER_UNIT))
    report = run_with_executor(job, args)
    print_skips(report, h5_import.SKIPPED_UNITS, strict_option=True)
    if args.strict and report.failed_units:
        error = report.failed_units[0]["error"]
        raise InputError(error.split(": ", 1)[1] if ": " in error else error)
    if report.failed_units:
        return 1
    check_something_usable(args, ", ".join(args.files), report, h5_import.SKIPPED_UNITS)
    return 0
