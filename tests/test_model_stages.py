import pytest
import torch

from demon_data import geometry
from demon_model.networks import DeMoN, Inputs
from demon_model.stages import STAGES, TRAINED, StageStep, set_trainable
from demon_model.targets import make_targets


def _batch(b=2, w=128, h=96):
    torch.manual_seed(0)
    K = geometry.demon_intrinsics(w, h, dtype=torch.float32)[None].expand(b, 3, 3)
    depth = torch.rand(b, h, w) * 3 + 1
    R = geometry.angle_axis_to_matrix(torch.tensor([[0.02, 0.01, 0.0]]).expand(b, 3))
    gt = make_targets({"depth1": depth, "K": K, "R": R, "t": torch.tensor([[0.3, 0.0, 0.05]]).expand(b, 3)})
    return Inputs(torch.rand(b, 3, h, w), torch.rand(b, 3, h, w), gt["K_normalized"]), gt


@pytest.mark.parametrize("stage", STAGES)
def test_each_stage_trains_exactly_its_networks(stage):
    x, gt = _batch()
    model = DeMoN(0.125)
    set_trainable(model, stage)
    losses = StageStep(model, stage)(x, gt, flow_gradient=True)
    sum(losses.values()).backward()
    for name, part in model.parts().items():
        has_grad = any(p.grad is not None and p.grad.abs().sum() > 0 for p in part.parameters())
        assert has_grad == (name in TRAINED[stage]), name
    assert all(torch.isfinite(v) and v >= 0 for v in losses.values())


def test_iterative_stage_appends_three_earlier_predictions():
    x, gt = _batch()
    model = DeMoN(0.125)
    set_trainable(model, "iterative")
    step = StageStep(model, "iterative")
    sizes = []
    for _ in range(5):
        step(x, gt, flow_gradient=False)
        sizes.append([c[0].image1.shape[0] for c in step.feedback.chunks])
        ages = [c[3] for c in step.feedback.chunks]
    assert sizes == [[2], [2, 2], [2, 2, 2], [2, 2, 2], [2, 2, 2]]  # 8 fresh + 24 fed back at batch 8
    assert ages == [1, 2, 3]


def test_flow_gradient_loss_waits_for_its_start():
    x, gt = _batch()
    model = DeMoN(0.125)
    step = StageStep(model, "flow1")
    assert step(x, gt, flow_gradient=False)["flow1/flow_grad"].item() == 0.0
    assert step(x, gt, flow_gradient=True)["flow1/flow_grad"].item() > 0.0
