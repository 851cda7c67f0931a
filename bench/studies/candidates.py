"""The candidate pairs the studies measure: a sequence's decoded views, the candidates that pass
the geometric criteria, and view 2 turned by an injected pose error."""

from __future__ import annotations

import numpy as np
import torch

from demon_data import geometry
from demon_data.pairs import criteria


def turned(R12, t12, degrees, rng):
    """The motion with view 2 turned about its own centre by ``degrees`` about a random axis."""
    if degrees == 0:
        return R12, t12
    axis = rng.normal(size=3)
    turn = geometry.angle_axis_to_matrix(torch.as_tensor(axis / np.linalg.norm(axis) * np.radians(degrees)))
    turn = turn.to(R12.dtype)
    return turn @ R12, (turn @ t12[..., None])[..., 0]


def geometric_candidates(sequence, views, window=30, stride=1, min_valid_depth=None):
    """``(i, j)`` within ``window`` frames that pass baseline >= 5 cm and visibility >= 50 % (and,
    given ``min_valid_depth``, have depth on that share of view 1's pixels)."""
    K = torch.as_tensor(sequence.K, dtype=torch.float32)[None]
    found = []
    for i in sequence.usable[::stride]:
        if min_valid_depth is not None and float(criteria.valid_depth_fraction(views.depth(i)[None])) < min_valid_depth:
            continue
        for j in sequence.usable:
            if not 1 <= j - i <= window:
                continue
            R12, t12 = views.motion(i, j)
            if float(criteria.baseline(t12)) < 0.05:
                continue
            depth1, K1 = criteria.subgrid(views.depth(i)[None], K, 3)
            if float(criteria.visibility(depth1, K1, R12, t12, views.depth(i).shape, K)) >= 0.5:
                found.append((i, j))
    return found


class Views:
    """Decoded frames of a sequence as tensors (image [3, H, W] on [0, 1], depth [H, W])."""

    def __init__(self, sequence):
        self.sequence, self.items = sequence, {}

    def get(self, i):
        if i not in self.items:
            image, depth = self.sequence.load(self.sequence.frames[i])
            self.items[i] = (torch.from_numpy(image).permute(2, 0, 1).float() / 255, torch.from_numpy(depth))
        return self.items[i]

    def depth(self, i):
        return self.get(i)[1]

    def motion(self, i, j):
        f1, f2 = self.sequence.frames[i], self.sequence.frames[j]
        R12, t12 = criteria.motion(*(torch.as_tensor(a)[None] for a in (f1.R, f1.t, f2.R, f2.t)))
        return R12.float(), t12.float()


class ArrayViews(Views):
    """Frames held in memory (a synthetic video) with the :class:`Views` interface."""

    def __init__(self, images, depths, R, t):
        super().__init__(None)
        self.images, self.depths, self.R, self.t = images, depths, R, t

    def get(self, i):
        return torch.from_numpy(self.images[i]).permute(2, 0, 1).float() / 255, torch.from_numpy(self.depths[i])

    def motion(self, i, j):
        R12, t12 = criteria.motion(*(torch.as_tensor(a)[None] for a in (self.R[i], self.t[i], self.R[j], self.t[j])))
        return R12.float(), t12.float()
