"""The Ray executor's cost: the same synth job on a private local Ray instance and on the local
pool, both with one worker per core, wall clock including start-up (Ray's instance, the pool's
worker processes), and the same job's shards compared byte for byte.

Run: ``.venv/bin/python bench/ray_executor.py [--n 128]`` (needs ``pip install 'demon-data[ray]'``).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

SIZE = "128x96"


def _timed_run(out: Path, n: int, *executor) -> float:
    from demon_data.cli import main

    start = time.perf_counter()
    status = main(["synth", "--n", str(n), "--seed", "2", "--size", SIZE, "--pairs-per-scene", "2",
                   "--samples-per-shard", "8", "--out", str(out), "--quiet", *executor])
    assert status == 0
    return time.perf_counter() - start


def measure(quick: bool = True, n: int | None = None) -> list[dict]:
    """Rows (stage, ours, baseline) for bench/run.py."""
    import ray  # noqa: F401  (ImportError without the extra)

    n = n or (32 if quick else 128)
    cores = len(os.sched_getaffinity(0))
    with tempfile.TemporaryDirectory() as directory:
        base = Path(directory)
        pool = _timed_run(base / "pool", n, "--workers", str(cores))
        on_ray = _timed_run(base / "ray", n, "--executor", "ray")
        same = all((base / "ray" / p.name).read_bytes() == p.read_bytes() for p in (base / "pool").glob("*.tar"))
    assert same, "Ray wrote different shards than the local pool"
    return [{"stage": f"synth {SIZE} {n} pairs on private local Ray, pairs/s with start-up (vs local pool)",
             "ours": n / on_ray, "baseline": n / pool}]


if __name__ == "__main__":
    import sys

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from run import print_table

    from demon_data.cli import OneLineErrorParser
    from demon_data.commands.common import count
    from demon_data.errors import exit_on_bad_input

    parser = OneLineErrorParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=count, default=128)
    arguments = parser.parse_args()
    with exit_on_bad_input(Path(__file__).name):
        print_table(measure(quick=False, n=arguments.n))
