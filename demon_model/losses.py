"""DeMoN's losses (paper Sec. 5.1) with the weights of supplementary B.

Ground truth marks pixels without a target as NaN; every point-wise loss sums the
per-pixel error over the pixels with a target and divides by the pixel count of the map
(supplementary B: "we normalize all point-wise losses with the number of pixels").
"L2" is the per-pixel Euclidean norm, not squared.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch

SIG_SPACINGS = (1, 2, 4, 8, 16)
SIG_EPS = 1e-3
_NORM_EPS = 1e-20  # keeps the gradient of the norm finite at zero error


@dataclass(frozen=True)
class LossWeights:
    """Supplementary B. ``refine_*`` reuse the depth weights (the paper names none)."""

    flow: float = 1000.0
    flow_confidence: float = 1000.0
    depth: float = 300.0
    normals: float = 100.0
    flow_gradient: float = 1000.0
    depth_gradient: float = 1500.0
    translation: float = 15.0
    rotation: float = 160.0

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def _norm(diff: torch.Tensor) -> torch.Tensor:
    """Per-pixel Euclidean norm over dim 1, exactly 0 where ``diff`` is 0."""
    return torch.sqrt((diff * diff).sum(1) + _NORM_EPS) - _NORM_EPS**0.5


def pointwise_l2(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Mean over pixels of ||pred - gt||_2 over channels; pixels where gt is NaN count 0.

    pred, gt: (B,C,H,W), or (B,H,W) for one channel (then this is the L1 loss).
    """
    if pred.dim() == 3:
        pred, gt = pred[:, None], gt[:, None]
    pred, gt = pred.float(), gt.float()
    valid = torch.isfinite(gt).all(1)
    diff = torch.where(torch.isfinite(gt), pred - gt, torch.zeros_like(pred))
    return torch.where(valid, _norm(diff), torch.zeros_like(valid, dtype=pred.dtype)).mean()


def scale_invariant_gradient(f: torch.Tensor, h: int, eps: float = SIG_EPS) -> torch.Tensor:
    """g_h[f] of the paper (Eq. 4) for each channel: (B,C,2,H,W), x then y component.

    Entries whose neighbour at distance h lies outside the image are 0; entries touching
    a NaN (no ground truth) are NaN.
    """
    if f.dim() == 3:
        f = f[:, None]
    gx = torch.zeros_like(f)
    gy = torch.zeros_like(f)
    a, b = f[..., :, h:], f[..., :, :-h]
    gx[..., :, :-h] = (a - b) / (a.abs() + b.abs() + eps)
    a, b = f[..., h:, :], f[..., :-h, :]
    gy[..., :-h, :] = (a - b) / (a.abs() + b.abs() + eps)
    return torch.stack([gx, gy], 2)


def gradient_loss(pred: torch.Tensor, gt: torch.Tensor, spacings=SIG_SPACINGS) -> torch.Tensor:
    """Scale-invariant gradient loss (Eq. 5), summed over spacings and channels."""
    if pred.dim() == 3:
        pred, gt = pred[:, None], gt[:, None]
    pred, gt = pred.float(), gt.float()
    total = pred.new_zeros(())
    for h in spacings:
        gp, gg = scale_invariant_gradient(pred, h), scale_invariant_gradient(gt, h)
        for c in range(pred.shape[1]):
            total = total + pointwise_l2(gp[:, c], gg[:, c])
    return total


def confidence_target(flow_pred: torch.Tensor, flow_gt: torch.Tensor) -> torch.Tensor:
    """c_hat = exp(-|w - w_gt|) per flow component (paper Eq. 3), NaN without ground truth."""
    return torch.exp(-(flow_pred.detach().float() - flow_gt.float()).abs())


def confidence_loss(conf: torch.Tensor, flow_pred: torch.Tensor, flow_gt: torch.Tensor) -> torch.Tensor:
    """Sum over the x and y components of the L1 loss on the confidence."""
    target = confidence_target(flow_pred, flow_gt)
    return sum(pointwise_l2(conf[:, c], target[:, c]) for c in range(conf.shape[1]))


def vector_l2(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Batch mean of ||pred - gt||_2 for (B,3) motion vectors."""
    return _norm((pred.float() - gt.float())[..., None, None]).mean()


def flow_losses(out: dict, gt: dict, w: LossWeights, with_gradient: bool) -> dict[str, torch.Tensor]:
    """Losses of a flow encoder-decoder at 1/4 (``flow``) and 1/32 (``flow5``) resolution."""
    losses = {
        "flow": w.flow * pointwise_l2(out["flow"], gt["flow"]),
        "flow5": w.flow * pointwise_l2(out["flow5"], gt["flow5"]),
        "conf": w.flow_confidence * confidence_loss(out["conf"], out["flow"], gt["flow"]),
        "conf5": w.flow_confidence * confidence_loss(out["conf5"], out["flow5"], gt["flow5"]),
    }
    # present before the gradient loss starts too, so logs keep fixed columns
    losses["flow_grad"] = (w.flow_gradient * gradient_loss(out["flow"], gt["flow"]) if with_gradient
                           else out["flow"].new_zeros((), dtype=torch.float32))
    return losses


def depth_motion_losses(out: dict, gt: dict, w: LossWeights) -> dict[str, torch.Tensor]:
    """Losses of a depth-and-motion encoder-decoder; ``out["depth"]`` is s * xi already."""
    return {
        "depth": w.depth * pointwise_l2(out["depth"], gt["inv_depth"]),
        "depth_grad": w.depth_gradient * gradient_loss(out["depth"], gt["inv_depth"]),
        "normals": w.normals * pointwise_l2(out["normals"], gt["normals"]),
        "rotation": w.rotation * vector_l2(out["rotation"], gt["rotation"]),
        "translation": w.translation * vector_l2(out["translation"], gt["translation"]),
    }


def refine_losses(depth_full: torch.Tensor, gt_full: torch.Tensor, w: LossWeights) -> dict[str, torch.Tensor]:
    return {
        "depth": w.depth * pointwise_l2(depth_full, gt_full),
        "depth_grad": w.depth_gradient * gradient_loss(depth_full, gt_full),
    }
