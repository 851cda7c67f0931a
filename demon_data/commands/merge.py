"""``demon-data merge``: join the partial manifests of a job array into manifest.json."""

from __future__ import annotations

from pathlib import Path


def register(subparsers):
    parser = subparsers.add_parser(
        "merge",
        help="join the partial manifests of job-array tasks into manifest.json",
        description="After every task of a job array (--task-index/--num-tasks) has finished, join their "
        "manifest.task-*.json files into manifest.json. Refuses, naming them, missing or unfinished tasks, "
        "shards written twice, gaps and missing shard files.",
    )
    parser.add_argument("directory", type=Path, help="the shared output directory")
    parser.add_argument("--decisions", type=Path, default=None, metavar="FILE.jsonl",
                        help="also join the decision lines of every shard (the tasks ran with --decisions) "
                        "into FILE.jsonl, in shard order")
    parser.set_defaults(func=run)


def run(args) -> int:
    from ..errors import InputError
    from ..executors.decisions import assemble
    from ..shards.manifest import merge
    from .common import decisions_line

    if not args.directory.is_dir():
        raise InputError(f"{args.directory}: no such directory")
    merged = merge(args.directory)
    samples = sum(shard["samples"] for shard in merged["shards"])
    print(f"merged {len(merged['shards'])} shards, {samples} samples into {args.directory / 'manifest.json'}")
    if args.decisions is not None:
        print(decisions_line(args.decisions, assemble(args.directory, merged["shards"], args.decisions)))
    return 0
