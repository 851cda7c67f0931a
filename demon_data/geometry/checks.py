"""Geometric checks on a pair of views: visibility, photo- and depth-consistency, angles.

These are the measurements behind the pair filters (docs/conventions.md, Pair measures) and the
dataset statistics. Inputs are batched: depth ``[B, H, W]``, images ``[B, C, H, W]`` in
``[0, 1]``, ``K [B, 3, 3]``, and the motion ``R12 [B, 3, 3]``, ``t12 [B, 3]`` from view 1 to 2.
"""

from __future__ import annotations

import math

import torch

from .camera import backproject, inside_image, pixel_grid, project, transform_points, valid_depth
from .flow import depth_to_flow, warp
from .poses import camera_center


#: Relative depth tolerance of the occlusion test: a view-1 point is hidden in view 2 when view 2
#: sees a surface nearer than ``(1 - OCCLUSION_TOLERANCE)`` times the point's own depth there.
#: Rendered and ray-cast depth is exact to far better than this; the margin absorbs float32
#: storage and the depth change across a pixel on steep surfaces (see :func:`unoccluded`).
OCCLUSION_TOLERANCE = 0.02


def unoccluded(depth1, depth2, k1, r12, t12, k2=None, tolerance=OCCLUSION_TOLERANCE):
    """View-1 pixels ``[B, H, W]`` whose 3-D point is not hidden behind nearer geometry in view 2.

    The point's depth ``z2`` in view 2 is compared with view 2's depth at the four pixel centres
    around its projection: it is hidden only when all four are nearer than
    ``(1 - tolerance) * z2``. On a plane the depth between pixel centres lies between the
    four corner depths, so surfaces seen at grazing angles are not mistaken for occluders,
    and an occluding edge is resolved to one pixel. Unknown depth 2 (``0``) never occludes;
    points that do not project into image 2 count as unoccluded (other tests decide those).
    """
    k2 = k1 if k2 is None else k2
    height2, width2 = depth2.shape[-2:]
    pixels2, z2 = project(transform_points(backproject(depth1, k1), r12, t12), k2)
    corner = (pixels2 - 0.5).nan_to_num(0.0, posinf=0.0, neginf=0.0).floor().long()
    batch = torch.arange(depth1.shape[0], device=depth1.device)[:, None, None]
    seen = torch.where(depth2 > 0, depth2, torch.full_like(depth2, math.inf))
    farthest = torch.full_like(z2, -math.inf)
    for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
        column = (corner[..., 0] + dx).clamp(0, width2 - 1)
        row = (corner[..., 1] + dy).clamp(0, height2 - 1)
        farthest = torch.maximum(farthest, seen[batch, row, column].to(z2.dtype))
    return ~(farthest < (1 - tolerance) * z2)


def visibility_mask(depth1, k1, r12, t12, size2, k2=None, margin=0.0, flow=None, depth2=None,
                    tolerance=OCCLUSION_TOLERANCE):
    """View-1 pixels with valid depth whose point lies in front of camera 2 and inside image 2,
    and, when view 2's depth ``depth2`` is given, is not occluded there (:func:`unoccluded`).

    ``size2`` is ``(H2, W2)``; ``margin`` (pixels) shrinks image 2, e.g. 0.5 so that bilinear
    sampling touches only pixels inside it. ``flow``, when given, must be
    ``depth_to_flow(depth1, k1, r12, t12, k2)``: callers that already have it save its cost.
    """
    height2, width2 = size2
    flow = depth_to_flow(depth1, k1, r12, t12, k2) if flow is None else flow
    pixels2 = pixel_grid(*depth1.shape[-2:], flow.dtype, flow.device) + flow.permute(0, 2, 3, 1)
    mask = valid_depth(depth1) & inside_image(pixels2, height2, width2, margin)
    if depth2 is not None:
        mask &= unoccluded(depth1, depth2, k1, r12, t12, k2, tolerance)
    return mask


def visible_fraction(depth1, k1, r12, t12, size2, k2=None, flow=None, depth2=None, tolerance=OCCLUSION_TOLERANCE):
    """Fraction ``[B]`` of view-1 pixels with valid depth that are visible in view 2
    (occlusion tested where ``depth2`` is given)."""
    visible = visibility_mask(depth1, k1, r12, t12, size2, k2, flow=flow, depth2=depth2, tolerance=tolerance)
    return visible.flatten(1).sum(1).to(depth1.dtype) / valid_depth(depth1).flatten(1).sum(1).clamp_min(1)


