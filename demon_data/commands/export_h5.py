"""``demon-data export-h5``: pair shards back into the layout of DeMoN's h5 files."""

from __future__ import annotations

import os
from pathlib import Path

DESCRIPTION = """\
Write pair shards as one h5 file in the layout of the authors' files, so code written
for those files can read this project's data: one group per sample (named by its key)
with views v0 (image 1, depth 1) and v1 (image 2, depth 2 or zeros = unknown),
viewpoint_pairs [0, 1], depth as raw LZ4 blocks of float16 (camera_z), cameras as 17
numbers (the sample's poses, else view 1 at the origin and view 2 at R12, t12; NaN for
view 2 when the motion is unknown). Images are lossless WebP unless --webp-quality is
given. The sample's meta.json is kept on the group, so import-h5 gives the same samples
back (depth rounded to float16). An N-view sample is written as its N-1 pairs, the key
view with each source view (one group each, named by the pair's key). The file is written under a temporary name (FILE.h5.<pid>-<random>.part) and renamed."""


def register(subparsers) -> None:
    from demon_data.commands.common import bounded

    parser = subparsers.add_parser("export-h5", help="pair shards -> a DeMoN-layout h5 file", description=DESCRIPTION)
    parser.add_argument("shards", nargs="+", metavar="SHARDS",
                        help="shard directory (through its manifest.json), brace pattern or glob")
    parser.add_argument("--out", required=True, metavar="FILE.h5", help="h5 file to write")
    parser.add_argument("--webp-quality", type=bounded(int, 0, 100), default=None, metavar="Q",
                        help="lossy WebP at quality Q (0-100) instead of lossless")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args) -> int:
    import time

    import h5py
    from tqdm import tqdm

    from demon_data.commands.common import listed_samples
    from demon_data.errors import InputError
    from demon_data.shards.atomic import temporary_path
    from demon_data.shards.reader import iter_pair_samples, resolve_shards
    from demon_data.sources import demon_h5

    shards = resolve_shards(args.shards)
    start = time.monotonic()
    partial = temporary_path(Path(args.out), ".part")
    samples = without_depth2 = without_motion = 0
    try:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with h5py.File(partial, "w") as h5, tqdm(total=listed_samples(shards), unit="sample", desc="export-h5",
                                                 disable=args.quiet, dynamic_ncols=True) as bar:
            for sample in iter_pair_samples(shards):
                if sample.key in h5:
                    raise InputError(f"{args.shards[0]}: sample key {sample.key} occurs twice")
                views, meta = demon_h5.sample_views(sample)
                demon_h5.write_group(h5, sample.key, views, [0, 1], meta, args.webp_quality)
                samples += 1
                without_depth2 += sample.views[1].depth is None
                without_motion += not sample.motion_known
                bar.update(1)
    except BaseException as error:
        if os.path.exists(partial):
            os.remove(partial)
        if isinstance(error, OSError):  # a full disk, a folder that cannot be written
            raise InputError(f"{args.out}: cannot write ({error.strerror or error})") from None
        raise
    os.replace(partial, args.out)
    size = os.path.getsize(args.out)
    print(f"export-h5: {samples} samples from {len(shards)} shards to {args.out} "
          f"({size / 1e6:.1f} MB) in {time.monotonic() - start:.1f} s")
    print(f"  counts: samples {samples}, without depth2 (zeros written) {without_depth2}, "
          f"without motion (NaN camera 2) {without_motion}, webp "
          f"{'lossless' if args.webp_quality is None else f'quality {args.webp_quality}'}")
    return 0
