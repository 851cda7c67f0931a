"""``demon-data rebuild pairs.jsonl --root ROOT --out DIR``: a pair index's samples made again."""

from __future__ import annotations

from pathlib import Path


def register(subparsers):
    from . import common

    parser = subparsers.add_parser(
        "rebuild",
        help="make the samples of a pair index again from your own copy of the sources",
        description="Make the samples a pair index ('demon-data index') lists from your own copy of the source "
        "data under --root: every source file the index names is checked against its sha256 (a missing or "
        "different file skips the samples made from it, named in the summary; --strict stops at the first), the "
        "sequence is read with the source's reader and the listed pairs are made as the filter made them. "
        "Generated sets are re-rendered from the stored options, unit by unit: give an index holding only some "
        "lines to rebuild a subset. Every sample is compared with the index's content hash; exit status 1 when "
        "one differs.",
    )
    parser.add_argument("index", type=Path, help="the pair index (.jsonl) written by 'demon-data index'")
    parser.add_argument("--root", type=Path, default=None,
                        help="the folder holding your copy of the source (the --root the set was filtered from); for a "
                             "rendered set whose options name files (render-blendswap's scenes), the folder holding "
                             "them as the index names them; not needed for synth")
    parser.add_argument("--out", type=common.output_location, required=True, help=common.OUT_HELP)
    parser.add_argument("--strict", action="store_true", help="stop at the first missing or different source file")
    common.add_executor_arguments(parser, decisions=False)
    parser.set_defaults(func=run)


def run(args) -> int:
    from ..codecs import DEFAULT_CODEC
    from ..errors import InputError
    from ..pairindex.rebuild import DIFFER, SKIPPED_UNITS, job
    from .common import check_something_usable, print_skips, run_with_executor

    if args.root is not None and not args.root.is_dir():
        raise InputError(f"{args.root}: not a folder")
    args.codec = DEFAULT_CODEC  # each sample is stored with the codec its index line names
    report = run_with_executor(job(str(args.index), None if args.root is None else str(args.root), args.strict), args)
    print_skips(report, SKIPPED_UNITS, strict_option=True)
    check_something_usable(args, args.root or args.index, report, SKIPPED_UNITS)
    differ = report.counters.get(DIFFER, 0)
    if differ:
        print(f"{differ} rebuilt samples differ from the index (first: {report.examples[DIFFER][0]})")
    equal = report.counters.get("samples equal to the index", 0)
    print(f"{equal} of {report.counters.get('index lines', 0)} samples equal to the index")
    return 1 if differ or report.failed_units else 0
