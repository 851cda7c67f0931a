"""``demon-data preview``: a contact sheet of samples for a quick look."""

from __future__ import annotations

import itertools
from pathlib import Path

from .common import count


def register(subparsers):
    parser = subparsers.add_parser(
        "preview",
        help="contact sheet: images, depth, flow, image 2 warped into view 1 and the difference",
        description="Write a PNG with one row per pair: image 1, image 2, depth 1 (inverse depth, turbo), "
        "ground-truth flow (colour wheel), image 2 warped into view 1 through depth and motion, and the "
        "absolute difference to image 1 on visible pixels (x4). A correct pair shows a dark difference. "
        "An N-view sample gives N-1 rows: the key view as view 1 with each source view as view 2, so "
        "each source view is shown warped into the key view.",
    )
    parser.add_argument("shards", help="shard directory (with manifest.json), brace pattern or glob")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write (.png)")
    parser.add_argument("--n", type=count, default=6, help="number of samples (default 6, from the start; an N-view sample is N-1 rows)")
    parser.set_defaults(func=run)


def run(args) -> int:
    from PIL import Image

    from ..errors import InputError
    from ..shards.atomic import atomic_file
    from ..inspection.contact_sheet import COLUMNS, contact_sheet
    from ..shards.reader import pair_dataset, record_pairs

    if args.out.suffix.lower() != ".png":
        raise InputError(f"{args.out}: the contact sheet is a PNG; give --out a .png name")
    records = list(itertools.islice(pair_dataset(args.shards), args.n))
    if not records:
        raise InputError(f"{args.shards}: no samples")
    pairs = [pair for record in records for pair in record_pairs(record)]
    sheet = contact_sheet(pairs)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(args.out, ".part", "wb") as file:
        Image.fromarray(sheet).save(file, format="PNG")
    print(f"wrote {args.out}: {len(records)} samples, {len(pairs)} rows x ({', '.join(COLUMNS)})")
    return 0
