"""``demon-data index DIR --out pairs.jsonl``: a portable pair index of a shard set."""

from __future__ import annotations

from pathlib import Path


def register(subparsers):
    parser = subparsers.add_parser(
        "index",
        help="write a portable pair index (one JSON line per sample) from which 'rebuild' makes the set again",
        description="Write one JSON line per sample of a shard set: its source, the sequence or scene as named "
        "inside the source (relative, never a path of the writer's machine), its frames, the filter and reader "
        "settings, the sha256 of each source file it was made from and of its decoded content; for generated "
        "sets (synth, render-scenes11, render-blendswap) the command, options, seed and work unit. Share the "
        "index instead of the data: 'demon-data rebuild' makes the same samples from the receiver's own copy.",
    )
    parser.add_argument("shards", metavar="DIR", help="shard directory (with manifest.json), or the http(s) URL of "
                        "a set's folder")
    parser.add_argument("--out", type=Path, required=True, help="the index to write (.jsonl)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args) -> int:
    import collections
    import json

    from tqdm import tqdm

    from ..errors import InputError
    from ..pairindex.lines import index_line
    from ..shards.atomic import atomic_file
    from ..inspection.card import read_set
    from ..shards.reader import raw_dataset, set_folder
    from ..writers import RERUN, rebuilt
    from .common import plural

    manifest = read_set(args.shards)
    folder = set_folder(args.shards)
    total = sum(shard["samples"] for shard in manifest["shards"])
    writers = collections.Counter()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(args.out, ".part", "w") as file, tqdm(total=total, unit="sample", desc="index",
                                                               disable=args.quiet, dynamic_ncols=True) as bar:
        for shard in manifest["shards"]:
            for record in raw_dataset(folder + shard["file"]):
                try:
                    line = index_line(record, shard, manifest)
                except ValueError as error:
                    raise InputError(folder + str(error)) from None
                file.write(json.dumps(line, sort_keys=True) + "\n")
                writers[line["writer"]] += 1
                bar.update(1)
    print(f"wrote {args.out}: {plural(sum(writers.values()), 'sample')} of {args.shards}")
    for writer, count in writers.items():
        if rebuilt(writer) == RERUN:
            print(f"  {plural(count, 'sample')} by {writer}: 'rebuild' names them; rerun {writer} on your copy of "
                  "its input files")
    return 0
