"""DeMoN's losses (paper Sec. 5.1; the released ``v2/losses.py``).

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
    """Loss weights; the defaults are the released v2 training's (``training/v2/training.py``).

    The paper's text (supplementary B) gives flow 1000, confidence 1000, depth 300,
    normals 100, flow gradient 1000, depth gradient 1500, translation 15, rotation 160 and
    no confidence gradient loss; ``demon_model.recipes`` holds both sets.
    """

    flow: float = 500.0
    flow_gradient: float = 250.0
    confidence: float = 25.0
    confidence_gradient: float = 25.0
    depth: float = 150.0
    depth_gradient: float = 375.0
    normals: float = 25.0
    rotation: float = 160.0
    translation: float = 45.0

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True)
class Ramp:
    """Factors (0..1) on the weights that the schedule eases in or out at one step:
    the gradient losses, and ``coarse``, the factor on the 1/32-resolution flow losses."""

    flow_gradient: float = 1.0
    confidence_gradient: float = 1.0
    depth_gradient: float = 1.0
    coarse: float = 1.0


@dataclass(frozen=True)
class LossOptions:
    """How losses are computed: ``conf_diff_scale`` s in the confidence target
    exp(-s |w - w_gt|) (released: 10, paper: 1), and the motion loss ``motion_norm``:
    "l2" (the paper: Euclidean norm of the error vector) or "l1" (the released code: sum
    of the absolute components)."""

    conf_diff_scale: float = 10.0
    motion_norm: str = "l1"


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


def confidence_target(flow_pred: torch.Tensor, flow_gt: torch.Tensor, diff_scale: float = 10.0) -> torch.Tensor:
    """c_hat = exp(-s |w - w_gt|) per flow component (paper Eq. 3 has s = 1; the released
    training uses s = 10, since normalised flow errors are a few hundredths and s = 1 makes
    the target almost constant), NaN without ground truth."""
    return torch.exp(-diff_scale * (flow_pred.detach().float() - flow_gt.float()).abs())


def confidence_losses(conf: torch.Tensor, flow_pred: torch.Tensor, flow_gt: torch.Tensor, diff_scale: float,
                      with_gradient: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """The L1 loss on both confidence components, and the scale-invariant gradient loss
    on them (the released code's ``loss_conf2_sig``; zero when not asked for)."""
    target = confidence_target(flow_pred, flow_gt, diff_scale)
    value = sum(pointwise_l2(conf[:, c], target[:, c]) for c in range(conf.shape[1]))
    gradient = gradient_loss(conf, target) if with_gradient else conf.new_zeros((), dtype=torch.float32)
    return value, gradient


def vector_loss(pred: torch.Tensor, gt: torch.Tensor, norm: str = "l2") -> torch.Tensor:
    """Batch mean of ||pred - gt|| for (B,3) motion vectors, Euclidean ("l2") or the sum of
    absolute components ("l1")."""
    diff = pred.float() - gt.float()
    if norm == "l1":
        return diff.abs().sum(-1).mean()
    return _norm(diff[..., None, None]).mean()


def _zero(like: torch.Tensor) -> torch.Tensor:
    return like.new_zeros((), dtype=torch.float32)


def flow_losses(out: dict, gt: dict, w: LossWeights, ramp: Ramp = Ramp(),
                options: LossOptions = LossOptions()) -> dict[str, torch.Tensor]:
    """Losses of a flow encoder-decoder at 1/4 (``flow``) and 1/32 (``flow5``) resolution.

    Every key is always present (zero when its weight is 0), so logs keep fixed columns.
    """
    coarse = ramp.coarse
    conf, conf_grad = confidence_losses(out["conf"], out["flow"], gt["flow"], options.conf_diff_scale,
                                        w.confidence_gradient * ramp.confidence_gradient > 0)
    conf5, _ = confidence_losses(out["conf5"], out["flow5"], gt["flow5"], options.conf_diff_scale, False)
    flow_grad_weight = w.flow_gradient * ramp.flow_gradient
    return {
        "flow": w.flow * pointwise_l2(out["flow"], gt["flow"]),
        "flow5": coarse * w.flow * pointwise_l2(out["flow5"], gt["flow5"]) if coarse > 0 else _zero(out["flow5"]),
        "conf": w.confidence * conf,
        "conf5": coarse * w.confidence * conf5,
        "flow_grad": (flow_grad_weight * gradient_loss(out["flow"], gt["flow"]) if flow_grad_weight > 0
                      else _zero(out["flow"])),
        "conf_grad": w.confidence_gradient * ramp.confidence_gradient * conf_grad,
    }


def depth_motion_losses(out: dict, gt: dict, w: LossWeights, ramp: Ramp = Ramp(),
                        options: LossOptions = LossOptions()) -> dict[str, torch.Tensor]:
    """Losses of a depth-and-motion encoder-decoder; ``out["depth"]`` is s * xi already."""
    grad_weight = w.depth_gradient * ramp.depth_gradient
    return {
        "depth": w.depth * pointwise_l2(out["depth"], gt["inv_depth"]),
        "depth_grad": (grad_weight * gradient_loss(out["depth"], gt["inv_depth"]) if grad_weight > 0
                       else _zero(out["depth"])),
        "normals": w.normals * pointwise_l2(out["normals"], gt["normals"]),
        "rotation": w.rotation * vector_loss(out["rotation"], gt["rotation"], options.motion_norm),
        "translation": w.translation * vector_loss(out["translation"], gt["translation"], options.motion_norm),
    }


def refine_losses(depth_full: torch.Tensor, gt_full: torch.Tensor, w: LossWeights, ramp: Ramp = Ramp()
                  ) -> dict[str, torch.Tensor]:
    grad_weight = w.depth_gradient * ramp.depth_gradient
    return {
        "depth": w.depth * pointwise_l2(depth_full, gt_full),
        "depth_grad": grad_weight * gradient_loss(depth_full, gt_full) if grad_weight > 0 else _zero(depth_full),
    }
