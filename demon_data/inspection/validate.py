"""Checks of one decoded sample against the format (docs/conventions.md: depth, a sample)."""

from __future__ import annotations

import numpy as np

from ..sample import IMAGE_EXTENSIONS, image_member, sanitize_key

REQUIRED = ("image1.png", "image2.png", "depth1.exr", "meta.json")  # images: .png or .webp
ORTHONORMAL_TOLERANCE = 1e-5


def _check_depth(name, depth, shape, problems):
    if not isinstance(depth, np.ndarray) or depth.dtype != np.float32:
        problems.append(f"{name} is not float32")
        return
    if depth.shape != shape:
        problems.append(f"{name} has shape {depth.shape}, image1 has {shape}")
    if np.isnan(depth).any():
        problems.append(f"{name} contains NaN")
    if (depth < 0).any():
        problems.append(f"{name} has negative values")


def _check_motion(meta, problems):
    r, t = meta.get("R"), meta.get("t")
    if not meta.get("motion_known"):
        if r is not None or t is not None:
            problems.append("motion_known is false but R or t is not null")
        return
    try:
        r = np.asarray(r, np.float64).reshape(3, 3)
        t = np.asarray(t, np.float64).reshape(3)
    except (TypeError, ValueError):
        problems.append("R must be 3x3 and t 3 numbers when motion_known")
        return
    if not (np.isfinite(r).all() and np.isfinite(t).all()):
        problems.append("R or t is not finite")
    elif np.abs(r @ r.T - np.eye(3)).max() > ORTHONORMAL_TOLERANCE or np.linalg.det(r) < 0:
        problems.append("R is not a rotation (not orthonormal with det +1)")


def _check_intrinsics(meta, problems):
    try:
        k = np.asarray(meta["K"], np.float64).reshape(3, 3)
    except (KeyError, TypeError, ValueError):
        problems.append("K is missing or not 3x3")
        return
    if not np.isfinite(k).all():
        problems.append("K is not finite")
    elif k[0, 0] <= 0 or k[1, 1] <= 0 or not np.allclose(k[2], [0, 0, 1]):
        problems.append("K must have positive focal lengths and last row 0 0 1")


def _other_image_format(record: dict, member: str) -> bool:
    stem, extension = member.split(".")
    return extension in IMAGE_EXTENSIONS and any(f"{stem}.{other}" in record for other in IMAGE_EXTENSIONS)


def sample_problems(record: dict) -> list[str]:
    """Everything wrong with a decoded record; empty when it is a valid pair sample."""
    missing = [member for member in REQUIRED if member not in record and not _other_image_format(record, member)]
    if missing:
        return [f"missing {', '.join(missing)}"]
    problems = []
    key = record.get("__key__", "")
    if sanitize_key(key) != key:
        problems.append("key has characters outside [A-Za-z0-9_-]")
    image1, image2, meta = image_member(record, "image1"), image_member(record, "image2"), record["meta.json"]
    if image1.ndim != 3 or image1.shape[2] != 3 or image1.dtype != np.uint8:
        problems.append(f"image1 is not 8-bit RGB (shape {image1.shape})")
    if image2.shape != image1.shape:
        problems.append(f"image2 has shape {image2.shape}, image1 has {image1.shape}")
    shape = image1.shape[:2]
    _check_depth("depth1", record["depth1.exr"], shape, problems)
    if "depth2.exr" in record:
        _check_depth("depth2", record["depth2.exr"], shape, problems)
    if "normals1.exr" in record and record["normals1.exr"].shape != (*shape, 3):
        problems.append("normals1 does not match the image size")
    if not isinstance(meta, dict):
        return problems + ["meta.json is not an object"]
    _check_intrinsics(meta, problems)
    _check_motion(meta, problems)
    return problems
