"""pair_scores, the scores stored with every rendered pair, against closed-form values."""

import numpy as np

from demon_data.geometry import np as geometry
from demon_data.sample import pair_scores

W, H = 64, 48
K = geometry.demon_intrinsics(W, H)


def _plane(z, sky_rows=0):
    depth = np.full((H, W), z, np.float32)
    depth[:sky_rows] = np.inf
    return depth


def test_sideways_motion_in_front_of_a_wall():
    """Camera 2 moves 0.5 m to the right of camera 1, both facing a wall 4 m away."""
    z, b = 4.0, 0.5
    shift = K[0, 0] * b / z  # pixels the wall moves left in view 2
    scores = pair_scores(_plane(z), _plane(z), K, np.eye(3), np.array([-b, 0.0, 0.0]))
    assert scores["rotation_deg"] == 0.0
    assert abs(scores["visible"] - (W - shift) / W) < 1.0 / W  # the columns that stay inside image 2
    # the angle at each wall point between the rays from the two centres, median over pixels
    xs, ys = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    points = np.stack([(xs - K[0, 2]) / K[0, 0] * z, (ys - K[1, 2]) / K[1, 1] * z, np.full_like(xs, z)], -1)
    to2 = points - np.array([b, 0.0, 0.0])
    cosine = (points * to2).sum(-1) / np.linalg.norm(points, axis=-1) / np.linalg.norm(to2, axis=-1)
    assert abs(scores["triangulation_deg"] - np.degrees(np.median(np.arccos(cosine)))) < 0.01
    assert scores["sky1"] == scores["sky2"] == 0.0


def test_rotation_sky_and_occlusion():
    angle = np.radians(3.0)
    r12 = geometry.angle_axis_to_matrix(np.array([0.0, angle, 0.0]))
    depth1 = _plane(4.0, sky_rows=12)
    scores = pair_scores(depth1, _plane(4.0), K, r12, np.zeros(3))
    assert abs(scores["rotation_deg"] - 3.0) < 1e-6 and scores["triangulation_deg"] == 0.0
    assert scores["sky1"] == 0.25 and scores["sky2"] == 0.0
    # Something 1 m from camera 2 covers its whole view: nothing of the wall is visible.
    assert pair_scores(depth1, _plane(1.0), K, r12, np.zeros(3))["visible"] == 0.0
