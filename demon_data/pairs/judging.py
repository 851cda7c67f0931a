"""Whether the photometric pose check can judge a pair: measurements first, then the decision.

The pose check (:mod:`demon_data.pairs.alignment`) trusts that a correct stored pose is a
minimum of the photometric error. That holds when the two images each match one global pose
and the alignment is well determined. It fails, and the check then separates nothing, when

- the camera turns fast: a rolling shutter exposes the rows at different poses, motion blur
  smears the image along the motion, and the camera-to-motion-capture time offset turns into
  a rotation error; all grow with the frames' angular velocity, which the poses around a frame
  tell (:func:`angular_velocity_deg`; :func:`shutter_skew_deg` for a camera whose rolling
  shutter's readout time is known);
- the alignment has too little to hold on to: few well-textured points, all in one part of
  the image, or normal equations that leave the rotation poorly determined
  (``rotation_sd_deg``, ``condition`` and ``spread`` from
  :func:`~demon_data.pairs.alignment.photometric_correction`);
- the pair turns by a lot: the overlap shrinks and the views differ by more than the few
  Gauss-Newton steps pull back.

:func:`judgement` turns these measurements into a decision per pair: ``None`` where the check
can judge it, else the first limit it exceeds. The filters reject such pairs under their own
reason (``pose check cannot judge``): a pair that cannot be verified is not kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


DEGREES = 180.0 / np.pi

#: Largest rotation of a kept pair, degrees (the video filters' default; filter-colmap has none:
#: Table 1's MVS row turns by 34.3 +- 24.7 deg). The paper's Table 1 RGB-D row (rotation
#: 10.4 +- 8.3 deg) as a Gamma distribution puts 97 % of its pairs below 30 deg, the SUN3D row
#: (10.6 +- 7.5) 98 %; a recording turning fast reaches the 5 cm baseline only across larger rotations, and
#: without a limit a set of them is nothing like the paper's (35-65 deg on TUM fr1/rpy's fast
#: part). A limit rather than sampling partners to follow Table 1: such sampling needs spare
#: candidates at every rotation, and fast recordings have them at large rotations only.
MAX_ROTATION_DEFAULT = 30.0


def angular_velocity_deg(R: np.ndarray, timestamps: np.ndarray) -> np.ndarray:
    """Angular velocity ``[N, 3]``, degrees per second in each camera's own frame, of every frame
    of a video from its world-to-camera rotations ``R [N, 3, 3]`` and ``timestamps [N]``
    (seconds): of the turns from the frame before and to the frame after it, over their time
    apart, the slower one (one wrong neighbouring pose does not make a frame fast; at the ends
    the one there is; NaN where a video has one frame, frames share a time, a frame has no time
    (NaN: the recording gives none) or a pose around the frame is not finite)."""
    from scipy.spatial.transform import Rotation

    R, timestamps = np.array(R, np.float64), np.asarray(timestamps, np.float64)
    count = len(R)
    if count < 2:
        return np.full((count, 3), np.nan)
    finite = np.isfinite(R).all((1, 2))
    R[~finite] = np.eye(3)  # a pose that is not known: the steps to and from it are NaN below
    turn = Rotation.from_matrix(R[1:] @ np.transpose(R[:-1], (0, 2, 1))).as_rotvec() * DEGREES
    elapsed = np.diff(timestamps)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        steps = np.where((elapsed > 0) & finite[1:, None] & finite[:-1, None], turn / elapsed, np.nan)
    before, after = np.vstack([steps[:1], steps]), np.vstack([steps, steps[-1:]])
    slower = np.linalg.norm(before, axis=1) <= np.linalg.norm(after, axis=1)
    omega = np.where(slower[:, None], before, after)
    return np.where(np.isnan(before).any(1, keepdims=True) | np.isnan(after).any(1, keepdims=True), np.nan, omega)


def shutter_skew_deg(omega1, omega2, R12, readout: float) -> torch.Tensor:
    """Largest disagreement ``[B]``, degrees, between the relative poses of a pair's upper and
    lower image rows under a rolling shutter that takes ``readout`` seconds from the first row to
    the last: rows ``d`` seconds off the frame's time see ``exp(w2 d) R12 exp(-w1 d)``, which is
    ``R12`` turned by ``|w2 - R12 w1| d``, and ``d`` reaches ``readout / 2``. ``omega1``,
    ``omega2``: :func:`angular_velocity_deg` of the two frames ``[B, 3]``; ``R12 [B, 3, 3]``."""
    omega1, omega2 = (torch.as_tensor(w, dtype=torch.float64) for w in (omega1, omega2))
    carried = torch.einsum("bij,bj->bi", torch.as_tensor(R12, dtype=torch.float64), omega1)
    return (omega2 - carried).norm(dim=-1) * readout / 2


@dataclass(frozen=True)
class JudgeLimits:
    """Where the pose check stops judging (None: that measurement is not used)."""

    max_angular_speed: float | None = None  # degrees per second, of either frame
    max_shutter_skew: float | None = None  # degrees (:func:`shutter_skew_deg`)
    max_rotation_sd: float | None = None  # degrees: the alignment's rotation uncertainty
    min_spread: float | None = None  # share of a 4 x 4 grid over image 1 holding aligned points


#: The filters' defaults, measured by ``bench/studies/judge.py``: the speed, uncertainty
#: and spread limits chosen on 200 real TUM fr1/rpy frames (the judge study's table in docs/writers.md; the
#: fastest frame they hold; the correct pairs' 99th percentile of the uncertainty and 1st of
#: the spread), the skew on synthetic sensor video (which knows its readout); reported on the
#: faster part of the recording (``tum-fast``) and on other synthetic videos (docs/writers.md).
DEFAULT_LIMITS = JudgeLimits(max_angular_speed=90.0, max_shutter_skew=1.3, max_rotation_sd=0.12, min_spread=0.375)


def judgement(limits: JudgeLimits, speed1, speed2, skew, rotation_sd, spread) -> list[str | None]:
    """Per pair, None where the pose check can judge it, else the measurement that says it
    cannot (``angular speed``, ``shutter skew``, ``rotation uncertainty``, ``point spread``).
    Speeds and skews that are unknown (NaN) do not count against a pair; an unknown uncertainty
    or spread (nothing aligned) does."""
    out = []
    values = (np.asarray(v, np.float64) for v in (speed1, speed2, skew, rotation_sd, spread))
    for a, b, tilt, sd, share in zip(*values):
        if limits.max_angular_speed is not None and np.nanmax([a, b, -np.inf]) > limits.max_angular_speed:
            out.append("angular speed")
        elif limits.max_shutter_skew is not None and tilt > limits.max_shutter_skew:
            out.append("shutter skew")
        elif limits.max_rotation_sd is not None and not sd <= limits.max_rotation_sd:
            out.append("rotation uncertainty")
        elif limits.min_spread is not None and not share >= limits.min_spread:
            out.append("point spread")
        else:
            out.append(None)
    return out
