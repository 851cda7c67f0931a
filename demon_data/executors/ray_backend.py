"""Units as Ray tasks: one task per unit, on a local Ray instance or a cluster.

``--executor ray`` changes where units run, never what they produce: each task fixes its
thread count like a local pool worker, and Ray's own retries are off (the executor retries
a failed unit once, whatever the backend). At most one task per cluster CPU is handed to
Ray at a time; the backend says on stderr where they run (the instance's or the cluster's
address) and how many at a time.

``timeout`` bounds the time a unit runs, as on the local pool: it counts from when a worker
process starts the unit (each task reports that before it runs its unit), not while the
unit waits for a worker (a free one, or a new process after one was killed). A task past it
is cancelled (its worker process killed) and fails with a :class:`TimeoutError`.

The nodes must be able to import ``demon_data`` (install the package on every node, or
start the cluster with a ``runtime_env``); paths in ``params`` must be readable there.
"""

from __future__ import annotations

import collections
import concurrent.futures
import dataclasses
import logging
import math
import os
import sys
import threading
import time

from ..errors import InputError
from .backends import _limit_threads

_POLL_SECONDS = 0.2
#: "0": Ray gives a local instance 127.0.0.1 addresses; read when ray is first imported, so a
#: process that imported ray before creating the backend keeps the network address.
_LOOPBACK_ONLY = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def _run_unit(fn, params, unit):
    """A streaming task: yields ``None`` once the worker starts the unit (its thread count
    fixed), then the unit's result."""
    _limit_threads(1)
    yield None
    yield fn(params, unit)


@dataclasses.dataclass
class _Handed:
    """A unit handed to Ray; ``deadline`` is set when its task reports that it started."""

    future: concurrent.futures.Future
    unit: int
    deadline: float | None = None


def _init_ray(ray, address: str | None) -> None:
    """Join the cluster at ``address``, or without one start a private local instance."""
    options = {"logging_level": logging.WARNING, "log_to_driver": False}
    if address is None:
        options.update(address="local", include_dashboard=False)
    else:
        options["address"] = address
    try:
        ray.init(**options)
    except ConnectionError as error:
        raise InputError(f"--ray-address {address}: cannot connect to Ray ({error})") from None


class RayBackend:
    """Submits units to Ray: joins ``address`` or ``$RAY_ADDRESS`` (``auto``: the cluster this
    node belongs to), and without either starts a private local instance that :meth:`close`
    shuts down again. If this process already called ``ray.init``, that connection is used."""

    def __init__(self, address: str | None = None, timeout: float | None = None):
        address = address or os.environ.get("RAY_ADDRESS")
        if address is None:
            # Ray announces a local instance on the machine's network address unless told that
            # it runs without a cluster; a private instance needs loopback only.
            os.environ.setdefault(_LOOPBACK_ONLY, "0")
        try:
            import ray
        except ImportError:
            raise InputError("--executor ray needs Ray: pip install 'demon-data[ray]'") from None
        self._ray = ray
        self.timeout = timeout
        self._owns_connection = not ray.is_initialized()
        if self._owns_connection:
            _init_ray(ray, address)
        self.parallelism = max(1, int(ray.cluster_resources().get("CPU", 1)))
        where = "a private Ray instance" if self._owns_connection and address is None else "Ray"
        print(f"demon-data: units run on {where} at {ray.get_runtime_context().gcs_address}, "
              f"{self.parallelism} at a time (one per CPU)", file=sys.stderr)
        self._task = ray.remote(_run_unit).options(num_cpus=1, max_retries=0, retry_exceptions=False,
                                                   num_returns="streaming")
        self._waiting: collections.deque = collections.deque()  # (future, fn, params, unit) not yet handed over
        self._running: dict = {}  # ObjectRefGenerator -> _Handed
        self._wake = threading.Condition()
        self._stopping = False
        self._monitor = threading.Thread(target=self._serve, name="ray-units", daemon=True)
        self._monitor.start()

    def submit(self, fn, params, unit) -> concurrent.futures.Future:
        future = concurrent.futures.Future()
        with self._wake:
            self._waiting.append((future, fn, params, unit))
            self._wake.notify()
        return future

    def _serve(self) -> None:
        """Hand units to Ray, note when they start, collect finished ones, cancel those past
        their time; if Ray itself fails (the cluster is gone), fail every unit not finished yet
        with its error."""
        try:
            while self._step():
                pass
        except Exception as error:
            with self._wake:
                left = [handed.future for handed in self._running.values()] + [item[0] for item in self._waiting]
                self._running.clear()
                self._waiting.clear()
            for future in left:
                future.set_exception(error)

    def _step(self) -> bool:
        """One round: hand over, wait up to a poll interval for tasks' next items, take them;
        False once closing."""
        with self._wake:
            while not self._stopping and not self._waiting and not self._running:
                self._wake.wait()
            if self._stopping:
                return False
            while self._waiting and len(self._running) < self.parallelism:
                future, fn, params, unit = self._waiting.popleft()
                self._running[self._task.remote(fn, params, unit)] = _Handed(future, unit)
            tasks = list(self._running)
        ready, rest = self._ray.wait(tasks, num_returns=1, timeout=_POLL_SECONDS)
        if ready and rest:
            more, rest = self._ray.wait(rest, num_returns=len(rest), timeout=0)
            ready += more
        for task in ready:
            self._take(task)
        self._cancel_late(rest)
        return True

    def _take(self, task) -> None:
        """The task's next item: its start (the unit's time counts from now), result or error."""
        handed = self._running[task]
        try:
            item = self._ray.get(next(task))
        except Exception as error:  # the unit's own exception rather than Ray's wrapper of it
            self._pop(task)
            handed.future.set_exception(getattr(error, "cause", None) or error)
            return
        if handed.deadline is None:
            handed.deadline = math.inf if self.timeout is None else time.monotonic() + self.timeout
        else:
            self._pop(task)
            handed.future.set_result(item)

    def _cancel_late(self, tasks) -> None:
        """Cancel the tasks whose unit has run past its deadline (their worker processes killed)."""
        now = time.monotonic()
        for task in tasks:
            handed = self._running[task]
            if handed.deadline is not None and now > handed.deadline:
                self._ray.cancel(task, force=True)
                self._pop(task)
                error = TimeoutError(f"unit {handed.unit} ran past --unit-timeout {self.timeout:g} s")
                handed.future.set_exception(error)

    def _pop(self, task) -> _Handed:
        with self._wake:
            return self._running.pop(task)

    def close(self, cancel: bool = False) -> None:
        with self._wake:
            self._stopping = True
            self._wake.notify()
        self._monitor.join()
        if cancel:
            for task, handed in self._running.items():
                self._ray.cancel(task, force=True)
                handed.future.cancel()
            for future, *_ in self._waiting:
                future.cancel()
        if self._owns_connection:
            self._ray.shutdown()
