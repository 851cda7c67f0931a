"""Uniform points in a union of annotated boxes, minus the exclusion boxes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..annotations.format import Box


@dataclass(frozen=True)
class Region:
    boxes: tuple[Box, ...]
    exclusions: tuple[Box, ...] = ()

    def __post_init__(self):
        if not self.boxes:
            raise ValueError("a region needs at least one box")

    def contains(self, points) -> np.ndarray:
        points = np.atleast_2d(points)
        inside = np.zeros(len(points), bool)
        for box in self.boxes:
            inside |= box.contains(points)
        for box in self.exclusions:
            inside &= ~box.contains(points)
        return inside

    def sample(self, rng, max_tries: int = 1000) -> np.ndarray | None:
        """One point uniform over the region, or None when ``max_tries`` draws all fell in exclusions.

        A box is chosen in proportion to its volume and a point drawn in it; the point is kept
        with probability 1 / (number of boxes holding it), which makes overlaps count once.
        """
        volumes = np.array([box.volume for box in self.boxes])
        for _ in range(max_tries):
            box = self.boxes[int(rng.choice(len(self.boxes), p=volumes / volumes.sum()))]
            point = box.sample(rng, 1)[0]
            holders = sum(bool(b.contains(point)[0]) for b in self.boxes)
            if rng.uniform() * holders > 1.0:
                continue
            if any(b.contains(point)[0] for b in self.exclusions):
                continue
            return point
        return None
