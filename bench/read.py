"""Storage and reading per --codec: our WebDataset shards against DeMoN's h5 layout and a folder of PNG/NPY files.

The same pairs (synth at 256 x 192, or the shards given with ``--shards``) are stored in
every layout and read back to arrays over a warm page cache, in this process, the layouts
taking turns for five passes (the best pass of each counts):

- ours, one row per codec of ``demon_data.codecs.CODECS`` (``png``: PNG + ZIP float32 EXR,
  the default; ``webp``: lossless WebP + DWAB float32 EXR; ``demon-h5-like``: WebP q90 +
  float16 EXR): ``demon_data.shards.reader.iter_pair_samples`` over the tar shards, yielding
  2-view Sample objects;
- DeMoN h5: one group per pair as DeMoN's files store it (lossless WebP images, LZ4 blocks of
  float16 depth, 17-number cameras), read with ``demon_data.sources.demon_h5.group_pairs``;
- folder: one directory per pair with image1.png and image2.png (PNG, level 6), depth1.npy
  (float32) and camera.json, read as a user would write it: ``Image.open(path).convert("RGB")``,
  ``numpy.load``, ``json.load``.

For each layout it prints bytes per pair, pairs/s (wall clock, best pass), CPU milliseconds
per pair (process time, steadier on a shared machine), the ratio against the folder measured
in the same run, and what the codec keeps: the largest image difference in grey levels and
the mean one, and the largest relative depth error against the source pairs (all 0: exact).

Run: ``.venv/bin/python bench/read.py [--n 64] [--shards DIR]``.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from demon_data.cli import OneLineErrorParser
from demon_data.errors import InputError, exit_on_bad_input

SIZE = "256x192"
PAIRS_PER_SHARD = 16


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
        key, source = sample.views
        (folder / "image1.png").write_bytes(codecs.encode_png(key.image))
        (folder / "image2.png").write_bytes(codecs.encode_png(source.image))
        np.save(folder / "depth1.npy", key.depth)
        motion = sample.motion()
        camera = {"K": key.K.tolist(), "R": motion.R.tolist(), "t": motion.t.tolist()}
        (folder / "camera.json").write_text(json.dumps(camera))


def write_shards(samples, directory: Path, codec: str) -> None:
    from demon_data.shards.writer import write_shard

    directory.mkdir(parents=True)
    for start in range(0, len(samples), PAIRS_PER_SHARD):
        block = samples[start:start + PAIRS_PER_SHARD]
        write_shard(directory / f"bench-{start // PAIRS_PER_SHARD:06d}.tar", [sample.encode(codec) for sample in block])


def read_shards(directory: Path) -> list:
    from demon_data.shards.reader import iter_pair_samples

    return list(iter_pair_samples(str(directory / "*.tar")))


def read_h5(path: Path) -> list:
    from demon_data.sources import demon_h5

    samples = []
    with demon_h5.open_file(str(path)) as h5:
        for group in demon_h5.list_groups(h5):
            samples.extend(demon_h5.group_pairs(h5, str(path), group))
    return samples


def read_folder(root: Path) -> list:
    from PIL import Image

    pairs = []
    for folder in sorted(root.iterdir()):
        images = [np.asarray(Image.open(folder / name).convert("RGB")) for name in ("image1.png", "image2.png")]
        depth = np.load(folder / "depth1.npy")
        with open(folder / "camera.json") as file:
            camera = {key: np.asarray(value) for key, value in json.load(file).items()}
        pairs.append((images, depth, camera))
    return pairs


def _timings(layouts: dict, expected: int, passes: int) -> dict:
    """Best pairs/s and best CPU milliseconds per pair of each layout (``name: (read, where)``).

    The layouts take turns, pass after pass, so a change in the machine's load hits all alike."""
    best = {name: [float("inf"), float("inf")] for name in layouts}
    for _ in range(passes):
        for name, (read, where) in layouts.items():
            start, start_cpu = time.perf_counter(), time.process_time()
            count = len(read(where))
            seconds, cpu = time.perf_counter() - start, time.process_time() - start_cpu
            assert count == expected, f"{name} read {count} of {expected} pairs"
            best[name] = [min(best[name][0], seconds), min(best[name][1], cpu)]
    return {name: (expected / seconds, 1000 * cpu / expected) for name, (seconds, cpu) in best.items()}


def _bytes(path: Path) -> int:
    files = [path] if path.is_file() else [item for item in path.rglob("*") if item.is_file()]
    return sum(item.stat().st_size for item in files)


def _errors(decoded, samples) -> tuple[int, float, float]:
    """Largest and mean image difference (grey levels) and largest relative depth error."""
    image, total, depth = 0, 0.0, 0.0
    for got, want in zip(decoded, samples):
        for a, b in zip(got.views, want.views):
            difference = np.abs(a.image.astype(np.int16) - b.image)
            image, total = max(image, int(difference.max())), total + float(difference.mean()) / 2 / len(samples)
        got_depth, want_depth = got.key_view.depth, want.key_view.depth
        same_kind = (np.isfinite(got_depth) == np.isfinite(want_depth)) & ((got_depth > 0) == (want_depth > 0))
        if not same_kind.all():
            return image, total, float("inf")
        valid = np.isfinite(want_depth) & (want_depth > 0)
        if valid.any():
            depth = max(depth, float(np.max(np.abs(got_depth[valid] - want_depth[valid]) / want_depth[valid])))
    return image, total, depth


