"""Surface normals from depth (docs/conventions.md)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .camera import backproject, valid_depth


def depth_to_normals(depth, k):
    """Unit normals ``[B, 3, H, W]`` in camera coordinates, pointing towards the camera.

    From the cross product of central differences of the back-projected points; zero where a
    pixel or one of its four neighbours has no finite depth, and on the image border.
    """
    points = backproject(depth, k).permute(0, 3, 1, 2)
    points = torch.where(valid_depth(depth)[:, None], points, torch.full_like(points, float("nan")))
    padded = F.pad(points, (1, 1, 1, 1), value=float("nan"))
    d_x = padded[..., 1:-1, 2:] - padded[..., 1:-1, :-2]
    d_y = padded[..., 2:, 1:-1] - padded[..., :-2, 1:-1]
    normals = torch.linalg.cross(d_x, d_y, dim=1)
    facing_away = (normals * points).sum(1, keepdim=True) > 0
    normals = torch.where(facing_away, -normals, normals)
    normals = normals / normals.norm(dim=1, keepdim=True)
    return torch.nan_to_num(normals, nan=0.0, posinf=0.0, neginf=0.0)
