"""The decoded frames of one sequence as the pair filter and the sample writers read them
(a reader's frames, their poses and the cache they decode through are :mod:`demon_data.sources.frames`).

A :class:`Frames` decodes each frame once through a bounded cache
(:class:`demon_data.sources.frames.FrameCache`) and hands it out as a :class:`DecodedFrame`;
it is what the engine returns with its pairs, so a writer takes the kept pairs' pixels from
it without decoding them again.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from demon_data.errors import InputError, count_skip
from demon_data.pairs import criteria
from demon_data.sources.frames import FrameCache, FrameError, Sequence


class DecodedFrame(NamedTuple):
    """One frame: ``image [H, W, 3]`` uint8 and ``depth [H, W]`` float32 metres as decoded, and
    the same as tensors on the filter's device (``image_t [3, H, W]`` uint8, ``depth_t``; on
    the CPU they share memory with the arrays)."""

    image: np.ndarray
    depth: np.ndarray
    image_t: torch.Tensor
    depth_t: torch.Tensor


class Frames:
    """A sequence's frames through one bounded cache; a frame that cannot be decoded is
    counted once (``frames skipped: <reason>``), or stops the run with ``strict``."""

    def __init__(self, sequence: Sequence, capacity: int, device, counters, examples, strict: bool):
        self.device, self.counters, self.examples, self.strict = device, counters, examples, strict
        self._cache = FrameCache(sequence, capacity, convert=self._convert)
        self._valid_fraction: dict[int, float] = {}

    def _convert(self, image, depth) -> DecodedFrame:
        image_t = torch.from_numpy(image).to(self.device).permute(2, 0, 1)
        return DecodedFrame(image, depth, image_t, torch.from_numpy(depth).to(self.device))

    @property
    def decodes(self) -> int:
        """Frames decoded so far (each once while it stays in the cache)."""
        return self._cache.decodes

    def get(self, index: int) -> DecodedFrame | None:
        """Frame ``index`` of the sequence, or None where it cannot be decoded."""
        try:
            return self._cache.get(index)
        except FrameError as error:
            if self.strict:
                raise InputError(str(error)) from None
            if index not in self._valid_fraction:
                count_skip(self.counters, self.examples, f"frames skipped: {error.reason}", error)
                self._valid_fraction[index] = -1.0
            return None

    def valid(self, index: int) -> float:
        """Valid-depth fraction of a frame (-1 where it cannot be decoded)."""
        if index not in self._valid_fraction:
            frame = self.get(index)
            if frame is not None:
                self._valid_fraction[index] = float(criteria.valid_depth_fraction(frame.depth_t[None])[0])
        return self._valid_fraction[index]