def _source_samples(n: int, shards: str | None, base: Path) -> list:
    from demon_data.cli import main
    from demon_data.shards.reader import iter_pair_samples

    if shards is None:
        shards = str(base / "source")
        status = main(["synth", "--n", str(n), "--seed", "5", "--size", SIZE, "--samples-per-shard", "16",
                       "--out", shards, "--quiet"])
        assert status == 0
    samples = [sample for sample, _ in zip(iter_pair_samples(shards), range(n))]
    samples = [sample for sample in samples if sample.motion_known]  # the h5 and folder layouts need a motion
    if not samples:
        raise InputError(f"{shards}: no pairs with a known motion to store")
    return samples


def compare(n: int, shards: str | None = None, passes: int = 5) -> dict:
    """Every layout's size, read rate, CPU per pair and exactness, measured on the same pairs."""
    from demon_data.codecs import CODECS

    with tempfile.TemporaryDirectory() as directory:
        base = Path(directory)
        samples = _source_samples(n, shards, base)
        n = len(samples)
        write_h5(samples, base / "pairs.h5")
        write_folder(samples, base / "folder")
        layouts = {}
        for codec in CODECS:
            write_shards(samples, base / codec, codec)
            layouts[codec] = (read_shards, base / codec)
        layouts["DeMoN h5"] = (read_h5, base / "pairs.h5")
        layouts["folder"] = (read_folder, base / "folder")
        timings = _timings(layouts, n, passes)
        results = {}
        for name, (read, where) in layouts.items():
            errors = (0, 0.0, 0.0) if name == "folder" else _errors(read(where), samples)
            results[name] = {"rate": timings[name][0], "cpu_ms": timings[name][1], "kib": _bytes(where) / 1024 / n,
                             "errors": errors}
    return {"pairs": n, "layouts": results}


def measure(quick: bool = True, n: int | None = None) -> list[dict]:
    """Rows (stage, ours, baseline) for the benchmark table."""
    from demon_data.codecs import CODECS, DEFAULT_CODEC

    layouts = compare(n or (32 if quick else 128))["layouts"]
    folder, h5 = layouts["folder"], layouts["DeMoN h5"]
    rows = [{"stage": f"shard reading {SIZE}, --codec {codec}, pairs/s (vs folder of PNG/NPY files)",
             "ours": layouts[codec]["rate"], "baseline": folder["rate"]} for codec in CODECS]
    rows += [{"stage": f"shard reading {SIZE}, --codec {codec}, CPU ms per pair (vs folder of PNG/NPY files)",
              "ours": layouts[codec]["cpu_ms"], "baseline": folder["cpu_ms"], "higher_is_better": False}
             for codec in CODECS]
    rows.append({"stage": f"shard reading {SIZE}, --codec {DEFAULT_CODEC}, pairs/s (vs DeMoN h5: WebP + LZ4 half)",
                 "ours": layouts[DEFAULT_CODEC]["rate"], "baseline": h5["rate"]})
    rows += [{"stage": f"storage {SIZE}, --codec {codec}, KiB per pair (vs DeMoN h5)", "ours": layouts[codec]["kib"],
              "baseline": h5["kib"], "higher_is_better": False} for codec in CODECS]
    rows.append({"stage": f"storage {SIZE}, --codec {DEFAULT_CODEC}, KiB per pair (vs PNG/NPY folder)",
                 "ours": layouts[DEFAULT_CODEC]["kib"], "baseline": folder["kib"], "higher_is_better": False})
    return rows


def print_layouts(result: dict) -> None:
    folder = result["layouts"]["folder"]
    print(f"{result['pairs']} pairs; ratios against the folder measured in this run")
    print(f"{'layout':<15} {'KiB/pair':>9} {'pairs/s':>8} {'vs folder':>10} {'CPU ms/pair':>12} {'vs folder':>10} "
          f"{'image err max/mean':>19} {'depth rel err':>14}")
    for name, layout in result["layouts"].items():
        image, mean, depth = layout["errors"]
        print(f"{name:<15} {layout['kib']:>9.1f} {layout['rate']:>8.0f} {layout['rate'] / folder['rate']:>9.2f}x "
              f"{layout['cpu_ms']:>12.2f} {folder['cpu_ms'] / layout['cpu_ms']:>9.2f}x {image:>10d} / {mean:<6.2f} "
              f"{depth:>14.2g}")


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported, with the option types
    from demon_data.commands.common import count

    parser = OneLineErrorParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=count, default=64, help="pairs (default 64)")
    parser.add_argument("--shards", default=None, help="measure on these pairs (a shard directory) instead of synth pairs")
    arguments = parser.parse_args()
    with exit_on_bad_input(Path(__file__).name):
        print_layouts(compare(arguments.n, arguments.shards))
