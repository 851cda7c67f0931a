"""Image 2 warped into view 1 with ground-truth depth and motion, on occlusion-tested pixels."""

import numpy as np
import torch

from demon_data import geometry


def warp_errors(sample, tolerance: float = 0.01, motion_scale: float = 1.0):
    """``(median error, share of tested pixels)``: mean absolute RGB difference on [0, 1] between
    image 1 and image 2 warped through depth 1 and the motion (translation times ``motion_scale``),
    over pixels seen in view 2 whose depth 2 agrees with the warped depth within ``tolerance``."""
    key, source = sample.views
    height, width = key.depth.shape
    k, r, t = (torch.as_tensor(np.asarray(a, np.float64))[None] for a in (key.K, *sample.motion()))
    depth1, depth2 = (torch.as_tensor(view.depth.astype(np.float64))[None] for view in sample.views)
    image1 = torch.as_tensor(key.image / 255.0).permute(2, 0, 1)[None]
    image2 = torch.as_tensor(source.image / 255.0).permute(2, 0, 1)[None]
    flow = geometry.depth_to_flow(depth1, k, r, t)
    visible = geometry.visibility_mask(depth1, k, r, t, (height, width), margin=1.0)
    z2 = geometry.transform_points(geometry.backproject(depth1, k), r, t)[..., 2]
    seen = geometry.warp(depth2.nan_to_num(posinf=1e6)[:, None], flow)[:, 0]
    mask = visible & ((seen - z2).abs() < tolerance * z2)
    moved = geometry.depth_to_flow(depth1, k, r, t * motion_scale) if motion_scale != 1.0 else flow
    error = (image1 - geometry.warp(image2, moved)).abs().mean(1)[mask]
    return float(error.median()) if error.numel() else float("nan"), float(mask.float().mean())
