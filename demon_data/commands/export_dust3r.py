"""``demon-data export-dust3r``: shards in the preprocessed layout of DUSt3R's ScanNet++ loader."""

from __future__ import annotations

from pathlib import Path

DESCRIPTION = """\
Write pair, N-view or scene shards in the layout DUSt3R's ScanNet++ dataset class reads
(docs/export-dust3r.md): ROOT/all_metadata.npz (scenes, sceneids, images, intrinsics,
camera-to-world trajectories, pairs with their covisibility) and ROOT/<scene>/images/<frame>.jpg,
ROOT/<scene>/depth/<frame>.png (uint16 millimetres, 0 invalid). Each distinct frame of a scene
is written once; each sample gives the pairs of its key view with each source view, their
covisibility the stored visibility score, else (or with --covisibility measured) measured
on the stored views from both views' depth and poses; a scene gives the ordered pairs its
verdicts keep, their covisibility its stored covisibility matrix.
K is shifted to integer pixel centres (cx, cy - 0.5), poses inverted to camera-to-world, depth
rounded to millimetres (sky, unknown and beyond 65.535 m: 0). Every view needs its depth (write
the set with --depth-all) and a pose. ROOT is written under a temporary name
(ROOT.<pid>-<random>.part) and renamed; an earlier export at ROOT is replaced."""


def register(subparsers) -> None:
    from demon_data.commands.common import bounded

    parser = subparsers.add_parser("export-dust3r", help="pair, N-view or scene shards -> DUSt3R's ScanNet++ layout",
                                   description=DESCRIPTION)
    parser.add_argument("shards", nargs="+", metavar="SHARDS",
                        help="shard directory (through its manifest.json), brace pattern or glob")
    parser.add_argument("--out", required=True, metavar="ROOT", help="folder to write (DUSt3R's ROOT)")
    parser.add_argument("--jpeg-quality", type=bounded(int, 1, 100), default=95, metavar="Q",
                        help="JPEG quality of the images, 1-100 (default 95)")
    parser.add_argument("--covisibility", choices=("stored", "measured"), default="stored",
                        help="each pair's covisibility: 'stored', the score its writer stored where there is one, "
                        "else measured (default); 'measured', measured on the exported views always")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def _percent(part: int, whole: int) -> str:
    return f"{100 * part / whole:.2f} %" if whole else "0 %"


def run(args) -> int:
    import time

    from tqdm import tqdm

    from demon_data.commands.common import listed_samples, plural
    from demon_data.exporters import dust3r
    from demon_data.shards.reader import resolve_shards

    shards = resolve_shards(args.shards)
    start = time.monotonic()
    with tqdm(total=listed_samples(shards), unit="sample", desc="export-dust3r", disable=args.quiet,
              dynamic_ncols=True) as bar:
        layout = dust3r.export(shards, Path(args.out), args.jpeg_quality, args.covisibility == "measured", bar.update)
    counts = layout.counts
    print(f"export-dust3r: {plural(len(layout.scenes), 'scene')}, {plural(len(layout.images), 'image')}, "
          f"{plural(len(layout.pairs), 'pair')} from {plural(counts['samples'], 'sample')} in "
          f"{plural(len(shards), 'shard')} to {args.out} "
          f"in {time.monotonic() - start:.1f} s")
    print(f"  covisibility: stored {counts['covisibility stored']}, measured {counts['covisibility measured']}; "
          f"JPEG quality {args.jpeg_quality}")
    print(f"  depth: {counts['depth pixels out of range']} of {counts['depth pixels']} pixels with depth "
          f"({_percent(counts['depth pixels out of range'], counts['depth pixels'])}) beyond 65.535 m or nearer "
          f"than 0.5 mm written as 0 (invalid); {counts['sky pixels']} sky pixels as 0")
    if counts["samples not in metres"]:
        print(f"  {counts['samples not in metres']} samples not in metres (metric_scale false): depth in their "
              "unit, times 1000")
    return 0
