"""A view's camera and depth in the conventions DUSt3R's loaders compute with
(docs/export-dust3r.md says why each is what it is)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: The depth PNG's unit: DUSt3R's ScanNet++ loader divides the stored integers by 1000.
UNITS_PER_METRE = 1000
#: The largest depth a 16-bit PNG holds, in its units (65.535 m).
LARGEST_DEPTH = np.iinfo(np.uint16).max


def opencv_intrinsics(K) -> np.ndarray:
    """``K`` with the top-left pixel's centre at ``(0, 0)``: DUSt3R unprojects pixel column
    ``u`` at ``x = u`` (its ``depthmap_to_camera_coordinates``, its crops' OpenCV convention),
    where our ``K`` puts it at ``u + 0.5`` (docs/conventions.md, "Intrinsics")."""
    opencv = np.array(K, np.float64)
    opencv[:2, 2] -= 0.5
    return opencv


def camera_to_world(R, t) -> np.ndarray:
    """The ``[4, 4]`` camera-to-world matrix of a world-to-camera pose ``X_cam = R X_world + t``."""
    R, t = np.asarray(R, np.float64), np.asarray(t, np.float64).reshape(3)
    pose = np.eye(4)
    pose[:3, :3] = R.T
    pose[:3, 3] = -R.T @ t
    return pose


class DepthPng(NamedTuple):
    """A depth map as DUSt3R's 16-bit PNG: ``values`` in millimetres (0: invalid), how many of
    its pixels had a depth (``valid``), were sky (``sky``) and had one the PNG cannot hold
    (``out_of_range``: nearer than 0.5 mm or farther than 65.535 m), those last two written as 0."""

    values: np.ndarray
    valid: int
    sky: int
    out_of_range: int


def depth_png(depth: np.ndarray) -> DepthPng:
    """Planar depth in metres (0 unknown, ``+inf`` sky) as rounded millimetres: within 0.5 mm
    of the depth where it fits, 0 where unknown, sky or out of range."""
    finite = np.isfinite(depth) & (depth > 0)
    units = np.rint(np.where(finite, depth, 0).astype(np.float64) * UNITS_PER_METRE)
    fits = finite & (units >= 1) & (units <= LARGEST_DEPTH)
    values = np.where(fits, units, 0).astype(np.uint16)
    return DepthPng(values, int(finite.sum()), int(np.isposinf(depth).sum()), int((finite & ~fits).sum()))
