import math

import numpy as np
import pytest

from demon_model import evaluate, protocols, scoring
from demon_model import metrics as M


def test_depth_errors_hand_cases():
    gt = np.ones((2, 2))
    e = M.depth_errors(2 * gt, gt)
    assert e["l1_inv"] == pytest.approx(0.5)
    assert e["l1_rel"] == pytest.approx(1.0)
    assert e["sc_inv"] == pytest.approx(0.0, abs=1e-12)  # a pure scale error is scale invariant
    assert (e["a1"], e["a2"], e["a3"]) == (0.0, 0.0, 0.0)  # 2 > 1.25^3
    e = M.depth_errors(1.5 * gt, gt)
    assert (e["a1"], e["a2"], e["a3"]) == (0.0, 1.0, 1.0)


def test_sc_inv_hand_case():
    pred = np.array([1.0, 2.0])
    assert M.sc_inv(pred, np.ones(2)) == pytest.approx(math.log(2) / 2)


def test_invalid_and_masked_pixels_are_ignored():
    gt = np.array([1.0, 0.0, np.inf, 1.0])
    pred = np.array([1.0, 5.0, 5.0, 3.0])
    mask = np.array([True, True, True, False])
    assert M.l1_rel(pred, gt) == pytest.approx(1.0)  # (0 + 2) / 2
    assert M.l1_rel(pred, gt, mask) == pytest.approx(0.0)
    assert math.isnan(M.l1_rel(pred, gt, np.zeros(4, bool)))


def test_translation_angle():
    assert M.translation_angle_deg([1, 0, 0], [0, 2, 0]) == pytest.approx(90.0)
    assert M.translation_angle_deg([1, 1, 0], [3, 3, 0]) == pytest.approx(0.0, abs=1e-6)
    assert M.translation_angle_deg([1, 0, 0], [-1, 0, 0]) == pytest.approx(180.0)


def test_rotation_error():
    a = math.radians(10)
    Rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    assert M.rotation_error_deg(Rz, np.eye(3)) == pytest.approx(10.0)
    assert M.rotation_error_deg(Rz, Rz) == pytest.approx(0.0, abs=1e-5)


def test_flow_epe():
    gt = np.zeros((2, 2, 2))
    pred = np.zeros((2, 2, 2))
    pred[:, 0, 0] = [0.03, 0.04]
    gt[:, 1, 1] = np.nan
    assert M.flow_epe(pred, gt) == pytest.approx(0.05 / 3)


def test_zero_translation_scores_90_degrees():
    assert M.translation_angle_deg([0, 0, 0], [0.3, -0.2, 0.9]) == 90.0
    assert math.isnan(M.translation_angle_deg([1, 0, 0], [0, 0, 0]))


def _two_view_gt(h=4, w=6):
    depth = np.full((h, w), 2.0)
    depth[0, 0] = np.nan  # no ground truth
    flow = np.zeros((2, h, w))
    flow[:, 0, 0] = np.nan
    return {"motion_known": True, "depth": depth, "K": np.eye(3), "R": np.eye(3), "t": np.array([1.0, 0, 0]),
            "flow": flow}


def test_epe_averages_over_all_pixels_with_ground_truth():
    """The paper's EPE: every pixel with ground-truth flow counts, occluded or not."""
    gt = _two_view_gt()
    flow = np.zeros((2, 4, 6))
    flow[0, 1, :] = 0.03  # six pixels with error 0.03
    flow[:, 2, 2] = [0.03, 0.04]  # one with 0.05
    flow[:, 0, 0] = 9.0  # no ground truth there: ignored
    row = evaluate.score(gt["depth"], np.eye(3), gt["t"], flow, gt)
    assert row["epe"] == pytest.approx((6 * 0.03 + 0.05) / 23)


def test_two_view_depth_measures_use_every_valid_pixel():
    gt = _two_view_gt()
    depth = gt["depth"].copy()
    depth[3, :] = 4.0  # six of 23 valid pixels twice as far
    row = evaluate.score(depth, np.eye(3), gt["t"], np.zeros((2, 4, 6)), gt)
    assert row["l1_inv"] == pytest.approx(6 * (0.5 - 0.25) / 23)
    assert row["l1_rel"] == pytest.approx(6 * 1.0 / 23)


def test_single_image_protocol_scores_sc_inv_inside_eigens_crop():
    h, w = 48, 64
    crop = protocols.eigen_crop(h, w)
    assert crop.sum() == (47 - 4) * (60 - 4) and crop[4, 4] and not crop[3, 4] and not crop[4, 60]
    gt_depth = np.full((h, w), 3.0)
    pred = np.full((h, w), 6.0)  # a global scale: sc-inv 0
    pred[0, :] = 100.0  # outside the crop: ignored
    pred[10, 10:20] = 6.0 * math.e  # ten pixels off by one in log inside
    n = crop.sum()
    d = np.full(n, math.log(2.0))
    d[:10] += 1.0
    expected = math.sqrt(np.mean(d**2) - np.mean(d) ** 2)
    row = evaluate.score(pred, None, None, None, {"motion_known": False, "depth": gt_depth}, "single-image")
    assert list(row) == ["sc_inv"] and row["sc_inv"] == pytest.approx(expected)


def test_without_refinement_the_last_depth_upsampled_is_scored():
    """--no-refine: the depth scored is the encoder-decoder's quarter-resolution one, upsampled
    bilinearly; motion and flow are the same as with refinement."""
    import torch
    from torch.nn import functional as F

    from demon_data import geometry
    from demon_model.networks import DeMoN, Inputs

    torch.manual_seed(0)
    model = DeMoN(0.125).eval()
    rng = np.random.default_rng(0)
    h, w = 64, 96
    K = np.array([[0.89115971 * w, 0, w / 2], [0, 1.18821287 * h, h / 2], [0, 0, 1]])
    items = [{"image1": rng.integers(0, 256, (h, w, 3), dtype=np.uint8),
              "image2": rng.integers(0, 256, (h, w, 3), dtype=np.uint8), "depth1": np.ones((h, w)), "K": K}]
    refined = scoring.predict_arrays(model, items, torch.device("cpu"), iterations=0)
    plain = scoring.predict_arrays(model, items, torch.device("cpu"), iterations=0, refine=False)

    image = lambda n: torch.from_numpy(items[0][n][None]).permute(0, 3, 1, 2).float() / 255  # noqa: E731
    x = Inputs(image("image1"), image("image2"), geometry.normalize_intrinsics(torch.tensor(K[None]).float(), w, h))
    with torch.no_grad():
        inv = F.interpolate(model(x, iterations=0)["depth"][:, None], size=(h, w), mode="bilinear")[0, 0].double()
    expected = torch.where(inv > 0, 1.0 / inv, torch.full_like(inv, math.nan)).numpy()
    assert np.isfinite(expected).any()
    np.testing.assert_allclose(plain[0]["depth"], expected, rtol=1e-6, equal_nan=True)
    assert not np.allclose(refined[0]["depth"], plain[0]["depth"], equal_nan=True)
    np.testing.assert_allclose(plain[0]["R"], refined[0]["R"])
    np.testing.assert_allclose(plain[0]["flow"], refined[0]["flow"])
