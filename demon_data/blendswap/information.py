"""Does a rendered view carry enough information to train on?

A view that is mostly near-black or near-white (a dark corner, a lamp filling the frame,
an unlit wall) or nearly flat (a bare wall seen up close) gives a network nothing to match.
Two measures on the 8-bit image's grey values in [0, 1]:

- ``clipped``: the share of pixels at most ``DARK`` or at least ``BRIGHT``;
- ``gradient``: the mean absolute difference of horizontally and vertically neighbouring
  pixels, averaged over both directions.

Calibration on real frames (200 frames of TUM RGB-D fr1/rpy at 256 x 192, every fifth one,
motion blur included): ``clipped`` is at most 0.27 (median 0.13) and ``gradient`` at least
0.0144 (median 0.022). The defaults reject views with more than half of their pixels
clipped or a gradient below 0.005, a third of the least textured real frame.
"""

from __future__ import annotations

import numpy as np

DARK = 8 / 255
BRIGHT = 247 / 255


def grey(image: np.ndarray) -> np.ndarray:
    """Rec. 601 grey values in [0, 1] of an 8-bit RGB image ``[H, W, 3]``."""
    return (np.asarray(image, np.float64) @ np.array([0.299, 0.587, 0.114])) / 255.0


def information(image: np.ndarray) -> dict[str, float]:
    """``{"clipped": share, "gradient": mean absolute neighbour difference}`` of an 8-bit RGB image."""
    g = grey(image)
    gradient = (np.abs(np.diff(g, axis=1)).mean() + np.abs(np.diff(g, axis=0)).mean()) / 2
    return {"clipped": float(((g <= DARK) | (g >= BRIGHT)).mean()), "gradient": float(gradient)}


def information_rejection(image: np.ndarray, max_clipped: float = 0.5, min_gradient: float = 0.005) -> str | None:
    """``"clipped_view"`` or ``"flat_view"`` when the image carries too little information, else None."""
    measures = information(image)
    if measures["clipped"] > max_clipped:
        return "clipped_view"
    if measures["gradient"] < min_gradient:
        return "flat_view"
    return None
