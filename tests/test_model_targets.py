import math

import pytest
import torch

from demon_data import geometry
from demon_model import targets as T


def test_median_downsample_ignores_unknown_pixels():
    x = torch.tensor([[[1.0, 2.0, 5.0, 5.0], [3.0, math.nan, 5.0, 0.0]]])
    out = T.median_downsample(x, 2)
    assert out.shape == (1, 1, 2)
    assert out[0, 0, 0].item() == 2.0  # median of 1, 2, 3 (NaN ignored)
    assert out[0, 0, 1].item() == 5.0  # a sample value, never an average across an edge


def test_inverse_depth_conventions():
    inv = T.inverse_depth(torch.tensor([[[2.0, math.inf, 0.0]]]))
    assert inv[0, 0, 0].item() == 0.5 and inv[0, 0, 1].item() == 0.0 and math.isnan(inv[0, 0, 2].item())


def _plane_batch(w=128, h=96, z=4.0, t=(0.5, 0.0, 0.0)):
    K = geometry.demon_intrinsics(w, h, dtype=torch.float32)[None]
    depth = torch.full((1, h, w), z)
    depth[:, :10, :] = math.inf  # sky rows
    depth[:, -3:, :5] = 0.0  # unknown
    return {"depth1": depth, "K": K, "R": torch.eye(3)[None], "t": torch.tensor([t])}, K


def test_targets_of_a_fronto_parallel_plane_under_sideways_motion():
    batch, K = _plane_batch()
    gt = T.make_targets(batch)
    assert gt["scale"].item() == pytest.approx(0.5)
    assert torch.allclose(gt["translation"], torch.tensor([[1.0, 0.0, 0.0]]))
    assert torch.allclose(gt["rotation"], torch.zeros(1, 3), atol=1e-6)
    # depth in units of |t|: 4 m / 0.5 m = 8 -> inverse depth 1/8; sky 0; unknown NaN
    full = gt["full"]["inv_depth"]
    assert full[0, 50, 50].item() == pytest.approx(1 / 8)
    assert full[0, 0, 0].item() == 0.0 and math.isnan(full[0, -1, 0].item())
    low = gt["low"]
    assert low["inv_depth"].shape == (1, 24, 32)
    # flow x = fx * tx / z in pixels; normalised by the width: (fx / W) * 1 / 8
    fx_over_w = geometry.DEMON_NORMALIZED_INTRINSICS[0]
    assert low["flow"][0, 0, 12, 16].item() == pytest.approx(fx_over_w / 8, rel=1e-5)
    assert low["flow"][0, 1, 12, 16].item() == pytest.approx(0.0, abs=1e-6)
    assert low["flow"][0, 0, 0, 0].item() == pytest.approx(0.0, abs=1e-6)  # sky: rotation only
    assert low["flow5"].shape == (1, 2, 3, 4)
    n = low["normals"][0, :, 12, 16]
    assert torch.allclose(n, torch.tensor([0.0, 0.0, -1.0]), atol=1e-5)


def test_shard_normals_are_used_when_present():
    batch, _ = _plane_batch()
    normals = torch.zeros(1, 3, 96, 128)
    normals[:, 1] = -1.0  # say the shard knows better: a floor
    gt = T.make_targets({**batch, "normals1": normals})
    assert torch.allclose(gt["low"]["normals"][0, :, 5, 5], torch.tensor([0.0, -1.0, 0.0]))


def test_flow_target_agrees_with_full_resolution_flow_at_block_centres():
    """Independent check: flow at 1/4 from median depth equals full-res flow of a smooth
    surface at the block's centre (a tilted plane's inverse depth is affine in pixels)."""
    w, h = 128, 96
    K = geometry.demon_intrinsics(w, h, dtype=torch.float64)[None]
    rays = geometry.pixel_rays(K, h, w)
    normal, offset = torch.tensor([0.1, -0.3, -1.0], dtype=torch.float64), -5.0
    depth = (offset / (rays @ normal))
    R = geometry.angle_axis_to_matrix(torch.tensor([[0.02, -0.05, 0.01]], dtype=torch.float64))
    t = torch.tensor([[0.3, 0.1, -0.2]], dtype=torch.float64)
    gt = T.make_targets({"depth1": depth, "K": K, "R": R, "t": t})
    # pixel centre of block (i, j) at 1/4 is full-res continuous point 4 * (j + 0.5)
    full_flow = geometry.normalize_flow(geometry.depth_to_flow(depth * 1.0, K, R, t))
    # compare away from block-median effects: the flow field is smooth, so a 2-px shift is tiny
    low = gt["low"]["flow"][0]
    approx = torch.nn.functional.avg_pool2d(full_flow.float(), 4)[0]
    assert torch.allclose(low, approx, atol=2e-3)
    assert gt["rotation"].double().sub(torch.tensor([[0.02, -0.05, 0.01]], dtype=torch.float64)).abs().max() < 1e-6
