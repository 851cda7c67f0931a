"""Photometric pose check: how far a few Gauss-Newton steps of direct alignment move a pair's pose.

A correct stored pose is (close to) a minimum of the photometric error between image 1 and
image 2 warped through depth 1: aligning the images over the relative motion barely moves
it. A wrong pose is pulled back towards the right one. The size of that pull is measured in
a physical unit, degrees, that does not depend on how textured, blurred or noisy the images
are, unlike the value of the error itself (on real video the error of correct pairs grows
with motion blur, rolling shutter and depth noise more than a pose error of a few degrees
adds to it).

Method (batched over the candidates of one reference view): grey images are area-averaged
by odd factors (coarse to fine, 9 then 3 at 640 x 480: each averaged pixel is centred on the
full image's pixel ``s // 2`` of its block, so depth 1 is sampled there exactly); the
view-1 points of each level (depth 1 back-projected, the strongest image gradients) are
moved by a correction ``X2 = exp(w) (R12 X1 + t12) + v`` whose parameters Levenberg-Marquardt
steps estimate from the residual ``a I2(p2) + b - I1(p1)``: the rotation ``w`` alone (the
default, translation held) or ``(w, v)``. The gain and offset ``(a, b)`` are refitted at
every step (auto-exposure), residuals are weighted by Huber's function with a scale from
their median absolute deviation (occlusions, moving objects, specularities), and view-1
points that depth 2 shows to be hidden in view 2 are left out when depth 2 is given.

The correction is reported as its rotation angle (the score of the ``paper`` preset) and as
the mean image displacement it causes, converted to degrees at the focal length
(``displacement_deg``), which counts a rotation and the translation that mimics it alike
when all six parameters are aligned. ``bench/studies/pose.py`` compares them.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from demon_data import geometry

DEGREES = 180.0 / math.pi
#: Gauss-Newton steps on the coarse and the fine level.
STEPS = (6, 3)
#: Width of the finest level's image, pixels: 640 x 480 frames are aligned at 213 x 160.
FINEST_WIDTH = 213
#: Most points aligned per level (those with the strongest image gradient).
MAX_POINTS = 2000
#: Huber's constant in units of the residuals' robust standard deviation.
HUBER = 1.345
#: Levenberg-Marquardt damping, relative to the diagonal of the normal equations.
DAMPING = 1e-3
#: Depth ratio beyond which a view-1 point counts as hidden behind view 2's surface.
OCCLUSION_RATIO = 1.1
GREY = (0.299, 0.587, 0.114)


def levels_for(width: int) -> tuple[int, int]:
    """Odd averaging factors ``(coarse, fine)`` for images ``width`` pixels wide: the finest level
    about :data:`FINEST_WIDTH` wide, the coarse one three times coarser ((9, 3) at 640)."""
    fine = max(1, 2 * round((width / FINEST_WIDTH - 1) / 2) + 1)
    return 3 * fine, fine


def grey(images: torch.Tensor) -> torch.Tensor:
    """``[B, 3, H, W]`` RGB on [0, 1] -> ``[B, H, W]`` luma (ITU-R 601)."""
    weights = torch.tensor(GREY, dtype=images.dtype, device=images.device)
    return torch.einsum("bchw,c->bhw", images, weights)


def _with_gradients(image: torch.Tensor) -> torch.Tensor:
    """``[B, h, w]`` -> ``[B, 3, h, w]``: the image and its central-difference x, y gradients."""
    padded = F.pad(image[:, None], (1, 1, 1, 1), mode="replicate")[:, 0]
    gx = 0.5 * (padded[:, 1:-1, 2:] - padded[:, 1:-1, :-2])
    gy = 0.5 * (padded[:, 2:, 1:-1] - padded[:, :-2, 1:-1])
    return torch.stack([image, gx, gy], 1)


def _pyramid(image: torch.Tensor, levels) -> dict[int, torch.Tensor]:
    """Area averages ``{factor: [B, h, w]}`` of ``image [B, H, W]``, each level from the finer one
    where the factors divide (9 from 3: the same blocks as averaging 9 x 9 at once)."""
    out, previous, current = {}, 1, image
    for factor in sorted(levels):
        if factor % previous == 0:
            current = F.avg_pool2d(current[:, None], factor // previous)[:, 0] if factor > previous else current
        else:
            current = F.avg_pool2d(image[:, None], factor)[:, 0]
        out[factor], previous = current, factor
    return out


def _sample(stack: torch.Tensor, pixels: torch.Tensor) -> torch.Tensor:
    """Bilinear samples ``[B, C, N]`` of ``stack [B, C, h, w]`` at continuous pixels ``[B, N, 2]``."""
    height, width = stack.shape[-2:]
    scale = torch.tensor([2.0 / width, 2.0 / height], dtype=pixels.dtype, device=pixels.device)
    grid = torch.nan_to_num(pixels * scale - 1, nan=-4.0, posinf=-4.0, neginf=-4.0)
    return F.grid_sample(stack, grid[:, None].to(stack.dtype), mode="bilinear",
                         padding_mode="zeros", align_corners=False)[:, :, 0]


class Reference:
    """View 1 prepared once for all its candidates: per level, the points it is aligned on.

    ``image1 [H, W]`` grey on [0, 1], ``depth1 [H, W]``, ``K [3, 3]``; ``levels``: averaging
    factors coarse to fine (default :func:`levels_for` the width). At each level the
    points are the averaged pixels with valid depth (depth 1 at the block's centre pixel),
    the ``max_points`` with the largest image gradient where there are more: flat regions
    carry no information about the pose, and fewer points make a step cheap.
    """

    def __init__(self, image1: torch.Tensor, depth1: torch.Tensor, K: torch.Tensor,
                 levels=None, max_points: int = MAX_POINTS):
        levels = levels_for(image1.shape[-1]) if levels is None else levels
        self.levels, self.K = tuple(levels), K
        self.points, self.intensity, self.K_level = {}, {}, {}
        for factor, pooled in _pyramid(image1[None], levels).items():
            pooled = pooled[0]
            h, w = pooled.shape
            depth = depth1[factor // 2::factor, factor // 2::factor][:h, :w]
            scale = torch.tensor([1.0 / factor, 1.0 / factor, 1.0], dtype=K.dtype, device=K.device)
            K_level = K * scale[:, None]
            gradient = _with_gradients(pooled[None])[0, 1:].norm(dim=0)
            valid = geometry.valid_depth(depth).flatten()
            strength = torch.where(valid, gradient.flatten(), torch.full_like(valid, -1.0, dtype=gradient.dtype))
            chosen = torch.nonzero(valid)[:, 0]
            if len(chosen) > max_points:
                chosen = strength.topk(max_points).indices
            points = geometry.backproject(depth[None], K_level[None])[0].reshape(-1, 3)
            self.points[factor] = points[chosen]
            self.intensity[factor] = pooled.flatten()[chosen]
            self.K_level[factor] = K_level


def _project(points, K):
    """Pixels ``[B, N, 2]``, depth ``[B, N]`` and a division-safe depth of points ``[B, N, 3]``."""
    z = points[..., 2]
    safe = torch.where(z > 1e-6, z, torch.ones_like(z))
    pixels = torch.stack([K[0, 0] * points[..., 0] / safe + K[0, 2],
                          K[1, 1] * points[..., 1] / safe + K[1, 2]], -1)
    return pixels, z, safe


def _hidden(points2, depth2, K):
    """View-1 points that lie more than :data:`OCCLUSION_RATIO` behind view 2's measured surface."""
    pixels, z, _ = _project(points2, K)
    height, width = depth2.shape[-2:]
    column = pixels[..., 0].nan_to_num(0).floor().long().clamp(0, width - 1)
    row = pixels[..., 1].nan_to_num(0).floor().long().clamp(0, height - 1)
    surface = depth2.flatten(1).gather(1, row * width + column)
    return geometry.valid_depth(surface) & (z > OCCLUSION_RATIO * surface)


def _robust_weights(residual, usable):
    """Huber weights ``[B, N]`` and the robust residual scale ``[B]`` (from the median absolute
    residual) per candidate."""
    magnitude = residual.abs()
    masked = torch.where(usable, magnitude, torch.full_like(residual, float("nan")))
    sigma = 1.4826 * masked.nanmedian(1).values.nan_to_num(1.0).clamp_min(1e-4)
    bound = HUBER * sigma[:, None]
    weight = torch.where(magnitude <= bound, torch.ones_like(residual), bound / magnitude.clamp_min(1e-12))
    return weight * usable, sigma


def _step(reference, factor, stack2, R, t, depth2, degrees_of_freedom):
    """One damped Gauss-Newton step; returns the update ``(w, v)`` ``[B, 6]``, the points used, the
    normal equations' matrix ``[B, d, d]`` (undamped) and the residuals' robust scale ``[B]``."""
    K = reference.K_level[factor]
    points2 = reference.points[factor] @ R.transpose(-1, -2) + t[:, None, :]
    pixels, z, safe = _project(points2, K)
    h, w = stack2.shape[-2:]
    usable = (z > 1e-6) & geometry.inside_image(pixels, h, w, margin=1.0)
    if depth2 is not None:
        usable &= ~_hidden(points2, depth2, reference.K)
    samples = _sample(stack2, pixels)
    value, gx, gy = samples[:, 0], samples[:, 1], samples[:, 2]
    intensity = reference.intensity[factor][None]
    # Gain and offset of image 2 against image 1 on the usable points, by least squares.
    weight = usable.to(value.dtype)
    n = weight.sum(1).clamp_min(1)
    mean2, mean1 = (weight * value).sum(1) / n, (weight * intensity).sum(1) / n
    centred2 = value - mean2[:, None]
    var2 = (weight * centred2 ** 2).sum(1) / n
    cov = (weight * centred2 * (intensity - mean1[:, None])).sum(1) / n
    gain = torch.where(var2 > 1e-8, cov / var2.clamp_min(1e-8), torch.ones_like(var2))
    residual = gain[:, None] * centred2 + mean1[:, None] - intensity
    weight, sigma = _robust_weights(residual, usable)
    x, y = points2[..., 0], points2[..., 1]
    inverse_z = 1.0 / safe
    gu, gv = gain[:, None] * gx * K[0, 0] * inverse_z, gain[:, None] * gy * K[1, 1] * inverse_z
    # d residual / d X2 (chain rule through the projection); d X2 / d(w, v) = [-[X2]x | I].
    d_point = torch.stack([gu, gv, -(gu * x + gv * y) * inverse_z], -1)
    jacobian = torch.linalg.cross(points2, d_point, dim=-1)  # (X2 x g) . w == g . (w x X2)
    if degrees_of_freedom == 6:
        jacobian = torch.cat([jacobian, d_point], -1)
    weighted = jacobian * weight[..., None]
    hessian = (weighted.transpose(1, 2) @ jacobian).double()
    gradient = (weighted * residual[..., None]).sum(1).double()
    damping = DAMPING * torch.diag_embed(hessian.diagonal(dim1=1, dim2=2)) + 1e-9 * torch.eye(
        degrees_of_freedom, dtype=hessian.dtype, device=hessian.device)
    update = -torch.linalg.solve(hessian + damping, gradient[..., None])[..., 0]
    update = torch.where(usable.sum(1, keepdim=True) >= 6 * degrees_of_freedom, update, torch.zeros_like(update))
    if degrees_of_freedom < 6:
        update = torch.cat([update, update.new_zeros(len(update), 6 - degrees_of_freedom)], -1)
    return update.to(R.dtype), usable, hessian, sigma.double()


def rotation_uncertainty_deg(hessian, sigma) -> tuple[torch.Tensor, torch.Tensor]:
    """How well the normal equations ``hessian [B, d, d]`` (rotation first) with residual scale
    ``sigma [B]`` determine the rotation: the standard deviation, degrees, of the rotation
    estimate along its worst-determined direction (``sigma * sqrt`` of the largest eigenvalue of
    the rotation block of the inverse), and the condition number of that block (NaN: singular)."""
    eye = 1e-12 * torch.eye(hessian.shape[-1], dtype=hessian.dtype, device=hessian.device)
    covariance = torch.linalg.inv(hessian + eye)[:, :3, :3]
    spread = torch.linalg.eigvalsh(0.5 * (covariance + covariance.transpose(1, 2)))
    worst = spread[:, -1].clamp_min(0).sqrt() * sigma * DEGREES
    eigen = torch.linalg.eigvalsh(hessian[:, :3, :3])
    condition = eigen[:, -1] / eigen[:, 0]
    singular = ~(eigen[:, 0] > 0)
    nan = torch.full_like(worst, float("nan"))
    return torch.where(singular, nan, worst), torch.where(singular, nan, condition)


def point_spread(pixels, used, size, cells: int = 4) -> torch.Tensor:
    """Share ``[B]`` of the cells of a ``cells x cells`` grid over an image of ``size`` ``(h, w)``
    that hold at least one used point (``pixels [B, N, 2]``, ``used [B, N]``): points all in one
    corner determine the rotation about the optical axis badly, however many they are."""
    h, w = size
    column = (pixels[..., 0] / w * cells).floor().clamp(0, cells - 1).long()
    row = (pixels[..., 1] / h * cells).floor().clamp(0, cells - 1).long()
    index = torch.where(used, row * cells + column, torch.full_like(row, cells * cells))
    occupied = torch.zeros(len(index), cells * cells + 1, dtype=torch.bool, device=index.device)
    occupied.scatter_(1, index, True)
    return occupied[:, :-1].float().mean(1)


def photometric_correction(reference: Reference, image2, R12, t12, depth2=None, steps=STEPS,
                           degrees_of_freedom: int = 3) -> dict[str, torch.Tensor]:
    """Align candidates' images 2 to the reference over the relative motion; how far it moved.

    ``image2``: ``[B, H, W]`` grey on [0, 1] at the reference's size; ``depth2`` (optional,
    for the occlusion test) ``[B, H, W]``; the stored motions ``R12 [B, 3, 3]``, ``t12 [B, 3]``.
    ``degrees_of_freedom``: 3 aligns the rotation with the translation held (the default:
    over the short baselines of video pairs a translation correction mimics a rotation, and
    6 parameters are poorly determined), 6 aligns both. Returns per candidate:
    ``rotation_deg`` (angle of the rotation correction), ``displacement_deg`` (mean image
    displacement of the finest level's points caused by the correction, as an angle at the
    focal length), ``translation`` (length of the translation correction, the source's unit),
    ``points`` (fraction of the finest level's points used), and how well the last step's
    normal equations determine the rotation: ``rotation_sd_deg`` and ``condition``
    (:func:`rotation_uncertainty_deg`) and ``spread`` (:func:`point_spread` of the points used).
    """
    if degrees_of_freedom not in (3, 6):
        raise ValueError(f"degrees_of_freedom must be 3 or 6, not {degrees_of_freedom}")
    dtype = reference.intensity[reference.levels[-1]].dtype
    R12, t12 = R12.to(dtype), t12.to(dtype)
    R, t = R12, t12
    pyramid = _pyramid(image2.to(dtype), reference.levels)
    used = None
    for factor, count in zip(reference.levels, steps):
        stack2 = _with_gradients(pyramid[factor])
        for _ in range(count):
            update, used, hessian, sigma = _step(reference, factor, stack2, R, t, depth2, degrees_of_freedom)
            delta = geometry.angle_axis_to_matrix(update[:, :3])
            R, t = delta @ R, (delta @ t[..., None])[..., 0] + update[:, 3:]
    correction = R @ R12.transpose(-1, -2)
    finest = reference.levels[-1]
    points, K = reference.points[finest], reference.K_level[finest]
    before = _project(points @ R12.transpose(-1, -2) + t12[:, None, :], K)[0]
    after = _project(points @ R.transpose(-1, -2) + t[:, None, :], K)[0]
    moved = torch.where(used, (after - before).norm(dim=-1), torch.zeros_like(used, dtype=dtype))
    count = used.sum(1)
    displacement = moved.sum(1) / count.clamp_min(1)
    nan = torch.full_like(displacement, float("nan"))
    focal = 0.5 * (K[0, 0] + K[1, 1])
    sd, condition = rotation_uncertainty_deg(hessian, sigma)
    shape = pyramid[finest].shape[-2:]
    return {
        "rotation_sd_deg": torch.where(count == 0, nan, sd.to(dtype)),
        "condition": torch.where(count == 0, nan, condition.to(dtype)),
        "spread": point_spread(before, used, shape),
        "rotation_deg": torch.where(count == 0, nan, geometry.rotation_angle(correction) * DEGREES),
        "displacement_deg": torch.where(count == 0, nan, torch.atan(displacement / focal) * DEGREES),
        "translation": (t - (correction @ t12[..., None])[..., 0]).norm(dim=-1),
        "points": used.to(dtype).mean(1),
    }
