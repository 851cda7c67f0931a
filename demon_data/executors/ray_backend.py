"""Units as Ray tasks: one task per unit, on a local Ray instance or a cluster.

``--executor ray`` changes where units run, never what they produce: each task fixes its
thread count like a local pool worker, Ray's own retries are off (the executor retries a
failed unit once, whatever backend), and a task past ``timeout`` seconds is cancelled (its
worker process killed) and reported as a :class:`TimeoutError`.

The nodes must be able to import ``demon_data`` (install the package on every node, or
start the cluster with a ``runtime_env``); ``params`` paths must be readable there.
"""

from __future__ import annotations

import concurrent.futures
import logging
import threading

from ..errors import InputError
from .backends import _limit_threads


def _run_unit(fn, params, unit):
    _limit_threads(1)
    return fn(params, unit)


class RayBackend:
    """Submits units to Ray; joins ``address`` (or ``$RAY_ADDRESS``, or a running local
    instance), otherwise starts a local instance that :meth:`close` shuts down again.
    If this process already called ``ray.init``, that connection is used as it is."""

    def __init__(self, address: str | None = None, timeout: float | None = None):
        try:
            import ray
        except ImportError:
            raise InputError("--executor ray needs Ray: pip install 'demon-data[ray]'") from None
        self._ray = ray
        self.timeout = timeout
        self._owns_connection = not ray.is_initialized()
        if self._owns_connection:
            try:
                ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False,
                         include_dashboard=False)
            except ConnectionError as error:
                raise InputError(f"--ray-address {address}: cannot connect to Ray ({error})") from None
        self.parallelism = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._task = ray.remote(_run_unit).options(num_cpus=1, max_retries=0, retry_exceptions=False)
        self._pending: dict[concurrent.futures.Future, object] = {}
        self._lock = threading.Lock()

    def submit(self, fn, params, unit) -> concurrent.futures.Future:
        ref = self._task.remote(fn, params, unit)
        future = concurrent.futures.Future()
        with self._lock:
            self._pending[future] = ref
        timer = None
        if self.timeout is not None:
            timer = threading.Timer(self.timeout, self._expire, (future, ref, unit))
            timer.daemon = True
            timer.start()

        def settle(ray_future):
            if timer is not None:
                timer.cancel()
            try:
                result = ray_future.result()
            except BaseException as error:  # the unit's own exception, not Ray's wrapper
                self._finish(future, error=getattr(error, "cause", None) or error)
            else:
                self._finish(future, result=result)

        ref.future().add_done_callback(settle)
        return future

    def _finish(self, future, result=None, error=None) -> None:
        with self._lock:
            if self._pending.pop(future, None) is None:
                return  # already settled (timed out or cancelled)
        if error is None:
            future.set_result(result)
        else:
            future.set_exception(error)

    def _expire(self, future, ref, unit) -> None:
        self._ray.cancel(ref, force=True)
        self._finish(future, error=TimeoutError(f"unit {unit} ran past --unit-timeout {self.timeout:g} s"))

    def close(self, cancel: bool = False) -> None:
        with self._lock:
            pending = list(self._pending.items())
        if cancel:
            for future, ref in pending:
                self._ray.cancel(ref, force=True)
                self._finish(future, error=concurrent.futures.CancelledError())
        if self._owns_connection:
            self._ray.shutdown()
