"""Pinhole intrinsics, back-projection and projection (docs/conventions.md, Cameras).

Pixel centres lie at ``(x + 0.5, y + 0.5)``: the continuous image spans ``[0, W] x [0, H]``.
Depth maps are ``[B, H, W]`` camera z; points are ``[B, H, W, 3]``; ``K`` is ``[B, 3, 3]``.
"""

from __future__ import annotations

import torch

#: DeMoN's normalised intrinsics (fx / W, fy / H, cx / W, cy / H) from the released code.
DEMON_NORMALIZED_INTRINSICS = (0.89115971, 1.18821287, 0.5, 0.5)


def demon_intrinsics(width: int, height: int, dtype=torch.float64, device=None) -> torch.Tensor:
    """DeMoN's intrinsics ``[3, 3]`` in pixels for a ``width x height`` image."""
    fx, fy, cx, cy = DEMON_NORMALIZED_INTRINSICS
    return denormalize_intrinsics(
        torch.tensor([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], dtype=dtype, device=device), width, height
    )


def _scale_rows(k: torch.Tensor, sx, sy) -> torch.Tensor:
    scale = torch.tensor([sx, sy, 1.0], dtype=k.dtype, device=k.device)
    return k * scale[:, None]


def normalize_intrinsics(k: torch.Tensor, width: int, height: int) -> torch.Tensor:
    """Pixels to image-size units: the first row divided by W, the second by H."""
    return _scale_rows(k, 1.0 / width, 1.0 / height)


def denormalize_intrinsics(k_normalized: torch.Tensor, width: int, height: int) -> torch.Tensor:
    """Inverse of :func:`normalize_intrinsics`."""
    return _scale_rows(k_normalized, float(width), float(height))


def pixel_grid(height: int, width: int, dtype=torch.float64, device=None) -> torch.Tensor:
    """Continuous coordinates ``[H, W, 2]`` (x, y) of every pixel centre."""
    ys = torch.arange(height, dtype=dtype, device=device) + 0.5
    xs = torch.arange(width, dtype=dtype, device=device) + 0.5
    grid_y, grid_x = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([grid_x, grid_y], -1)


def pixel_rays(k: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Rays ``K^-1 [x, y, 1]`` through the pixel centres, ``[B, H, W, 3]`` with ray z = 1."""
    grid = pixel_grid(height, width, k.dtype, k.device)
    homogeneous = torch.cat([grid, torch.ones_like(grid[..., :1])], -1)
    return torch.einsum("bij,hwj->bhwi", torch.linalg.inv(k), homogeneous)


def backproject(depth: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
    """Camera-frame 3-D points ``[B, H, W, 3]`` of every pixel (non-finite where depth is inf)."""
    return pixel_rays(k, depth.shape[-2], depth.shape[-1]) * depth[..., None]


def transform_points(points: torch.Tensor, r: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """``R @ X + t`` for points ``[B, ..., 3]`` and a motion ``R [B, 3, 3]``, ``t [B, 3]``."""
    batch = points.shape[0]
    flat = points.reshape(batch, -1, 3)
    moved = flat @ r.transpose(-1, -2) + t[:, None, :]
    return moved.reshape(points.shape)


def project(points: torch.Tensor, k: torch.Tensor):
    """Pixel coordinates ``[B, ..., 2]`` and depth ``[B, ...]`` of camera-frame points."""
    batch = points.shape[0]
    flat = points.reshape(batch, -1, 3) @ k.transpose(-1, -2)
    z = flat[..., 2]
    pixels = flat[..., :2] / z[..., None]
    return pixels.reshape(*points.shape[:-1], 2), z.reshape(points.shape[:-1])


def inside_image(pixels: torch.Tensor, height: int, width: int, margin: float = 0.0) -> torch.Tensor:
    """True where continuous pixel coordinates lie at least ``margin`` inside the image."""
    x, y = pixels[..., 0], pixels[..., 1]
    return (x >= margin) & (x < width - margin) & (y >= margin) & (y < height - margin)


def valid_depth(depth: torch.Tensor) -> torch.Tensor:
    """Pixels with a finite, positive depth measurement (0 = unknown, inf = sky)."""
    return torch.isfinite(depth) & (depth > 0)
