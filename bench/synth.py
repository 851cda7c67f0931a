"""Synth throughput and verify throughput on this machine.

    .venv/bin/python bench/synth.py [--n 24] [--size 256x192]

Prints pairs/s of `demon-data synth` in one process (the baseline) and on a pool of one
worker per core, and samples/s of `demon-data verify` against a plain webdataset pass that
only decodes (the baseline for verification's own cost).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _timed(function) -> float:
    start = time.perf_counter()
    function()
    return time.perf_counter() - start


def measure(quick: bool = True, n: int | None = None, size: str = "256x192") -> list[dict]:
    """Rows of (stage, ours, baseline, ratio) for the benchmark table."""
    import webdataset as wds

    from demon_data.cli import main
    from demon_data.inspection.verify import verify
    from demon_data.shards.reader import decode_member, resolve_shards

    n = n or (12 if quick else 48)
    cores = len(os.sched_getaffinity(0))
    with tempfile.TemporaryDirectory() as directory:
        common = ["synth", "--n", str(n), "--seed", "1", "--size", size, "--quiet"]
        inline = _timed(lambda: main(common + ["--out", f"{directory}/inline", "--workers", "0"]))
        pool = _timed(lambda: main(common + ["--out", f"{directory}/pool", "--workers", str(cores)]))
        files = resolve_shards(f"{directory}/pool")
        plain = _timed(lambda: sum(1 for _ in wds.WebDataset(files, shardshuffle=False).decode(decode_member)))
        checked = _timed(lambda: verify(f"{directory}/pool", progress=False))
    return [
        {"stage": f"synth {size}, pairs/s ({cores} workers vs 1 process)", "ours": n / pool, "baseline": n / inline},
        {"stage": "verify, samples/s (vs plain webdataset decode)", "ours": n / checked, "baseline": n / plain},
    ]


def print_table(rows: list[dict]) -> None:
    print(f"{'stage':<58}{'ours':>10}{'baseline':>10}{'ratio':>8}")
    for row in rows:
        print(f"{row['stage']:<58}{row['ours']:>10.2f}{row['baseline']:>10.2f}{row['ours'] / row['baseline']:>8.2f}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=24)
    parser.add_argument("--size", default="256x192")
    arguments = parser.parse_args()
    print_table(measure(quick=False, n=arguments.n, size=arguments.size))
