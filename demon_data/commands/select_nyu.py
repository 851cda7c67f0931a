"""``demon-data select-nyu``: NYU Depth v2 test pairs (labeled frame + next different raw frame)."""

from __future__ import annotations

import os

DESCRIPTION = """\
Make NYU Depth v2 test pairs the way DeMoN's authors describe: image 1 and depth 1 are a
labeled frame of nyu_depth_v2_labeled.mat, image 2 is the next raw frame of its scene
that is sufficiently different from the labeled frame's own raw frame. The difference is
the mean absolute grey-level difference (0-255) of the two raw frames inside Eigen's crop
after averaging 4x4 blocks; the first frame over --threshold wins, near-duplicates and
unreadable frames are skipped. Image 2 is undistorted with NYU's RGB calibration like the
labeled images; both are resampled to DeMoN's intrinsics (--size). NYU has no poses:
motion_known is false, R and t are null; the difference score, the frame offset and the
raw file names are in meta.json. With --split (Eigen's splits.mat) only its 654 test
frames are used, else every labeled frame. A labeled frame whose raw scene folder or
raw frame is missing or unreadable is skipped, the summary naming the first of each
reason; a run in which every labeled frame was skipped (a wrong --raw) exits 2. Samples are
pairs (sample format 1) and there is no --views: without poses, further raw frames could not
be checked against the labeled one."""


def register(subparsers) -> None:
    from demon_data.commands.common import add_executor_arguments, add_output_arguments, add_size_argument, bounded, count
    from demon_data.sources import nyu

    parser = subparsers.add_parser("select-nyu", help="NYU v2 labeled frames -> test pairs", description=DESCRIPTION)
    parser.add_argument("--labeled", required=True, help="nyu_depth_v2_labeled.mat (MATLAB v7.3)")
    parser.add_argument("--raw", required=True, help="root of the raw scene folders ({raw}/{scene}/r-*.ppm)")
    parser.add_argument("--split", default=None,
                        help="split file with 1-based indices (Eigen's splits.mat); default: every labeled frame")
    parser.add_argument("--split-key", default="testNdxs", help="variable of the split file (default testNdxs)")
    add_output_arguments(parser, samples_per_shard=256)
    parser.add_argument("--threshold", type=bounded(float, 0), default=nyu.DEFAULT_THRESHOLD, metavar="G",
                        help=f"difference in grey levels that makes a frame 'sufficiently different' "
                             f"(default {nyu.DEFAULT_THRESHOLD:g}: about 1.5-3 px of image motion on natural-image "
                             f"statistics, 14x the sensor-noise floor; see bench/nyu_threshold.py)")
    parser.add_argument("--max-offset", type=count, default=60, metavar="N",
                        help="look at most N raw frames ahead (default 60, 2-3 s of video)")
    parser.add_argument("--depth", choices=("raw", "inpainted"), default="raw",
                        help="depth 1 from rawDepths (measured, 0 = unknown; default) or depths (in-painted, dense)")
    add_size_argument(parser, allow_native=True)
    add_executor_arguments(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    from demon_data.commands.common import check_something_usable, print_skips, run_with_executor, units_per_shard
    from demon_data.errors import InputError
    from demon_data.jobs import nyu as nyu_job
    from demon_data.sources import nyu

    labeled_path = os.path.abspath(args.labeled)
    if not os.path.isfile(labeled_path):
        raise InputError(f"{args.labeled}: no such file")
    if not os.path.isdir(args.raw):
        raise InputError(f"{args.raw}: raw scene root is not a folder")
    if args.threshold <= 0 or args.max_offset < 1:
        raise InputError("--threshold must be > 0 and --max-offset >= 1")
    labeled = nyu.LabeledFile(labeled_path, args.depth)
    count = labeled.count
    labeled.close()
    if not count:
        raise InputError(f"{args.labeled}: the labeled file holds no frames")
    indices = nyu.read_split(args.split, args.split_key) if args.split else list(range(count))
    bad = [i + 1 for i in indices if not 0 <= i < count]
    if bad:
        raise InputError(f"{args.split}: index {bad[0]} outside the labeled file's 1..{count}")
    params = nyu_job.NyuParams(labeled=labeled_path, raw=os.path.abspath(args.raw), indices=tuple(indices),
                               threshold=args.threshold, max_offset=args.max_offset, depth=args.depth, size=args.size,
                               codec=args.codec)
    job = nyu_job.job(params, units_per_shard(args.samples_per_shard, 1))
    report = run_with_executor(job, args)
    print(nyu_job.offset_summary(report.counters))
    print_skips(report, nyu_job.SKIPPED_UNITS, strict_option=False)
    if report.failed_units:
        return 1
    check_something_usable(args, args.raw, report, nyu_job.SKIPPED_UNITS)
    return 0
