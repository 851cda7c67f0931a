"""import-h5 memory and speed on synthetic files in DeMoN's layout (640 x 480 views).

Our figure: the peak resident memory of ``demon-data import-h5 --workers 0
--samples-per-shard 32`` (one process) for a file and for a file six times as large, and
its samples per second. Memory is bounded by the shard buffer (samples per shard), not by
the file: groups are decoded one block at a time. Baseline,
measured in the same run: a reader that loads the whole file into memory first (what a
plain ``{k: v[()] for ...}`` copy does; it imports the same libraries, so the difference is
data), and the decode-only speed (WebP + LZ4, no
resampling or encoding). Run: ``.venv/bin/python bench/import_h5.py [--groups 20]``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from demon_data.cli import OneLineErrorParser
from demon_data.commands.common import count
from demon_data.errors import exit_on_bad_input
from demon_data.sources import demon_h5

W, H, VIEWS = 640, 480, 3

_LOAD_ALL = """
import resource, sys, h5py
import demon_data.cli, demon_data.executors, demon_data.sources.demon_h5  # the same libraries as import-h5
data = {}
with h5py.File(sys.argv[1]) as h5:
    h5.visititems(lambda name, item: data.__setitem__(name, item[()]) if hasattr(item, "dtype") else None)
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""

_IMPORT = """
import resource, sys
from demon_data.cli import main
status = main(["import-h5", sys.argv[1], "--out", sys.argv[2], "--workers", "0", "--quiet",
               "--samples-per-shard", "32"])
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, status)
"""


def smooth_view(rng) -> demon_h5.View:
    y, x = np.mgrid[0:H, 0:W] / 40.0
    phase = rng.uniform(0, 6, 3)
    image = np.stack([127 + 100 * np.sin(x + p) * np.cos(y - p) for p in phase], -1).astype(np.uint8)
    depth = (2.0 + np.sin(x / 3) + rng.uniform(0, 0.01, (H, W))).astype(np.float32)
    R = np.eye(3)
    return demon_h5.View("v", image, depth, np.array([[570.3, 0, 320], [0, 570.3, 240], [0, 0, 1.0]]), R,
                         rng.normal(size=3))


def write_file(path: str, groups: int):
    import h5py

    rng = np.random.default_rng(0)
    views = [smooth_view(rng) for _ in range(VIEWS)]
    pairs = [(a, b) for a in range(VIEWS) for b in range(VIEWS) if a != b]
    with h5py.File(path, "w") as h5:
        for g in range(groups):
            demon_h5.write_group(h5, f"bench.scene_{g:05d}-{g:07d}", views, pairs, quality=90)


def run(code: str, *args) -> tuple[list[str], float]:
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, check=True)
    return out.stdout.split("\n")[-2].split(), time.perf_counter() - start


def decode_only(path: str) -> tuple[int, float]:
    start = time.perf_counter()
    count = 0
    with demon_h5.open_file(path) as h5:
        for group in demon_h5.list_groups(h5):
            for index in range(VIEWS):
                demon_h5.read_view(h5, group, index, path)
                count += 1
    return count, time.perf_counter() - start


def _measure_files(groups: int):
    """Rows (groups, file MB, import peak MB, load-all peak MB, import samples/s) for a file and
    one six times as large, and the decode-only views/s of the larger one."""
    pairs_per_group = VIEWS * (VIEWS - 1)
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for count in (groups, 6 * groups):
            path = os.path.join(tmp, f"sun3d_train_{count}.h5")
            write_file(path, count)
            size_mb = os.path.getsize(path) / 1e6
            (ours_kb, status), seconds = run(_IMPORT, path, os.path.join(tmp, f"out{count}"))
            assert status == "0"
            (naive_kb,), _ = run(_LOAD_ALL, path)
            rows.append((count, size_mb, int(ours_kb) / 1024, int(naive_kb) / 1024, count * pairs_per_group / seconds))
        views, decode_seconds = decode_only(path)
    return rows, views / decode_seconds


def measure(quick: bool = True) -> list[dict]:
    """Rows for bench/run.py: memory growth with the file size, and samples/s."""
    rows, decode_rate = _measure_files(15 if quick else 40)
    (_, small_mb, ours_small, naive_small, _), (_, large_mb, ours_large, naive_large, rate) = rows
    pairs_per_group = VIEWS * (VIEWS - 1)
    return [
        {"stage": f"import-h5 peak memory growth, MB, for {large_mb - small_mb:.0f} MB more file (vs load-all)",
         "ours": ours_large - ours_small, "baseline": naive_large - naive_small, "higher_is_better": False},
        {"stage": "import-h5 views/s, resampled + encoded (vs decode only)",
         "ours": rate * VIEWS / pairs_per_group, "baseline": decode_rate},
    ]


def main():
    parser = OneLineErrorParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--groups", type=count, default=20,
                        help="groups in the smaller synthetic file (the larger holds six times as many; default 20)")
    args = parser.parse_args()
    pairs_per_group = VIEWS * (VIEWS - 1)
    rows, decode_rate = _measure_files(args.groups)
    print("groups  file MB  import peak MB  load-all peak MB  ratio  import samples/s (incl. start-up)")
    for groups, size_mb, ours, naive, rate in rows:
        print(f"{groups:6d}  {size_mb:7.1f}  {ours:14.0f}  {naive:16.0f}  {ours / naive:5.2f}  {rate:8.1f}")
    growth_ours = rows[1][2] - rows[0][2]
    growth_naive = rows[1][3] - rows[0][3]
    print(f"peak memory growth for {rows[1][1] - rows[0][1]:.0f} MB more file: import {growth_ours:.0f} MB, "
          f"load-all {growth_naive:.0f} MB")
    import_views = rows[1][4] * VIEWS / pairs_per_group
    print(f"decode only (baseline): {decode_rate:.1f} views/s; import: {import_views:.1f} views/s "
          f"(ratio {import_views / decode_rate:.2f}; {VIEWS} views give {pairs_per_group} samples, "
          f"each resampled to 256x192 and encoded as PNG + EXR)")


if __name__ == "__main__":
    with exit_on_bad_input(Path(__file__).name):
        main()
