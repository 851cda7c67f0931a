"""Where units run: in this process, or on a local pool of worker processes.

A backend has ``submit(fn, params, unit) -> concurrent.futures.Future`` and ``close()``.
The local pool restarts each worker after a bounded number of units (so memory held by a
long-lived library, Blender's above all, stays flat), turns a crashed or hung worker into
a failed future instead of a broken pool, and fixes each worker's thread count so results
do not depend on how many workers run.

Workers are forked from a multiprocessing *forkserver*: a clean process, started once, that
has imported the unit's module (torch, trimesh, the job's code) before any worker exists.
Once it is up, a worker, or a restarted one, starts in milliseconds instead of importing for
seconds, and the imported libraries' memory is shared between workers until written. Like spawned
workers, forked ones inherit nothing of the writing process's state (threads, Blender).
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os

import pebble


def _limit_threads(threads: int) -> None:
    os.environ["OMP_NUM_THREADS"] = str(threads)
    os.environ["DEMON_WORKER_THREADS"] = str(threads)
    import torch

    torch.set_num_threads(threads)


class InlineBackend:
    """Runs each unit immediately in this process (``--workers 0``: debugging, tiny jobs)."""

    parallelism = 1

    def submit(self, fn, params, unit):
        future = concurrent.futures.Future()
        try:
            future.set_result(fn(params, unit))
        except Exception as error:  # reported per unit, like a worker's failure
            future.set_exception(error)
        return future

    def close(self, cancel=False):
        pass


def _forkserver(preload: tuple[str, ...]):
    """The forkserver context, importing ``preload`` when it starts (once per process: a
    forkserver already running keeps what it imported)."""
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(list(preload))
    return context


class LocalPoolBackend:
    """A pebble process pool of ``workers`` processes forked from a forkserver that imported
    the modules in ``preload`` (the unit's)."""

    def __init__(self, workers: int, threads_per_worker: int = 1, units_per_worker: int = 0, timeout: float | None = None,
                 preload: tuple[str, ...] = ()):
        self.timeout = timeout
        self.parallelism = workers
        self.pool = pebble.ProcessPool(
            max_workers=workers,
            max_tasks=units_per_worker,
            initializer=_limit_threads,
            initargs=(threads_per_worker,),
            context=_forkserver(preload),
        )

    def submit(self, fn, params, unit):
        """``timeout`` bounds the time the unit runs: pebble counts it from when a worker process
        starts the unit (takes it, its initializer done), not while the unit waits for a worker
        (a free one, or a new process after one was killed)."""
        return self.pool.schedule(fn, args=(params, unit), timeout=self.timeout)

    def close(self, cancel=False):
        if cancel:
            self.pool.stop()
        else:
            self.pool.close()
        self.pool.join()


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
