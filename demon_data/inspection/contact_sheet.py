"""A contact sheet: per sample both images, depth, ground-truth flow, image 2 warped into
view 1 and the difference to image 1 (the visual form of the warping proof).

The difference is shown on the pixels view 2 sees: inside image 2 and, where the sample
stores ``depth2.exr``, not occluded in view 2 (occluded pixels are black, not errors)."""

from __future__ import annotations

import cv2
import numpy as np
import torch
from matplotlib import colormaps

from .. import geometry as g
from ..sample import Sample

COLUMNS = ("image 1", "image 2", "depth 1", "flow", "image 2 warped", "|difference|")


def colour_depth(depth: np.ndarray) -> np.ndarray:
    """Inverse depth through the turbo colour map; unknown depth black, sky dark blue."""
    inverse = np.where(depth > 0, 1.0 / np.where(depth > 0, depth, 1.0), np.nan)
    finite = inverse[np.isfinite(inverse) & (inverse > 0)]
    top = np.percentile(finite, 98) if len(finite) else 1.0
    rgb = colormaps["turbo"](np.clip(np.nan_to_num(inverse, nan=0.0) / top, 0, 1))[..., :3]
    rgb[depth == 0] = 0
    return (rgb * 255).astype(np.uint8)


def colour_flow(flow: np.ndarray) -> np.ndarray:
    """Flow ``[2, H, W]`` on the colour wheel: hue is direction, saturation magnitude; NaN black."""
    valid = np.isfinite(flow).all(0)
    flow = np.nan_to_num(flow)
    magnitude, angle = cv2.cartToPolar(flow[0].astype(np.float32), flow[1].astype(np.float32), angleInDegrees=True)
    top = np.percentile(magnitude[valid], 98) if valid.any() else 1.0
    hsv = np.stack([angle / 2, np.clip(magnitude / max(top, 1e-6), 0, 1) * 255, np.full_like(angle, 255)], -1)
    rgb = cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB)
    rgb[~valid] = 0
    return rgb


def preview_row(pair: Sample) -> list[np.ndarray]:
    """The tiles of a pair (the key view and one source view)."""
    key, source = pair.views
    height, width = key.image.shape[:2]
    tiles = [key.image, source.image, colour_depth(key.depth)]
    if not pair.motion_known:
        blank = np.zeros_like(key.image)
        return tiles + [blank, blank, blank]
    depth = torch.from_numpy(key.depth.astype(np.float64))[None]
    k, r, t = (torch.from_numpy(np.asarray(value, np.float64))[None] for value in (key.K, *pair.motion()))
    flow = g.depth_to_flow(depth, k, r, t)
    image2 = torch.from_numpy(source.image.astype(np.float64) / 255).permute(2, 0, 1)[None]
    warped = g.warp(image2, flow)[0].permute(1, 2, 0).numpy()
    depth2 = None if source.depth is None else torch.from_numpy(source.depth.astype(np.float64))[None]
    visible = g.visibility_mask(depth, k, r, t, (height, width), depth2=depth2)[0].numpy()
    difference = np.abs(warped - key.image / 255.0) * visible[..., None]
    return tiles + [colour_flow(flow[0].numpy()), (warped * 255).astype(np.uint8),
                    (np.clip(difference * 4, 0, 1) * 255).astype(np.uint8)]


def contact_sheet(samples: list[Sample], gap: int = 4) -> np.ndarray:
    """Rows of tiles, one per pair, all resized to the first pair's size."""
    height, width = samples[0].views[0].image.shape[:2]
    rows = []
    for sample in samples:
        tiles = [cv2.resize(tile, (width, height), interpolation=cv2.INTER_AREA) for tile in preview_row(sample)]
        spaced = [part for tile in tiles for part in (tile, np.full((height, gap, 3), 255, np.uint8))][:-1]
        rows.append(np.concatenate(spaced, 1))
        rows.append(np.full((gap, rows[-1].shape[1], 3), 255, np.uint8))
    return np.concatenate(rows[:-1], 0)
