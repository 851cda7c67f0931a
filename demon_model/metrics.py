"""The paper's error measures (Sec. 6.2; the released ``evaluation/metrics.py``).

Depth measures take metric depth maps (numpy, any shape) and a mask of the pixels to
score; they ignore pixels where either depth is non-finite or non-positive, as the
released code does. Ground-truth depth must already be divided by |t12| so that it
matches the network's unit translation.
"""

from __future__ import annotations

import math

import numpy as np

THRESHOLDS = (1.25, 1.25**2, 1.25**3)
DEPTH_METRICS = ("l1_inv", "sc_inv", "l1_rel", "a1", "a2", "a3")
MOTION_METRICS = ("rot_deg", "tran_deg")


def _valid(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    ok = np.isfinite(pred) & np.isfinite(gt) & (pred > 0) & (gt > 0)
    if mask is not None:
        ok &= mask.astype(bool)
    return pred[ok].astype(np.float64), gt[ok].astype(np.float64)


def l1_inv(pred, gt, mask=None) -> float:
    """Mean |1/z - 1/z_gt|."""
    p, g = _valid(pred, gt, mask)
    return float(np.mean(np.abs(1.0 / p - 1.0 / g))) if p.size else math.nan


def l1_rel(pred, gt, mask=None) -> float:
    """Mean |z - z_gt| / z_gt."""
    p, g = _valid(pred, gt, mask)
    return float(np.mean(np.abs(p - g) / g)) if p.size else math.nan


def sc_inv(pred, gt, mask=None) -> float:
    """sqrt(mean(d^2) - mean(d)^2) with d = ln z - ln z_gt (Eigen et al.)."""
    p, g = _valid(pred, gt, mask)
    if not p.size:
        return math.nan
    d = np.log(p) - np.log(g)
    return float(np.sqrt(max(np.mean(d * d) - np.mean(d) ** 2, 0.0)))


def threshold_accuracy(pred, gt, threshold: float, mask=None) -> float:
    """Fraction of pixels with max(z / z_gt, z_gt / z) < threshold."""
    p, g = _valid(pred, gt, mask)
    return float(np.mean(np.maximum(p / g, g / p) < threshold)) if p.size else math.nan


def depth_errors(pred, gt, mask=None) -> dict[str, float]:
    out = {"l1_inv": l1_inv(pred, gt, mask), "sc_inv": sc_inv(pred, gt, mask), "l1_rel": l1_rel(pred, gt, mask)}
    for name, thr in zip(("a1", "a2", "a3"), THRESHOLDS):
        out[name] = threshold_accuracy(pred, gt, thr, mask)
    return out


def rotation_error_deg(R_pred, R_gt) -> float:
    """Angle of R_pred R_gt^T in degrees (3x3 numpy matrices)."""
    from demon_data.geometry import np as gnp

    return math.degrees(float(gnp.rotation_angle(np.asarray(R_pred, np.float64) @ np.asarray(R_gt, np.float64).T)))


def translation_angle_deg(t_pred, t_gt) -> float:
    """Angle between the translation directions in degrees. A zero prediction scores 90
    (it says nothing about the direction; the released ``metrics.py`` does the same);
    NaN only when the ground truth is zero."""
    a, b = np.asarray(t_pred, np.float64), np.asarray(t_gt, np.float64)
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if nb < 1e-12:
        return math.nan
    if na < 1e-12:
        return 90.0
    return math.degrees(math.acos(float(np.clip(a @ b / (na * nb), -1.0, 1.0))))


def flow_epe(flow_pred, flow_gt, mask=None) -> float:
    """Mean Euclidean error of normalised flow (2,H,W) over the pixels with finite ground
    truth (the paper's EPE: all of them; ``mask`` restricts it further)."""
    err = np.sqrt(((np.asarray(flow_pred, np.float64) - np.asarray(flow_gt, np.float64)) ** 2).sum(0))
    ok = np.isfinite(err)
    if mask is not None:
        ok &= mask.astype(bool)
    return float(err[ok].mean()) if ok.any() else math.nan