def photo_consistency_error(image1, image2, depth1, k1, r12, t12, k2=None, gain_correction=False, flow=None,
                            depth2=None):
    """Mean absolute difference ``[B]`` between image 1 and image 2 warped into view 1.

    Averaged over channels and over the pixels visible in both views (NaN where there are
    none; occluded ones left out too where ``depth2`` is given). With ``gain_correction`` the warped image is first scaled by the least-squares
    gain per pair, which absorbs a global exposure change between the frames. ``flow`` as in
    :func:`visibility_mask`.
    """
    flow = depth_to_flow(depth1, k1, r12, t12, k2) if flow is None else flow
    warped = warp(image2, flow)
    visible = visibility_mask(depth1, k1, r12, t12, image2.shape[-2:], k2, margin=0.5, flow=flow, depth2=depth2)[:, None]
    weight = visible.to(image1.dtype).expand_as(image1)
    if gain_correction:
        gain = (image1 * warped * weight).flatten(1).sum(1) / (warped * warped * weight).flatten(1).sum(1)
        warped = warped * torch.nan_to_num(gain, nan=1.0)[:, None, None, None]
    difference = ((image1 - warped).abs() * weight).flatten(1).sum(1)
    return difference / weight.flatten(1).sum(1)


def depth_consistency(depth1, depth2, k1, r12, t12, k2=None, ratio=0.9):
    """One direction of the released code's depth check, view 1 against view 2.

    Each view-1 point is projected into view 2 and rounded to the nearest pixel; the ratio of
    its projected z to view 2's depth there is "finite" where both exist, and "consistent"
    where it lies in ``(ratio, 1 / ratio)``. Returns ``(consistent / finite, finite / all)``.
    """
    k2 = k1 if k2 is None else k2
    height2, width2 = depth2.shape[-2:]
    points2 = transform_points(backproject(depth1, k1), r12, t12)
    pixels2, z2 = project(points2, k2)
    ok = valid_depth(depth1) & (z2 > 0) & inside_image(pixels2, height2, width2)
    column = pixels2[..., 0].nan_to_num(0).floor().long().clamp(0, width2 - 1)
    row = pixels2[..., 1].nan_to_num(0).floor().long().clamp(0, height2 - 1)
    batch = torch.arange(depth1.shape[0], device=depth1.device)[:, None, None].expand_as(row)
    other = depth2[batch, row, column]
    finite = ok & valid_depth(other)
    quotient = z2 / other
    consistent = finite & (quotient > ratio) & (quotient < 1 / ratio)
    finite_count = finite.flatten(1).sum(1).to(depth1.dtype)
    consistent_fraction = consistent.flatten(1).sum(1).to(depth1.dtype) / finite_count.clamp_min(1)
    return consistent_fraction, finite_count / finite[0].numel()


def triangulation_angles(depth1, k1, r12, t12):
    """Per-pixel angle ``[B, H, W]`` (radians) between the rays from both centres to the point.

    NaN where view 1 has no finite depth.
    """
    points = backproject(depth1, k1)
    centre2 = camera_center(r12, t12)[:, None, None, :]
    to_first = points
    to_second = points - centre2
    cosine = (to_first * to_second).sum(-1) / (to_first.norm(dim=-1) * to_second.norm(dim=-1))
    angles = torch.acos(cosine.clamp(-1, 1))
    return torch.where(valid_depth(depth1), angles, torch.full_like(angles, float("nan")))


def median_triangulation_angle(depth1, k1, r12, t12):
    """The pair's triangulation angle ``[B]`` (radians): median over pixels with finite depth."""
    return triangulation_angles(depth1, k1, r12, t12).flatten(1).nanmedian(1).values


def optical_axis_angle(r12):
    """Angle ``[B]`` (radians) between the two cameras' optical axes."""
    axis_in_second = r12[..., :, 2]  # view 1's +z expressed in view 2
    return torch.acos(axis_in_second[..., 2].clamp(-1, 1))


def baseline(t12):
    """Distance ``[B]`` between the camera centres, ``|t12|``, in the source's unit."""
    return t12.norm(dim=-1)
