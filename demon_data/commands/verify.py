"""``demon-data verify``: check shards against the manifest and every sample against the format."""

from __future__ import annotations

import sys


def register(subparsers):
    parser = subparsers.add_parser(
        "verify",
        help="check every shard (sha256, counts) and decode and validate every sample",
        description="Check every shard against manifest.json (size, sha256, sample count), decode every "
        "sample and validate it (shapes, K, R orthonormal when motion is known, depth float32 without NaN "
        "or negatives, sanitised keys, no duplicates). Exit status 1 when anything is wrong.",
    )
    parser.add_argument("shards", help="shard directory (with manifest.json), brace pattern or glob")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args) -> int:
    from ..inspection.verify import verify
    from .common import plural

    report = verify(args.shards, progress=not args.quiet)
    for problem in report.problems:
        print(problem, file=sys.stderr)
    status = "FAILED" if report.problems else "OK"
    print(f"{status}: {plural(report.samples, 'sample')} in {plural(report.shards, 'shard')}, "
          f"{plural(len(report.problems), 'problem')}")
    return 1 if report.problems else 0
