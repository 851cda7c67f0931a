"""Starting the local pool's workers: forked from a forkserver that imported the unit's module
once (``LocalPoolBackend``) against spawned processes that each import it themselves (the
pool before, built here with pebble's ``spawn`` context and otherwise the same options).

Two measures, each in a fresh Python process (so the forkserver starts, and imports, in each)
on a pool of one worker per core running synth units at 64x48: the seconds until every
worker has returned its first unit (a run's start-up), and the seconds for ``8 x workers``
units with a worker restarted after every unit (what the renderers' bounded units per
worker do to long runs, at its most frequent).

Run: ``.venv/bin/python bench/workers.py``
"""

from __future__ import annotations

import json
import multiprocessing
import os
import subprocess
import sys
import time

import pebble

from demon_data.executors.backends import LocalPoolBackend, _limit_threads
from demon_data.jobs import synth
from demon_data.setting_fields import parse_size


def _spawned_pool(workers: int, units_per_worker: int) -> pebble.ProcessPool:
    return pebble.ProcessPool(max_workers=workers, max_tasks=units_per_worker, initializer=_limit_threads,
                              initargs=(1,), context=multiprocessing.get_context("spawn"))


def _seconds(pool_submit, units: int, params: dict) -> float:
    start = time.perf_counter()
    futures = [pool_submit(unit, params) for unit in range(units)]
    for future in futures:
        future.result()
    return time.perf_counter() - start


def _run(kind: str, workers: int, units: int, units_per_worker: int, params: dict) -> float:
    if kind == "spawn":
        pool = _spawned_pool(workers, units_per_worker)
        seconds = _seconds(lambda unit, p: pool.schedule(synth.synth_unit, args=(p, unit)), units, params)
        pool.close()
        pool.join()
        return seconds
    backend = LocalPoolBackend(workers, units_per_worker=units_per_worker, preload=(synth.synth_unit.__module__,))
    seconds = _seconds(lambda unit, p: backend.submit(synth.synth_unit, p, unit), units, params)
    backend.close()
    return seconds


def _run_in_a_new_process(kind: str, workers: int, units: int, units_per_worker: int) -> float:
    command = [sys.executable, os.path.abspath(__file__), "--one", kind, str(workers), str(units), str(units_per_worker)]
    result = subprocess.run(command, check=True, capture_output=True, text=True)
    return json.loads(result.stdout.splitlines()[-1])


def measure(quick: bool = True) -> list[dict]:
    """Rows (stage, ours, baseline) for bench/run.py; lower is better."""
    workers = len(os.sched_getaffinity(0))
    rows = []
    for label, units, units_per_worker in (("first unit of every worker", workers, 0),
                                           (f"{8 * workers} units, a worker restarted after each", 8 * workers, 1)):
        baseline = _run_in_a_new_process("spawn", workers, units, units_per_worker)
        ours = _run_in_a_new_process("forkserver", workers, units, units_per_worker)
        rows.append({"stage": f"local pool of {workers} workers, seconds to the {label} (vs spawned workers)",
                     "ours": ours, "baseline": baseline, "higher_is_better": False})
    return rows


if __name__ == "__main__":
    if sys.argv[1:2] == ["--one"]:
        kind, workers, units, units_per_worker = sys.argv[2], *map(int, sys.argv[3:6])
        params = synth.SynthParams(n=units, pairs_per_scene=1, size=parse_size("64x48")).to_dict()
        print(json.dumps(_run(kind, workers, units, units_per_worker, params)))
    else:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from run import print_table

        from demon_data.cli import OneLineErrorParser

        OneLineErrorParser(description=__doc__.split("\n\n")[0]).parse_args()
        print_table(measure(quick=False))
