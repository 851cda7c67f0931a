"""The criteria of the pair filters, each declared once (:mod:`demon_data.pairs.declaration`).

In the order they run within a stage; the settings class, its presets and options, the
engine's stages, the rejection table and the stored scores all follow this list. The
measurements are the pure functions of :mod:`demon_data.pairs.criteria`; the functions here
only say which of them a criterion reads and what it compares. ``docs/pair-criteria.md``
shows how to add one.
"""

from __future__ import annotations

import torch

from demon_data.pairs import criteria, judging
from demon_data.pairs.declaration import DEPTH, IMAGES, POSE, POSE_CHECK, VIEWS, Criterion, Setting

#: The preset of the released SUN3D script (``paper`` takes each setting's default).
RELEASED = "released-code"

#: Photo-consistency error threshold (mean |I1 - gain * warp(I2)| on [0, 1], gain-corrected).
#: Measured (``bench/studies/photo.py``: three 320 x 240 synthetic videos with sensor
#: noise, exposure changes, JPEG, Kinect-like depth noise and 0.2 degree pose noise, about 170
#: pairs per group): clean pairs p50 0.026, p98 0.046; view 2 rotated by 2 degrees p2 0.034,
#: p50 0.064; by 3 degrees p2 0.045, p50 0.078. At 0.045, 97.6 % of clean pairs are kept and
#: 49 %, 87 %, 97.6 % and 100 % of the pairs perturbed by 1, 2, 3 and 5 degrees dropped.
PHOTO_ERROR_DEFAULT = 0.045

#: Photometric pose check: largest rotation, degrees, by which direct alignment may correct a
#: pair's stored relative pose. Measured (``bench/studies/pose.py``, the 227 candidates
#: of the real TUM fr1/rpy frames that pass baseline and visibility, view 2 turned by 1, 2, 4
#: degrees): the halves of the sequence choose 1.5 and 1.2 (halfway between the correct
#: pairs' p95 and the 2-degree pairs' p5); at 1.3, 94.7 % of correct pairs are kept and 47.6,
#: 96.5 and 100 % of the 1, 2, 4-degree ones rejected (each half: >= 91.8 % kept, >= 94.4 %
#: rejected at 2 degrees); on synthetic video with sensor effects 100 % kept, 99.6 % of the
#: 2-degree pairs rejected.
POSE_CORRECTION_DEFAULT = 1.3

#: The pose check's own rejections where it cannot judge a pair (:mod:`demon_data.pairs.judging`):
#: ``rejected: pose check cannot judge: <measurement>``; their limits are the measured defaults.
CANNOT_JUDGE = "pose check cannot judge"
LIMITS = judging.DEFAULT_LIMITS


def _baseline(c, s):
    lo, hi = c.bin_range or (s.min_baseline, s.max_baseline)
    distance = c.pose["baseline"]
    passed = None
    if lo is not None:
        passed = distance >= lo
    if hi is not None:
        passed = (distance < hi) if passed is None else passed & (distance < hi)
    return {"baseline": distance}, passed


def _axis_angle(c, s):
    angle = c.pose["axis_angle"]
    return {"axis_angle": angle}, None if s.max_axis_angle is None else angle <= s.max_axis_angle


def _rotation(c, s):
    rotation = c.pose["rotation"]
    return {"rotation": rotation}, None if s.max_rotation is None else rotation <= s.max_rotation


def _judged(s) -> bool:
    """Whether the pose check runs, and with it what says when it cannot judge."""
    return s.max_pose_correction is not None


def _angular_speed(c, s):
    """The faster of the two frames' angular speeds (deg/s; NaN, unknown, passes)."""
    speed = torch.maximum(c.pose["omega1"].norm(dim=1), c.pose["omega2"].norm(dim=1))
    passed = None if s.max_angular_speed is None or not _judged(s) else ~(speed > s.max_angular_speed)
    return {"angular_speed": speed}, passed


def _shutter_skew(c, s):
    """The rolling shutter's disagreement between the pair's rows (degrees), where the readout is known."""
    if s.shutter_readout is None:
        return {}, None
    skew = judging.shutter_skew_deg(c.pose["omega1"], c.pose["omega2"], c.pose["R12"], s.shutter_readout)
    return {"shutter_skew": skew}, None if s.max_shutter_skew is None or not _judged(s) else ~(skew > s.max_shutter_skew)


def _rotation_uncertainty(c, s):
    sd = c.alignment["rotation_sd_deg"]
    return {"rotation_sd": sd}, None if s.max_rotation_sd is None else sd <= s.max_rotation_sd  # NaN fails


def _point_spread(c, s):
    spread = c.alignment["spread"]
    return {"point_spread": spread}, None if s.min_spread is None else spread >= s.min_spread


def _valid_depth(frames, index, role, s):
    """View 1 needs depth on ``min_valid_depth`` of its pixels; view 2 too with ``valid_depth_both``."""
    if role == "candidate" and not s.valid_depth_both:
        return {}, True
    fraction = frames.valid(index)
    name = "valid_depth1" if role == "reference" else "valid_depth2"
    return {name: fraction}, s.min_valid_depth is None or fraction >= s.min_valid_depth


def _visibility(c, s):
    visible = criteria.visibility(c.depth1, c.K1, c.R12, c.t12, c.size, c.K, c.flow)
    return {"visibility": visible}, visible >= s.min_visibility


