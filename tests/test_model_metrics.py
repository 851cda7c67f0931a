import math

import numpy as np
import pytest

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
