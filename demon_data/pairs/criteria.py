"""The pair criteria, one small pure function each, on the shared torch geometry.

Every function is batched over candidate pairs and knows nothing about where the views come
from: it takes poses, ``K``, depth maps and images as tensors (depth ``[B, H, W]`` metres,
images ``[B, 3, H, W]`` in ``[0, 1]``, ``R12 [B, 3, 3]``, ``t12 [B, 3]``), so every video
filter and the COLMAP filter share them. The measurements themselves live in
:mod:`demon_data.geometry.checks`; this module names what the filters compare.

Photo-consistency error (the paper's criterion, made precise): image 2 is warped into view 1
through depth 1 and the motion (bilinear, zeros outside); the error is the mean absolute
difference of the RGB values on ``[0, 1]`` over the view-1 pixels with valid depth that
project at least half a pixel inside image 2, averaged over the three channels. With gain
correction the warped image is first multiplied by the pair's least-squares gain, which
absorbs an auto-exposure change between the two frames.

Pose correction (the ``paper`` preset's photo-consistency criterion): the rotation, in
degrees, by which direct photometric alignment of image 2 to image 1 corrects the stored
relative pose (:mod:`demon_data.pairs.alignment`); unlike the error's value it does not grow
with motion blur, rolling shutter and sensor noise.
"""

from __future__ import annotations

import numpy as np
import torch

from demon_data import geometry

DEGREES = 180.0 / np.pi

#: Baseline bins of the released SUN3D script, metres.
RELEASED_BASELINE_BINS = ((0.01, 0.10), (0.10, 0.20), (0.20, 0.40), (0.40, 0.80), (0.80, 1.60),
                          (1.60, float("inf")))


def motion(R1, t1, R2, t2):
    """Relative motion ``(R12, t12)`` of candidate pairs from their world-to-camera poses."""
    return geometry.relative_motion(R1, t1, R2, t2)


def baseline(t12) -> torch.Tensor:
    """Distance between the camera centres ``[B]`` (metres for SUN3D and TUM)."""
    return geometry.baseline(t12)


def optical_axis_angle_deg(R12) -> torch.Tensor:
    """Angle between the two optical axes ``[B]``, degrees."""
    return geometry.optical_axis_angle(R12) * DEGREES


def rotation_deg(R12) -> torch.Tensor:
    """Rotation angle of the relative motion ``[B]``, degrees (reported, not filtered)."""
    return geometry.rotation_angle(R12) * DEGREES


def valid_depth_fraction(depth) -> torch.Tensor:
    """Fraction ``[B]`` of pixels with a finite positive depth."""
    return geometry.valid_depth(depth).flatten(1).float().mean(1)


def subgrid(array, K, stride: int):
    """The pixels at the centre of each ``stride x stride`` block, and their intrinsics.

    ``array`` is ``[..., H, W]``; ``stride`` must be odd, so that the kept pixel centres lie at
    ``stride * (x' + 0.5)``: the subgrid is then exactly the image seen by a camera with the
    first two rows of ``K`` divided by ``stride``. Criteria measured on it are means over a
    regular sample of view 1's pixels, each projected exactly into the full-size view 2.
    """
    if stride == 1:
        return array, K
    if stride % 2 == 0:
        raise ValueError(f"the measurement stride must be odd, not {stride}")
    scale = torch.tensor([1.0 / stride, 1.0 / stride, 1.0], dtype=K.dtype, device=K.device)
    half = stride // 2
    return array[..., half::stride, half::stride], K * scale[:, None]


def flow(depth1, K1, R12, t12, K2=None) -> torch.Tensor:
    """Optical flow of view 1's pixels into view 2, shared by visibility and photo-consistency."""
    return geometry.depth_to_flow(depth1, K1, R12, t12, K2)


