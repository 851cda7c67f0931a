"""A bounded memory of results computed in this process, keyed by the content of their inputs.

Where the same input comes back within a run, and the result is a deterministic function of
it, remembering the last few results saves the work without changing what is written: a
video filter encodes a reference frame once for all its partners (:mod:`demon_data.codecs`),
and a worker rendering one scene's blocks measures its free space once
(:func:`demon_data.blendswap.sampling.measure_free_space`).
"""

from __future__ import annotations

import collections
import contextlib
import hashlib
import threading

import numpy as np


def fingerprint(array: np.ndarray) -> tuple:
    """An array's shape, dtype and a 16-byte BLAKE2b digest of its bytes: equal exactly when the arrays are."""
    array = np.ascontiguousarray(array)
    return array.shape, array.dtype.str, hashlib.blake2b(array.data, digest_size=16).digest()


class RecentResults:
    """The last ``size`` results of ``compute`` by key, the oldest forgotten first (``size`` 0 remembers none)."""

    def __init__(self, size: int):
        self.size = size
        self._results = collections.OrderedDict()
        self._lock = threading.Lock()  # callers may compute from threads

    def clear(self) -> None:
        with self._lock:
            self._results.clear()

    @contextlib.contextmanager
    def off(self):
        """Within: nothing remembered or answered, every result computed anew (what was held is forgotten)."""
        size = self.size
        with self._lock:
            self._results.clear()
            self.size = 0
        try:
            yield
        finally:
            self.size = size

    def get(self, key, compute):
        with self._lock:
            if key in self._results:
                self._results.move_to_end(key)
                return self._results[key]
        value = compute()
        with self._lock:
            self._results[key] = value
            while len(self._results) > self.size:
                self._results.popitem(last=False)
        return value
