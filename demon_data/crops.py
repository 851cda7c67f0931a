"""Read-time crops: a sample's views resampled to a target K and size, or randomly cropped
and scaled, every K kept exact (docs/conventions.md, "Resampling" and "A sample").

Writers may store views at their own resolution (``--size native``); a network wants its own
size and intrinsics. :func:`to_intrinsics` gives every view the same target K and size
(DeMoN's K by default: scale so the focal lengths match, then crop or pad about the principal
point), so the views form pairs; :func:`random_crop` cuts a random window of the output's
aspect (times an aspect factor) and scale from each view and resizes it to the output size,
the K of the stored pixels following the crop exactly.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .geometry.resample import nearest_to_intrinsics, resample_to_intrinsics
from .sample import MEMBERS, Sample, View

#: How a member is resampled, by its ``interpolation`` (:class:`demon_data.sample.Member`):
#: ``(array, K, size, target K) -> array``.
RESAMPLERS = {
    "area": lambda image, k, size, target_k: resample_to_intrinsics(image, None, k, size, target_k)[0],
    "nearest": nearest_to_intrinsics,
}


def resample_view(view: View, size: tuple[int, int], target_k) -> View:
    """``view`` at ``size = (W, H)`` with intrinsics ``target_k``: each member it holds
    resampled as its declaration says (:data:`RESAMPLERS`): the image area-averaged and
    interpolated (grey outside), depth and normals from the nearest pixel (0 outside: unknown)."""
    target_k = np.asarray(target_k, np.float64)
    resampled = {member.stem: RESAMPLERS[member.interpolation](getattr(view, member.stem), view.K, size, target_k)
                 for member in MEMBERS if getattr(view, member.stem) is not None}
    return dataclasses.replace(view, **resampled, K=target_k)


def to_intrinsics(sample: Sample, size: tuple[int, int], target_k=None) -> Sample:
    """Every view of ``sample`` at ``size`` with one K (``target_k``, default DeMoN's at ``size``)."""
    from .geometry.np import demon_intrinsics

    target_k = demon_intrinsics(*size) if target_k is None else target_k
    return dataclasses.replace(sample, views=[resample_view(view, size, target_k) for view in sample.views])


def crop_intrinsics(k, window, size) -> np.ndarray:
    """The K of a crop ``window = (x0, y0, w, h)`` (source pixels, edges) resized to ``size``."""
    x0, y0, w, h = window
    scale_x, scale_y = size[0] / w, size[1] / h
    k = np.asarray(k, np.float64)
    return np.array([[k[0, 0] * scale_x, 0.0, (k[0, 2] - x0) * scale_x],
                     [0.0, k[1, 1] * scale_y, (k[1, 2] - y0) * scale_y],
                     [0.0, 0.0, 1.0]])


def random_window(image_size, size, rng: np.random.Generator, scale=(1.0, 1.0), aspect=(1.0, 1.0)):
    """A crop window ``(x0, y0, w, h)`` inside an image of ``image_size = (W0, H0)``: of aspect
    ``W/H`` of ``size`` times a factor drawn log-uniformly from ``aspect`` (1: square pixels stay
    square), the largest such window that fits shrunk by a factor drawn log-uniformly from
    ``scale`` (>= 1: zoom in), at a uniform position."""
    width0, height0 = image_size
    ratio = size[0] / size[1] * float(np.exp(rng.uniform(*np.log(aspect))))
    zoom = float(np.exp(rng.uniform(*np.log(scale))))
    width = min(width0, height0 * ratio) / zoom
    height = width / ratio
    return float(rng.uniform(0, width0 - width)), float(rng.uniform(0, height0 - height)), width, height


def random_crop(sample: Sample, size: tuple[int, int], rng: np.random.Generator, scale=(1.0, 1.0),
                aspect=(1.0, 1.0), per_view: bool = False) -> Sample:
    """Every view cropped to a random window (:func:`random_window`) and resized to ``size``, its
    K following exactly. One window for all views of one size by default, so views that shared
    a size and K still do (and still form pairs); ``per_view``: a window drawn for each view."""
    if min(scale) < 1 or min(aspect) <= 0:
        raise ValueError(f"scale {scale} must be >= 1 and aspect {aspect} positive")
    views, windows = [], {}
    for view in sample.views:
        if per_view or view.size not in windows:
            windows[view.size] = random_window(view.size, size, rng, scale, aspect)
        views.append(resample_view(view, size, crop_intrinsics(view.K, windows[view.size], size)))
    return dataclasses.replace(sample, views=views)
