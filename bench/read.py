"""Shard reading: our WebDataset shards against DeMoN's h5 layout and a folder of PNG/NPY files.

The same synth pairs (256 x 192) are stored three ways and read back to arrays, best of
three passes over a warm page cache, in this process:

- ours: ``demon_data.shards.reader.iter_pair_samples`` over the tar shards (PNG images,
  ZIP-compressed float32 EXR depth, JSON metadata), yielding PairSample objects;
- DeMoN h5: one group per pair as DeMoN's files store it (lossless WebP images, LZ4 blocks of
  float16 depth, 17-number cameras), read with ``demon_data.sources.demon_h5.group_samples``
  into PairSample objects;
- folder: one directory per pair with image1.png and image2.png (the same PNG encoder as the
  shards), depth1.npy (float32) and camera.json, read with Pillow, numpy and json.

It also reports the bytes per pair of each layout. Run: ``.venv/bin/python bench/read.py [--n 64]``.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

SIZE = "256x192"


def write_h5(samples, path: Path) -> None:
    import h5py

    from demon_data.sources import demon_h5

    with h5py.File(path, "w") as h5:
        for index, sample in enumerate(samples):
            views, meta = demon_h5.sample_views(sample)
            demon_h5.write_group(h5, f"pair-{index:06d}", views, [0, 1], meta)


def write_folder(samples, root: Path) -> None:
    from demon_data import codecs

    for index, sample in enumerate(samples):
        folder = root / f"{index:06d}"
        folder.mkdir(parents=True)
        (folder / "image1.png").write_bytes(codecs.encode_png(sample.image1))
        (folder / "image2.png").write_bytes(codecs.encode_png(sample.image2))
        np.save(folder / "depth1.npy", sample.depth1)
        camera = {"K": sample.K.tolist(), "R": sample.R.tolist(), "t": sample.t.tolist()}
        (folder / "camera.json").write_text(json.dumps(camera))


def read_shards(directory: Path) -> int:
    from demon_data.shards.reader import iter_pair_samples

    return sum(1 for _ in iter_pair_samples(str(directory)))


def read_h5(path: Path) -> int:
    from demon_data.sources import demon_h5

    count = 0
    with demon_h5.open_file(str(path)) as h5:
        for group in demon_h5.list_groups(h5):
            count += len(demon_h5.group_samples(h5, str(path), group))
    return count


def read_folder(root: Path) -> int:
    from demon_data import codecs

    count = 0
    for folder in sorted(root.iterdir()):
        images = [codecs.decode_png((folder / name).read_bytes()) for name in ("image1.png", "image2.png")]
        depth = np.load(folder / "depth1.npy")
        camera = {key: np.asarray(value) for key, value in json.loads((folder / "camera.json").read_text()).items()}
        count += len(images) == 2 and depth.ndim == 2 and camera["K"].shape == (3, 3)
    return count


def _rate(read, where, expected: int, passes: int = 3) -> float:
    best = float("inf")
    for _ in range(passes):
        start = time.perf_counter()
        count = read(where)
        best = min(best, time.perf_counter() - start)
        assert count == expected, f"{read.__name__} read {count} of {expected} pairs"
    return expected / best


def _bytes(path: Path) -> int:
    files = [path] if path.is_file() else [item for item in path.rglob("*") if item.is_file()]
    return sum(item.stat().st_size for item in files)


def measure(quick: bool = True, n: int | None = None) -> list[dict]:
    """Rows (stage, ours, baseline) for the benchmark table."""
    from demon_data.cli import main
    from demon_data.shards.reader import iter_pair_samples

    n = n or (32 if quick else 128)
    with tempfile.TemporaryDirectory() as directory:
        base = Path(directory)
        status = main(["synth", "--n", str(n), "--seed", "5", "--size", SIZE, "--samples-per-shard", "16",
                       "--out", str(base / "shards"), "--quiet"])
        assert status == 0
        samples = list(iter_pair_samples(str(base / "shards")))
        write_h5(samples, base / "scenes11_bench.h5")
        write_folder(samples, base / "folder")
        ours = _rate(read_shards, base / "shards", n)
        h5 = _rate(read_h5, base / "scenes11_bench.h5", n)
        folder = _rate(read_folder, base / "folder", n)
        shard_bytes = sum(_bytes(path) for path in (base / "shards").glob("*.tar"))
        sizes = {"h5": _bytes(base / "scenes11_bench.h5"), "folder": _bytes(base / "folder")}
    kib = 1024 * n
    return [
        {"stage": f"shard reading {SIZE}, pairs/s (vs DeMoN h5: WebP + LZ4 half)", "ours": ours, "baseline": h5},
        {"stage": f"shard reading {SIZE}, pairs/s (vs folder of PNG/NPY files)", "ours": ours, "baseline": folder},
        {"stage": f"storage {SIZE}, KiB per pair (vs DeMoN h5)", "ours": shard_bytes / kib,
         "baseline": sizes["h5"] / kib, "higher_is_better": False},
        {"stage": f"storage {SIZE}, KiB per pair (vs PNG/NPY folder)", "ours": shard_bytes / kib,
         "baseline": sizes["folder"] / kib, "higher_is_better": False},
    ]


if __name__ == "__main__":
    import sys

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from run import print_table

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=64)
    print_table(measure(quick=False, n=parser.parse_args().n))
