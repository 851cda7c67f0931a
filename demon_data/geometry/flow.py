"""Optical flow from depth and motion, depth from flow and motion, and warping.

Flow is ``[B, 2, H, W]`` in pixels (x then y): pixel ``p1`` of view 1 moves to ``p1 + flow``
in view 2 (docs/conventions.md). Where flow is undefined (no depth measurement, or
the point lies behind camera 2) it is NaN. A pixel at infinite depth (sky) has the flow of
the rotation alone.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .camera import pixel_grid, pixel_rays


def _second_view_homogeneous(depth1, k1, r12, t12):
    """``R12 K1^-1 p1 + t12 / z1``: the view-2 point of each pixel divided by its view-1 depth."""
    height, width = depth1.shape[-2:]
    rays = pixel_rays(k1, height, width)
    inverse_depth = torch.where(depth1 > 0, 1.0 / depth1, torch.full_like(depth1, float("nan")))
    rotated = torch.einsum("bij,bhwj->bhwi", r12, rays)
    return rotated + t12[:, None, None, :] * inverse_depth[..., None]


def depth_to_flow(depth1, k1, r12, t12, k2=None):
    """Optical flow ``[B, 2, H, W]`` in pixels of view 1 given its depth and the motion to view 2."""
    k2 = k1 if k2 is None else k2
    height, width = depth1.shape[-2:]
    q = _second_view_homogeneous(depth1, k1, r12, t12)
    projected = torch.einsum("bij,bhwj->bhwi", k2, q)
    z = projected[..., 2:3]
    pixels2 = torch.where(z > 0, projected[..., :2] / z, torch.full_like(projected[..., :2], float("nan")))
    flow = pixels2 - pixel_grid(height, width, depth1.dtype, depth1.device)
    return flow.permute(0, 3, 1, 2)


def flow_to_inverse_depth(flow, k1, r12, t12, k2=None):
    """Inverse depth ``[B, H, W]`` of view 1 triangulated from flow and a known motion.

    The flow's end point is first projected onto its epipolar line in view 2 (supplementary A),
    then the depth along the view-1 ray that lands there is solved for. Points at infinity
    give 0; points that would lie behind either camera, or a zero baseline, give NaN.
    """
    k2 = k1 if k2 is None else k2
    height, width = flow.shape[-2:]
    rays = pixel_rays(k1, height, width)
    a = torch.einsum("bij,bjk,bhwk->bhwi", k2, r12, rays)  # image of the point at infinity
    b = (k2 @ t12[..., None])[..., 0][:, None, None, :].expand_as(a)  # image of camera 1's centre
    pixels2 = pixel_grid(height, width, flow.dtype, flow.device) + flow.permute(0, 2, 3, 1)
    line = torch.linalg.cross(a, b, dim=-1)
    homogeneous = torch.cat([pixels2, torch.ones_like(pixels2[..., :1])], -1)
    distance = (line * homogeneous).sum(-1, keepdim=True) / (line[..., :2] ** 2).sum(-1, keepdim=True)
    on_line = pixels2 - distance * line[..., :2]
    # (a_z + xi b_z) p = a_xy + xi b_xy, solved for xi in the least-squares sense.
    lhs = b[..., 2:3] * on_line - b[..., :2]
    rhs = a[..., :2] - a[..., 2:3] * on_line
    inverse_depth = (lhs * rhs).sum(-1) / (lhs * lhs).sum(-1)
    # Slightly "beyond infinity" within rounding (a thousandth of a pixel) is infinity.
    rounding = (inverse_depth < 0) & (inverse_depth.abs() * lhs.norm(dim=-1) < 1e-3 * a[..., 2].abs())
    inverse_depth = torch.where(rounding, torch.zeros_like(inverse_depth), inverse_depth)
    in_front = (a[..., 2] + inverse_depth * b[..., 2]) > 0
    ok = in_front & (inverse_depth >= 0)
    return torch.where(ok, inverse_depth, torch.full_like(inverse_depth, float("nan")))


def flow_to_depth(flow, k1, r12, t12, k2=None):
    """Depth ``[B, H, W]`` (inf at infinity, NaN where undefined); see :func:`flow_to_inverse_depth`."""
    return 1.0 / flow_to_inverse_depth(flow, k1, r12, t12, k2)


def warp(image2, flow):
    """Sample ``image2 [B, C, H2, W2]`` at ``p1 + flow``: image 2 seen from view 1.

    Bilinear, zeros outside image 2 and where the flow is NaN.
    """
    height, width = flow.shape[-2:]
    height2, width2 = image2.shape[-2:]
    target = pixel_grid(height, width, flow.dtype, flow.device) + flow.permute(0, 2, 3, 1)
    scale = torch.tensor([2.0 / width2, 2.0 / height2], dtype=flow.dtype, device=flow.device)
    grid = target * scale - 1
    grid = torch.nan_to_num(grid, nan=-4.0, posinf=-4.0, neginf=-4.0)
    return F.grid_sample(image2, grid.to(image2.dtype), mode="bilinear", padding_mode="zeros", align_corners=False)


def normalize_flow(flow):
    """Flow in image-size units (x / W, y / H), the unit of the network and of EPE."""
    height, width = flow.shape[-2:]
    scale = torch.tensor([1.0 / width, 1.0 / height], dtype=flow.dtype, device=flow.device)
    return flow * scale[:, None, None]


def denormalize_flow(flow):
    """Inverse of :func:`normalize_flow`."""
    height, width = flow.shape[-2:]
    scale = torch.tensor([float(width), float(height)], dtype=flow.dtype, device=flow.device)
    return flow * scale[:, None, None]
