import math

import pytest
import torch

from demon_model import losses as L


def test_pointwise_l2_hand_case_and_mask():
    gt = torch.zeros(1, 2, 2, 2)
    pred = gt.clone()
    assert L.pointwise_l2(pred, gt).item() == 0.0
    pred[0, :, 0, 0] = torch.tensor([3.0, 4.0])
    assert L.pointwise_l2(pred, gt).item() == pytest.approx(5.0 / 4)
    gt[0, 1, 0, 0] = math.nan  # no target at that pixel: its error is ignored, count stays 4
    pred[0, :, 1, 1] = torch.tensor([0.0, 2.0])
    assert L.pointwise_l2(pred, gt).item() == pytest.approx(2.0 / 4)


def test_pointwise_single_channel_is_l1():
    gt = torch.tensor([[[1.0, 2.0], [3.0, 4.0]]])
    pred = torch.tensor([[[0.0, 2.5], [3.0, 4.0]]])
    assert L.pointwise_l2(pred, gt).item() == pytest.approx((1.0 + 0.5) / 4)


def test_scale_invariant_gradient_hand_case():
    f = torch.tensor([[[1.0, 3.0, 3.0]]])  # (B,H,W) = (1,1,3)
    g = L.scale_invariant_gradient(f, 1)
    assert g.shape == (1, 1, 2, 1, 3)
    assert g[0, 0, 0, 0, 0].item() == pytest.approx(2.0 / (4.0 + L.SIG_EPS))
    assert g[0, 0, 0, 0, 1].item() == 0.0
    assert g[0, 0, 0, 0, 2].item() == 0.0  # neighbour outside the image
    assert torch.all(g[0, 0, 1] == 0)  # one row: no y neighbours


def test_gradient_loss_is_zero_at_truth_positive_elsewhere_and_nearly_scale_invariant():
    torch.manual_seed(0)
    gt = torch.rand(2, 1, 32, 40) + 0.5
    assert L.gradient_loss(gt, gt).item() == 0.0
    assert L.gradient_loss(gt + 0.3 * torch.rand_like(gt), gt).item() > 0.01
    # g_h is invariant to a global scale up to eps: a depth scale error is not penalised
    assert L.gradient_loss(3.0 * gt, gt).item() < 1e-2 * L.gradient_loss(gt.flip(-1), gt).item()


def test_gradient_loss_ignores_pixels_without_target():
    torch.manual_seed(1)
    gt = torch.rand(1, 1, 16, 16) + 0.5
    pred = gt.clone()
    gt[..., 5, 5] = math.nan
    pred[..., 5, 5] = 100.0  # only neighbour differences touching (5,5) change, and those are masked
    assert L.gradient_loss(pred, gt).item() == 0.0


def test_confidence_loss_zero_at_its_target():
    torch.manual_seed(2)
    flow_gt = torch.rand(2, 2, 6, 8)
    flow = flow_gt + 0.01 * torch.randn_like(flow_gt)
    conf = torch.exp(-10 * (flow - flow_gt).abs())
    value, gradient = L.confidence_losses(conf, flow, flow_gt, 10.0, with_gradient=True)
    assert value.item() == pytest.approx(0.0, abs=1e-6) and gradient.item() == pytest.approx(0.0, abs=1e-6)
    assert L.confidence_losses(conf * 0.5, flow, flow_gt, 10.0, False)[0].item() > 0.1
    assert L.confidence_losses(conf, flow, flow_gt, 1.0, False)[0].item() > 0.1  # another scale, another target


def test_motion_loss_hand_cases():
    pred, gt = torch.tensor([[3.0, 0, 4.0], [0, 0, 0]]), torch.zeros(2, 3)
    assert L.vector_loss(pred, gt, "l2").item() == pytest.approx(2.5)
    assert L.vector_loss(pred, gt, "l1").item() == pytest.approx(3.5)


def _gt(b=2, h=12, w=16):
    torch.manual_seed(3)
    n = torch.randn(b, 3, h, w)
    return {
        "flow": torch.rand(b, 2, h, w) * 0.1,
        "flow5": torch.rand(b, 2, 2, 2) * 0.1,
        "inv_depth": torch.rand(b, h, w) + 0.1,
        "normals": n / n.norm(dim=1, keepdim=True),
        "rotation": torch.randn(b, 3) * 0.1,
        "translation": torch.nn.functional.normalize(torch.randn(b, 3), dim=1),
    }


def test_block_losses_zero_at_truth_and_positive_elsewhere():
    gt = _gt()
    w = L.LossWeights()
    flow_out = {"flow": gt["flow"], "flow5": gt["flow5"], "conf": torch.ones_like(gt["flow"]),
                "conf5": torch.ones_like(gt["flow5"])}
    dm_out = {"depth": gt["inv_depth"], "normals": gt["normals"], "rotation": gt["rotation"],
              "translation": gt["translation"]}
    assert all(v.item() == pytest.approx(0.0, abs=1e-6) for v in L.flow_losses(flow_out, gt, w).values())
    assert all(v.item() == pytest.approx(0.0, abs=1e-6) for v in L.depth_motion_losses(dm_out, gt, w).values())
    noisy = {k: v + 0.05 * torch.randn_like(v) for k, v in dm_out.items()}
    assert all(v.item() > 0 for v in L.depth_motion_losses(noisy, gt, w).values())
    noisy = {k: v + 0.05 * torch.randn_like(v) for k, v in flow_out.items()}
    assert all(v.item() > 0 for v in L.flow_losses(noisy, gt, w).values())


def test_loss_gradients_are_finite_at_the_truth():
    gt = _gt()
    pred = gt["inv_depth"].clone().requires_grad_(True)
    (L.pointwise_l2(pred, gt["inv_depth"]) + L.gradient_loss(pred, gt["inv_depth"])).backward()
    assert torch.isfinite(pred.grad).all()
