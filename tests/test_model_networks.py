import torch

from demon_data import geometry
from demon_model.networks import DeMoN, Inputs, count_parameters


def _inputs(b, w, h):
    K = geometry.normalize_intrinsics(geometry.demon_intrinsics(w, h, dtype=torch.float32), w, h)
    return Inputs(torch.rand(b, 3, h, w), torch.rand(b, 3, h, w), K[None].expand(b, 3, 3))


def test_network_runs_at_256x192_and_keeps_shapes():
    torch.manual_seed(0)
    model = DeMoN(width=0.125).eval()
    with torch.no_grad():
        out = model(_inputs(1, 256, 192), iterations=2)
    expected = {"flow5": (1, 2, 6, 8), "conf5": (1, 2, 6, 8), "flow": (1, 2, 48, 64), "conf": (1, 2, 48, 64),
                "depth": (1, 48, 64), "normals": (1, 3, 48, 64), "rotation": (1, 3), "translation": (1, 3),
                "scale": (1,), "depth_full": (1, 192, 256)}
    assert {k: tuple(v.shape) for k, v in out.items()} == expected
    assert all(torch.isfinite(v).all() for v in out.values())


def test_width_multiplier_scales_parameters_quadratically():
    with torch.device("meta"):  # shapes only: the count needs no 40 million initialised weights
        small, full = count_parameters(DeMoN(0.25)), count_parameters(DeMoN(1.0))
    assert 10 < full / small < 20  # about 16x for 4x the channels
    assert full > 40_000_000  # the paper-size chain


def test_iterations_share_weights_and_use_the_previous_estimate():
    torch.manual_seed(1)
    model = DeMoN(width=0.125).eval()
    x = _inputs(2, 128, 96)
    with torch.no_grad():
        a, b = model(x, iterations=1), model(x, iterations=2)
    assert not torch.allclose(a["depth"], b["depth"])  # a second pass changes the estimate
    names = {n for n, _ in model.named_parameters()}
    assert not any(n.startswith("flow3") or n.startswith("dm3") for n in names)


def test_motion_of_a_fresh_network_depends_on_its_input():
    """With PyTorch's default initialisation the input-dependent part of the activations
    shrank ~2.5x per layer, so the motion head saw a constant (batch spread 1e-9) and could
    not learn motion; He initialisation keeps it."""
    torch.manual_seed(0)
    model = DeMoN(width=0.25).eval()
    x = _inputs(4, 128, 96)
    with torch.no_grad():
        state = model.bootstrap_depth_motion(x, model.bootstrap_flow(x))
    motion = torch.cat([state["rotation"], state["translation"]], 1)
    assert (motion.std(0) / motion.abs().mean(0)).min() > 0.05