def _depth_consistency(c, s):
    depth2, K2 = criteria.subgrid(c.depth2, c.K, s.check_stride)
    scores = criteria.depth_consistency_two_way((c.depth1, c.K1, c.depth1_full, c.K), (depth2, K2, c.depth2, c.K),
                                                c.R12, c.t12, s.depth_ratio)
    passed = torch.ones(len(c), dtype=torch.bool)
    for tag in ("12", "21"):
        passed &= (scores[f"depth_finite_{tag}"] >= s.min_depth_finite).cpu()
        passed &= (scores[f"depth_consistent_{tag}"] >= s.min_depth_consistent).cpu()
    return scores, passed


def _photo_consistency(c, s):
    """The photo-consistency error, a score wherever the image stage runs; a criterion with a threshold."""
    error = criteria.photo_consistency(c.image1, c.image2, c.depth1, c.K1, c.R12, c.t12, s.gain_correction, c.K,
                                       c.flow)
    return {"photo_error": error}, None if s.max_photo_error is None else error <= s.max_photo_error  # NaN fails


def _pose_correction(c, s):
    correction = c.alignment["rotation_deg"]
    return {"pose_correction": correction}, correction <= s.max_pose_correction  # NaN (nothing aligned) fails


CRITERIA = (
    Criterion("baseline", POSE, _baseline, always=True, thresholds=2, settings=(
        Setting("min_baseline", float | None, 0.05, "metres (paper: 0.05)", presets={RELEASED: None}),
        Setting("max_baseline", float | None, None, "metres (default off)"))),
    Criterion("axis angle", POSE, _axis_angle, always=True, settings=(
        Setting("max_axis_angle", float | None, None, "degrees between the optical axes (released-code: 70)",
                presets={RELEASED: 70.0}),)),
    Criterion("rotation", POSE, _rotation, always=True, settings=(
        Setting("max_rotation", float | None, judging.MAX_ROTATION_DEFAULT,
                f"degrees of the pair's relative rotation (paper: {judging.MAX_ROTATION_DEFAULT:g}, which 97 percent of "
                "Table 1's RGB-D pairs stay below)", presets={RELEASED: None}),)),
    Criterion(f"{CANNOT_JUDGE}: angular speed", POSE, _angular_speed, settings=(
        Setting("max_angular_speed", float | None, LIMITS.max_angular_speed,
                "deg/s of either frame, from the poses around it, beyond which the pose check does not judge "
                f"(paper: {LIMITS.max_angular_speed:g})", presets={RELEASED: None}),)),
    Criterion(f"{CANNOT_JUDGE}: shutter skew", POSE, _shutter_skew, settings=(
        Setting("max_shutter_skew", float | None, LIMITS.max_shutter_skew,
                "degrees by which a rolling shutter may make a pair's image rows disagree for the pose check to judge "
                f"(paper: {LIMITS.max_shutter_skew:g}; measured where --shutter-readout is given)",
                presets={RELEASED: None}),
        Setting("shutter_readout", float | None, None,
                "seconds from the first image row to the last of the camera's rolling shutter (default unknown: the "
                "skew is not measured; 0 for a global shutter)"))),
    Criterion("valid depth", VIEWS, _valid_depth, always=True, settings=(
        Setting("min_valid_depth", float | None, 0.5, "fraction of pixels with depth (both presets: 0.5)"),
        Setting("valid_depth_both", bool, False, presets={RELEASED: True}))),
    Criterion("visibility", DEPTH, _visibility, settings=(
        Setting("min_visibility", float | None, 0.5, "fraction of view 1 visible in view 2 (paper: 0.5)",
                presets={RELEASED: None}),)),
    Criterion("depth consistency", DEPTH, _depth_consistency, checks_depth2=True, settings=(
        Setting("depth_ratio", float | None, None, "depth-consistency ratio (released-code: 0.9)",
                presets={RELEASED: 0.9}),
        Setting("min_depth_finite", float, 0.4, "fraction of pixels with a finite depth ratio, each way "
                                                "(released-code: 0.4)", limits={"minimum": 0, "maximum": 1}),
        Setting("min_depth_consistent", float, 0.7, "fraction of the finite depth ratios within the ratio, each "
                                                    "way (released-code: 0.7)", limits={"minimum": 0, "maximum": 1}))),
    Criterion("photo consistency", IMAGES, _photo_consistency, always=True, settings=(
        Setting("max_photo_error", float | None, None,
                "absolute photo-consistency criterion, mean |I1 - warped I2| on [0,1] (default off; "
                f"{PHOTO_ERROR_DEFAULT} with --max-pose-correction off: the threshold calibrated on synthetic "
                "video, which filter-colmap uses)"),
        Setting("gain_correction", bool, True, "fit a gain per pair before the photo-consistency error, for "
                                               "auto-exposure (paper preset: on)", presets={RELEASED: False}))),
    Criterion(f"{CANNOT_JUDGE}: rotation uncertainty", POSE_CHECK, _rotation_uncertainty, settings=(
        Setting("max_rotation_sd", float | None, LIMITS.max_rotation_sd,
                "degrees: the alignment's rotation uncertainty (its normal equations) beyond which the pose check "
                f"does not judge (paper: {LIMITS.max_rotation_sd:g})", presets={RELEASED: None}),)),
    Criterion(f"{CANNOT_JUDGE}: point spread", POSE_CHECK, _point_spread, settings=(
        Setting("min_spread", float | None, LIMITS.min_spread,
                "share of a 4 x 4 grid over view 1 holding aligned points, below which the pose check does not "
                f"judge (paper: {LIMITS.min_spread:g})", presets={RELEASED: None}, limits={"maximum": 1}),)),
    Criterion("pose correction", POSE_CHECK, _pose_correction, settings=(
        Setting("max_pose_correction", float | None, POSE_CORRECTION_DEFAULT,
                "degrees by which photometric alignment may correct the stored relative rotation "
                f"(paper: {POSE_CORRECTION_DEFAULT})", presets={RELEASED: None}),)),
)