def visibility(depth1, K1, R12, t12, size2, K2=None, flow=None) -> torch.Tensor:
    """Fraction ``[B]`` of view-1 pixels with valid depth that are visible in view 2.

    ``size2`` is ``(H2, W2)``; ``K2`` defaults to ``K1``; ``flow``: :func:`flow`, if known.
    """
    return geometry.visible_fraction(depth1, K1, R12, t12, size2, K2, flow=flow)


def photo_consistency(image1, image2, depth1, K1, R12, t12, gain_correction=False, K2=None,
                      flow=None) -> torch.Tensor:
    """Photo-consistency error ``[B]`` as defined in the module docstring (NaN: none visible)."""
    return geometry.photo_consistency_error(image1, image2, depth1, K1, R12, t12, K2,
                                            gain_correction=gain_correction, flow=flow)


def pose_correction(reference, image2, R12, t12, depth2=None) -> torch.Tensor:
    """Photometric pose check ``[B]``, degrees: the rotation by which a few Gauss-Newton steps
    of direct alignment of image 2 to the reference view correct the stored relative pose
    (:mod:`demon_data.pairs.alignment`; NaN where nothing could be aligned).

    ``reference``: :class:`~demon_data.pairs.alignment.Reference` of view 1; ``image2``
    ``[B, H, W]`` grey on [0, 1]; ``depth2`` ``[B, H, W]`` leaves out view-1 points hidden in
    view 2.
    """
    from demon_data.pairs import alignment

    return alignment.photometric_correction(reference, image2, R12, t12, depth2)["rotation_deg"]


def depth_consistency_two_way(views1, views2, R12, t12, ratio=0.9) -> dict[str, torch.Tensor]:
    """The released code's depth check in both directions.

    ``views1``, ``views2``: ``(measured depth, its K, full depth, its K)`` of each view (the
    measured one may be a :func:`subgrid`). Returns, per direction (``12``: view 1 against
    view 2, ``21`` back), ``depth_finite``: the fraction of the measured pixels with a finite
    depth ratio, and ``depth_consistent``: the fraction of those finite ratios that lie in
    ``(ratio, 1 / ratio)``. These are the two fractions ``check_depth_consistency`` compares
    in the released code at its latest revision (finite / all pixels >= 0.4 in its SUN3D
    script, consistent / finite >= 0.7); an older revision divided the consistent count by
    all pixels.
    """
    R21, t21 = geometry.inverse_motion(R12, t12)
    scores = {}
    for tag, (a, b, r, t) in {"12": (views1, views2, R12, t12), "21": (views2, views1, R21, t21)}.items():
        consistent_of_finite, finite = geometry.depth_consistency(a[0], b[2], a[1], r, t, b[3], ratio)
        scores[f"depth_finite_{tag}"] = finite
        scores[f"depth_consistent_{tag}"] = consistent_of_finite
    return scores


def laplacian_sharpness(image: np.ndarray) -> float:
    """Variance of the Laplacian of the grey image (higher is sharper), as the released code.

    ``image`` is ``H x W x 3`` uint8 RGB; grey by ITU-R 601 luma, 4-neighbour Laplacian with
    reflected borders.
    """
    from scipy.ndimage import laplace

    grey = image.astype(np.float32) @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    return float(np.var(laplace(grey)))


def sharp_frames(sharpness: np.ndarray, window: int = 30) -> np.ndarray:
    """Indices of frames whose sharpness is the maximum within a window of ``window`` frames.

    Non-maximum suppression over a centred window (frames beyond the ends count as 0);
    unusable frames should carry sharpness ``-inf`` so that they are never picked.
    """
    from scipy.ndimage import maximum_filter1d

    values = np.asarray(sharpness, dtype=np.float64)
    peak = maximum_filter1d(values, size=window, mode="constant", cval=0.0)
    return np.flatnonzero((values == peak) & np.isfinite(values))


def baseline_bin(distance: float, bins=RELEASED_BASELINE_BINS) -> int | None:
    """Index of the half-open bin ``[lo, hi)`` holding ``distance``, or None."""
    for index, (lo, hi) in enumerate(bins):
        if lo <= distance < hi:
            return index
    return None
