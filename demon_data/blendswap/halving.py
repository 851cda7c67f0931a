"""The points of a triangle soup cut finer until no edge is longer than ``max_edge``: the surface
samples of the free space's voxel grid (:mod:`demon_data.blendswap.free_space`, step 1).

Every edge longer than ``max_edge`` is halved at its midpoint, round after round: a triangle
with one long edge becomes two (the midpoint joined to the opposite corner), with two long
edges a corner triangle and the rest cut along its shorter diagonal, with three the four of
the midpoints; the pieces are cut again while an edge is long. These are the rules of
``trimesh.remesh.subdivide_to_size``, which gives the same points. Here each triangle is cut on
its own corners' coordinates (an edge two triangles share is halved at the same point by both),
and a triangle whose edges are all short leaves the rounds: the cost is the pieces still being
cut, not a mesh of every piece with its shared edges found again each round (the demo
interiors' triangles are cut 3-3.5x faster; their whole free space 2.4-2.8x,
``bench/free_space.py``).
"""

from __future__ import annotations

from typing import Iterator

import numpy as np

def halved_points(vertices: np.ndarray, faces: np.ndarray, max_edge: float) -> Iterator[np.ndarray]:
    """``[n, 3]`` arrays of points: ``vertices``, then the midpoints each round adds."""
    yield vertices
    triangles = vertices[faces]
    while True:
        ends = np.roll(triangles, -1, axis=1)  # edge k runs from corner k to corner k + 1
        long = (((triangles - ends) ** 2).sum(axis=2)) ** 0.5 > max_edge
        count = long.sum(axis=1)
        if not count.any():
            return
        middles = (triangles + ends) / 2
        yield middles[long]
        triangles = np.concatenate([_one(triangles, middles, long, count == 1),
                                    _two(triangles, middles, long, count == 2),
                                    _three(triangles, middles, count == 3)])


def _corners(triangles: np.ndarray, first: np.ndarray, offset: int) -> np.ndarray:
    return triangles[np.arange(len(first)), (first + offset) % 3]


def _one(triangles, middles, long, chosen) -> np.ndarray:
    """Two pieces of each triangle with one long edge (a, b): [a, p, c] and [p, b, c]."""
    triangles, middles, j = triangles[chosen], middles[chosen], np.argmax(long[chosen], axis=1)
    a, b, c = (_corners(triangles, j, k) for k in (0, 1, 2))
    p = _corners(middles, j, 0)
    return np.concatenate([np.stack([a, p, c], 1), np.stack([p, b, c], 1)])


def _two(triangles, middles, long, chosen) -> np.ndarray:
    """Three pieces of each triangle with two long edges (a, b) and (b, c), halved at p and q:
    the corner [p, b, q] and the quad (a, p, q, c) cut along its shorter diagonal."""
    triangles, middles = triangles[chosen], middles[chosen]
    j = (np.argmin(long[chosen], axis=1) + 1) % 3
    a, b, c = (_corners(triangles, j, k) for k in (0, 1, 2))
    p, q = _corners(middles, j, 0), _corners(middles, j, 1)
    along_aq = (((a - q) ** 2).sum(axis=1) <= ((p - c) ** 2).sum(axis=1))[:, None, None]
    first = np.where(along_aq, np.stack([a, p, q], 1), np.stack([a, p, c], 1))
    second = np.where(along_aq, np.stack([a, q, c], 1), np.stack([p, q, c], 1))
    return np.concatenate([np.stack([p, b, q], 1), first, second])


def _three(triangles, middles, chosen) -> np.ndarray:
    """The four pieces of each triangle whose edges are all long."""
    (v0, v1, v2), (m0, m1, m2) = np.moveaxis(triangles[chosen], 1, 0), np.moveaxis(middles[chosen], 1, 0)
    return np.concatenate([np.stack(piece, 1) for piece in ((v0, m0, m2), (m0, v1, m1), (m2, m1, v2), (m0, m1, m2))])
