"""What scoring any method on test samples starts from: the samples, read in batches at the
network's input size; the network's predictions for them; the ground truth in units of the
true translation; and a prediction made at the network's size moved onto the ground truth's
own pixels (``--at-gt-resolution``). ``evaluate`` (the network, and the training's validation)
and ``benchmark`` (every method) both score from here.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.nn import functional as F

from demon_data import geometry
from demon_data.shards import reader
from demon_model import data, targets
from demon_model.networks import DeMoN, Inputs


def ground_truth(arrays: dict) -> dict:
    """Depth in units of |t12|, unit motion and flow at the arrays' resolution."""
    depth = np.asarray(arrays["depth1"], np.float64)
    K = np.asarray(arrays["K"], np.float64)
    if arrays["R"] is None or arrays["t"] is None or np.linalg.norm(arrays["t"]) < 1e-6:
        return {"motion_known": False, "depth": depth, "K": K}
    to_t = lambda a: torch.from_numpy(np.asarray(a, np.float64))[None]  # noqa: E731
    t = np.asarray(arrays["t"], np.float64)
    scale = float(np.linalg.norm(t))
    t_unit = to_t(t / scale)
    inv = targets.inverse_depth(to_t(depth)) * scale
    flow = targets.flow_from_inverse_depth(inv, to_t(K), to_t(arrays["R"]), t_unit)[0]
    return {"motion_known": True, "depth": depth / scale, "K": K, "R": np.asarray(arrays["R"], np.float64),
            "t": t_unit[0].numpy(), "flow": flow.numpy()}


def to_gt_frame(pred: dict, K_net: np.ndarray, K_gt: np.ndarray, gt_size: tuple[int, int]) -> dict:
    """A prediction made at the network's size and intrinsics, mapped to the ground truth's
    pixels (same camera, another pixel grid): depth by nearest neighbour, normalised flow (when
    there is one) rescaled by the focal-length ratio; NaN where the network did not see."""
    w, h = gt_size
    h0, w0 = pred["depth"].shape
    dummy = np.zeros((h0, w0, 1), np.uint8)
    resample = lambda values: geometry.resample_to_intrinsics(  # noqa: E731
        dummy, np.asarray(values, np.float32), K_net, gt_size, target_k=K_gt)[1]
    outside = resample(np.ones((h0, w0))) < 0.5
    depth = resample(np.nan_to_num(pred["depth"], nan=0.0))
    depth = np.where(outside | (depth <= 0), np.nan, depth).astype(np.float64)
    flow = pred.get("flow")
    if flow is not None:
        scales = (w0 * K_gt[0, 0] / K_net[0, 0] / w, h0 * K_gt[1, 1] / K_net[1, 1] / h)
        flow = np.stack([resample(flow[c]) * scales[c] for c in range(2)])
        flow = np.where(outside[None], np.nan, flow).astype(np.float64)
    return {**pred, "depth": depth, "flow": flow}


def native_arrays(pair) -> dict:
    """A pair's key depth, K and motion at their own size and intrinsics (for ``--at-gt-resolution``)."""
    motion = {name: None if value is None else np.asarray(value, np.float64)
              for name, value in pair.motion()._asdict().items()}
    return {"depth1": pair.key_view.depth, "K": np.asarray(pair.key_view.K, np.float64), **motion}


@torch.no_grad()
def predict_arrays(model: DeMoN, items: list[dict], device, iterations: int = 3, refine: bool = True) -> list[dict]:
    """Network predictions for samples at the network's size: depth (H,W) in units of the
    unit translation, R (3x3), t (3), normalised flow upsampled to (2,H,W).

    ``refine=False`` scores the last encoder-decoder's quarter-resolution depth, upsampled
    bilinearly, instead of the refinement net's: for checkpoints trained without the
    ``refine`` stage, whose refinement net is still untrained."""
    image = lambda n: torch.from_numpy(np.stack([i[n] for i in items])).permute(0, 3, 1, 2).float().div(255)  # noqa: E731
    h, w = items[0]["depth1"].shape
    K = torch.from_numpy(np.stack([i["K"] for i in items])).float()
    x = Inputs(image("image1").to(device), image("image2").to(device),
               geometry.normalize_intrinsics(K, w, h).to(device))
    out = model(x, iterations=iterations)
    flow = F.interpolate(out["flow"].float(), size=(h, w), mode="bilinear", align_corners=False)
    R = geometry.angle_axis_to_matrix(out["rotation"].double())
    if refine:
        inv = out["depth_full"].double()
    else:
        inv = F.interpolate(out["depth"][:, None].float(), size=(h, w), mode="bilinear", align_corners=False)[:, 0].double()
    depth = torch.where(inv > 0, 1.0 / inv, torch.full_like(inv, float("nan")))
    return [{"depth": depth[i].cpu().numpy(), "R": R[i].cpu().numpy(), "t": out["translation"][i].double().cpu().numpy(),
             "flow": flow[i].double().cpu().numpy()} for i in range(len(items))]


def iter_samples(spec: str, limit: int | None = None):
    """The first ``limit`` pairs of a shard spec (all without a limit)."""
    for i, sample in enumerate(reader.iter_pair_samples(spec)):
        if limit is not None and i >= limit:
            return
        yield sample


def batches(spec: str, size, batch_size: int, limit: int | None):
    batch = []
    for sample in iter_samples(spec, limit):
        batch.append((sample, data.to_size(sample, size)))
        if len(batch) == batch_size:
            yield batch
            batch = []
    if batch:
        yield batch
