"""``demon-data merge``: join the partial manifests of a job array into manifest.json."""

from __future__ import annotations

from pathlib import Path


def register(subparsers):
    from .common import local_file

    parser = subparsers.add_parser(
        "merge",
        help="join the partial manifests of job-array tasks into manifest.json",
        description="After every task of a job array (--task-index/--num-tasks) has finished, join their "
        "manifest.task-*.json files into manifest.json. Refuses, naming them, missing or unfinished tasks, "
        "shards written twice, gaps and missing shard files.",
    )
    parser.add_argument("directory", help="the shared output directory, or the object store's URL of the set "
                        "(s3://bucket/set)")
    parser.add_argument("--decisions", type=local_file, default=None, metavar="FILE.jsonl",
                        help="also join the decision lines of every shard (the tasks ran with --decisions) "
                        "into FILE.jsonl, in shard order")
    parser.set_defaults(func=run)


def run(args) -> int:
    from ..shards.remote import store_protocol

    if store_protocol(args.directory) is not None:
        return _merge_store(args.directory.rstrip("/"), args.decisions)
    return _merge_folder(Path(args.directory), args.decisions)


def _merge_folder(directory: Path, decisions: Path | None) -> int:
    from ..errors import InputError
    from ..executors.decisions import assemble
    from ..shards.manifest import merge

    if not directory.is_dir():
        raise InputError(f"{directory}: no such directory")
    merged = merge(directory)
    _print_merged(merged, directory / "manifest.json")
    if decisions is not None:
        _print_decisions(decisions, assemble(directory, merged["shards"], decisions))
    return 0


def _merge_store(url: str, decisions: Path | None) -> int:
    """Merge in the store; the decision lines are fetched into a temporary folder to be joined."""
    import tempfile

    from ..executors.decisions import ENTRY, assemble
    from ..shards import store_output
    from ..shards.remote import redact

    merged = store_output.merge(url)
    _print_merged(merged, f"{redact(url)}/manifest.json")
    if decisions is not None:
        with tempfile.TemporaryDirectory(prefix="demon-data-merge-") as folder:
            names = [shard[ENTRY]["file"] for shard in merged["shards"] if shard.get(ENTRY)]
            store_output.fetch_files(url, names, Path(folder))
            _print_decisions(decisions, assemble(Path(folder), merged["shards"], decisions))
    return 0


def _print_merged(merged: dict, where) -> None:
    samples = sum(shard["samples"] for shard in merged["shards"])
    print(f"merged {len(merged['shards'])} shards, {samples} samples into {where}")


def _print_decisions(path: Path, counts) -> None:
    from .common import decisions_line

    print(decisions_line(path, counts))
