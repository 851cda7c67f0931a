"""Ground truth for the losses, derived on the fly from a batch of shard samples.

Translation is normalised to unit length and depth divided by the same factor (paper
Sec. 4); the network's targets are inverse depth (sky = 0, unknown = NaN), normals,
normalised flow from depth and motion, and angle-axis rotation. Lower resolutions take the
median of the valid pixels of each block (never an average across a depth edge).
"""

from __future__ import annotations

import torch
from torch.nn import functional as F

from demon_data import geometry

LOW = 4  # encoder-decoders work at 1/4 of the input resolution
COARSE = 32  # the flow nets' first prediction, 8 x 6 at 256 x 192


def inverse_depth(depth: torch.Tensor) -> torch.Tensor:
    """1 / z with inf -> 0 (sky) and unknown (0, NaN) -> NaN."""
    known = torch.isfinite(depth) & (depth > 0) | torch.isinf(depth)
    return torch.where(known, 1.0 / depth, torch.full_like(depth, float("nan")))


def median_downsample(x: torch.Tensor, factor: int) -> torch.Tensor:
    """(B,H,W) -> (B,H/f,W/f): the median of the non-NaN values of each f x f block."""
    b, h, w = x.shape
    blocks = x.reshape(b, h // factor, factor, w // factor, factor).permute(0, 1, 3, 2, 4)
    return blocks.reshape(b, h // factor, w // factor, factor * factor).nanmedian(-1).values


def mean_normals_downsample(normals: torch.Tensor, factor: int) -> torch.Tensor:
    """Average the defined unit normals of each block and renormalise (NaN where none)."""
    defined = (normals.norm(dim=1, keepdim=True) > 0.5).to(normals.dtype)
    total = F.avg_pool2d(normals * defined, factor)
    count = F.avg_pool2d(defined, factor)
    unit = F.normalize(total, dim=1)
    return torch.where(count > 0, unit, torch.full_like(unit, float("nan")))


def depth_from_inverse(inv: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`inverse_depth`: 0 -> inf (sky), NaN -> 0 (unknown)."""
    return torch.where(torch.isfinite(inv), 1.0 / inv, torch.zeros_like(inv))


def normals_from_inverse_depth(inv: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """Unit normals (B,3,h,w) via the shared depth_to_normals; NaN where undefined."""
    n = geometry.depth_to_normals(depth_from_inverse(inv), K)
    undefined = n.norm(dim=1, keepdim=True) < 0.5
    return torch.where(undefined, torch.full_like(n, float("nan")), n)


def flow_from_inverse_depth(inv: torch.Tensor, K: torch.Tensor, R: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Normalised flow (B,2,h,w); NaN where depth is unknown or the point is behind camera 2."""
    return geometry.normalize_flow(geometry.depth_to_flow(depth_from_inverse(inv), K, R, t))


def make_targets(batch: dict) -> dict:
    """Targets for a batch with ``depth1`` (B,H,W), ``K`` (B,3,3, pixels), ``R`` (B,3,3),
    ``t`` (B,3) and optionally ``normals1`` (B,3,H,W).

    Returns a dict: ``rotation``, ``translation`` (unit), ``scale`` (|t12|), and per level
    ``full`` / ``low`` / ``coarse`` dicts with ``inv_depth``, ``K``; ``low`` also has
    ``normals`` and ``flow``; ``coarse`` has ``flow``. ``low["flow5"]`` is the coarse flow,
    so the flow losses find both resolutions in one dict.
    """
    depth, K, R, t = batch["depth1"].float(), batch["K"].float(), batch["R"].float(), batch["t"].float()
    h, w = depth.shape[-2:]
    scale = t.norm(dim=-1).clamp_min(1e-12)
    t_unit = t / scale[:, None]
    inv_full = inverse_depth(depth) * scale[:, None, None]
    Kn = geometry.normalize_intrinsics(K, w, h)
    levels = {}
    for name, f in (("full", 1), ("low", LOW), ("coarse", COARSE)):
        inv = inv_full if f == 1 else median_downsample(inv_full, f)
        levels[name] = {"inv_depth": inv, "K": geometry.denormalize_intrinsics(Kn, w // f, h // f)}
    low = levels["low"]
    if batch.get("normals1") is not None:
        low["normals"] = mean_normals_downsample(batch["normals1"].float(), LOW)
    else:
        low["normals"] = normals_from_inverse_depth(low["inv_depth"], low["K"])
    for name in ("low", "coarse"):
        lv = levels[name]
        lv["flow"] = flow_from_inverse_depth(lv["inv_depth"], lv["K"], R, t_unit)
    low["flow5"] = levels["coarse"]["flow"]
    return {
        **levels,
        "rotation": geometry.matrix_to_angle_axis(R),
        "translation": t_unit,
        "scale": scale,
        "K_normalized": Kn,
    }
