"""Filter settings: every threshold in one dataclass, and the two presets.

``paper`` (supplementary C): baseline >= 5 cm, at least 50 % of view 1 visible in view 2, a
photo-consistency criterion; candidates within a frame window of each reference frame. The
paper's criterion is "a high photo-consistency error"; here it is the photometric pose check
(:mod:`demon_data.pairs.alignment`): the rotation by which direct alignment corrects the
stored pose must stay below :data:`POSE_CORRECTION_DEFAULT` degrees. On real video an
absolute error threshold cannot separate correct pairs from pairs a few degrees off (blur,
rolling shutter and depth noise raise the error of correct pairs more than a pose error
does); the absolute criterion remains as ``max_photo_error``. Added here: view 1
needs valid depth on at least half its pixels (visibility is measured over pixels with
depth, so a nearly empty depth map would otherwise pass), and at most ``max_partners``
pairs per reference, drawn at random among the survivors so that a reference does not
flood the set with near-duplicates.

Both presets measure the depth and image criteria on the centre pixel of every 3 x 3 block
of view 1 (``check_stride``), each projected exactly into the full view 2: on 640 x 480
videos this is 7 times faster and changes visibility by at most 0.002 and the photo error
by at most 0.0004 against every pixel (``check_stride=1``).

The depth-consistency check follows the released code at its latest revision
(``check_depth_consistency`` in ``python/depthmotionnet/dataset_tools/view_tools.py``): per
direction, finite depth ratios on at least 40 % of the pixels (``min_depth_finite``, the
SUN3D script's ``min_valid_threshold``) and at least 70 % of those finite ratios consistent
(``min_depth_consistent``); an older revision divided the consistent count by all pixels.
Its nearest-pixel lookup rounds coordinates whose pixel centres lie at +0.5, half a pixel
off, which the shared geometry does not copy.

``released-code`` (lmb-freiburg/demon, ``generate_sun3d_train_datasets.py``): sharp frames
only (variance of the Laplacian, non-maximum suppression over 30 frames); for each sharp
reference not yet used as a partner, later sharp frames in order with a baseline inside one
of six bins, optical axes within 70 degrees, valid depth on half of each view and two-way
depth consistency, until 10 partners are found; every ordered pair inside such a group is
emitted, including partner-to-partner pairs that were never tested against each other.

The thresholds were chosen from measured distributions of correct pairs and of pairs whose
pose was perturbed by a few degrees: :data:`POSE_CORRECTION_DEFAULT` on the real TUM frames
(``bench/filter.py --pose-study``), :data:`PHOTO_ERROR_DEFAULT` on synthetic video
(``bench/filter.py --photo-study``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from demon_data.pairs.criteria import RELEASED_BASELINE_BINS

#: Marks a threshold given as "off" on the command line (None there means "the preset's").
OFF = "off"


def number_or_off(text: str):
    """Command-line type of a threshold: a number, or :data:`OFF` to disable the criterion."""
    import argparse

    if text.lower() == OFF:
        return OFF
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0:  # every threshold is a distance, angle, fraction or error
        raise argparse.ArgumentTypeError(f"expected a number >= 0 or 'off', not {text!r}")
    return value


def count_or_off(text: str):
    """Command-line type of a count that may be turned off: a whole number >= 1, or :data:`OFF`."""
    import argparse

    value = number_or_off(text)
    if value == OFF:
        return OFF
    if value < 1 or not value.is_integer():
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1 or 'off', not {text!r}")
    return int(value)


#: Photo-consistency error threshold (mean |I1 - gain * warp(I2)| on [0, 1], gain-corrected).
#: Measured (``bench/filter.py --photo-study``: three 320 x 240 synthetic videos with sensor
#: noise, exposure changes, JPEG, Kinect-like depth noise and 0.2 degree pose noise, about 170
#: pairs per group): clean pairs p50 0.026, p98 0.046; view 2 rotated by 2 degrees p2 0.034,
#: p50 0.064; by 3 degrees p2 0.045, p50 0.078. At 0.045, 97.6 % of clean pairs are kept and
#: 49 %, 87 %, 97.6 % and 100 % of the pairs perturbed by 1, 2, 3 and 5 degrees dropped.
PHOTO_ERROR_DEFAULT = 0.045

#: Photometric pose check: largest rotation, degrees, by which direct alignment may correct a
#: pair's stored relative pose. Measured (``bench/filter.py --pose-study``, the 227 candidates
#: of the real TUM fr1/rpy frames that pass baseline and visibility, view 2 turned by 1, 2, 4
#: degrees): the halves of the sequence choose 1.5 and 1.2 (halfway between the correct
#: pairs' p95 and the 2-degree pairs' p5); at 1.3, 94.7 % of correct pairs are kept and 47.6,
#: 96.5 and 100 % of the 1, 2, 4-degree ones rejected (each half: >= 91.8 % kept, >= 94.4 %
#: rejected at 2 degrees); on synthetic video with sensor effects 100 % kept, 99.6 % of the
#: 2-degree pairs rejected.
POSE_CORRECTION_DEFAULT = 1.3


def _option(default, text: str, **limits):
    """A setting that the filter commands offer as an option: its --help text and the limits
    checked at parse time (:mod:`demon_data.commands.options`); a criterion that can be
    turned off (``X | None``) takes a number >= 0, a count >= 1, or ``off``."""
    return field(default=default, metadata={"help": text, **limits})


@dataclass(frozen=True)
class FilterSettings:
    """Candidate generation and thresholds; a criterion set to None is off."""

    preset: str = "paper"
    # candidates
    window: int | None = _option(30, "largest frame offset between a reference and a candidate (paper: 30)")
    min_offset: int = _option(1, "smallest frame offset (default 1)", minimum=1)
    stride: int = _option(10, "every N-th usable frame is a reference (paper: 10)", minimum=1)
    max_partners: int = _option(3, "pairs kept per reference (per baseline bin; paper: 3, chosen at random; "
                                   "released-code: 10)", minimum=1)
    partner_choice: str = "random"   # "random" among survivors, or "first" in frame order
    groups: bool = False             # emit every ordered pair inside reference + partners
    sharpness_window: int | None = _option(None, "non-maximum suppression window of the sharp-frame selection, "
                                                 "in frames (released-code: 30)")
    check_stride: int = _option(3, "measure depth and image criteria on every N-th pixel of view 1 in each "
                                   "direction, N odd (default 3; 1 measures every pixel)", minimum=1)
    # pose criteria
    min_baseline: float | None = _option(0.05, "metres (paper: 0.05)")
    max_baseline: float | None = _option(None, "metres (default off)")
    baseline_bins: tuple[tuple[float, float], ...] | None = None
    max_axis_angle: float | None = _option(None, "degrees between the optical axes (released-code: 70)")
    # depth criteria
    min_valid_depth: float | None = _option(0.5, "fraction of pixels with depth (both presets: 0.5)")
    valid_depth_both: bool = False
    min_visibility: float | None = _option(0.5, "fraction of view 1 visible in view 2 (paper: 0.5)")
    depth_ratio: float | None = _option(None, "depth-consistency ratio (released-code: 0.9)")
    min_depth_finite: float = _option(0.4, "fraction of pixels with a finite depth ratio, each way "
                                           "(released-code: 0.4)", minimum=0, maximum=1)
    min_depth_consistent: float = _option(0.7, "fraction of the finite depth ratios within the ratio, each way "
                                               "(released-code: 0.7)", minimum=0, maximum=1)
    # image criteria
    max_pose_correction: float | None = _option(
        POSE_CORRECTION_DEFAULT, "degrees by which photometric alignment may correct the stored relative "
                                 f"rotation (paper: {POSE_CORRECTION_DEFAULT})")
    max_photo_error: float | None = _option(
        None, "absolute photo-consistency criterion, mean |I1 - warped I2| on [0,1] (default off; "
              f"{PHOTO_ERROR_DEFAULT} with --max-pose-correction off: the threshold calibrated on synthetic video, "
              "which filter-colmap uses)")
    gain_correction: bool = _option(True, "fit a gain per pair before the photo-consistency error, for "
                                          "auto-exposure (paper preset: on)")

    def __post_init__(self):
        if self.check_stride < 1 or self.check_stride % 2 == 0:
            raise ValueError(f"check_stride must be odd and >= 1, not {self.check_stride}")
        if self.partner_choice not in ("random", "first"):
            raise ValueError(f"partner_choice must be 'random' or 'first', not {self.partner_choice!r}")
        for name in ("stride", "max_partners", "min_offset"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, not {getattr(self, name)}")

    def replace(self, **changes) -> "FilterSettings":
        """A copy with ``changes`` applied: None keeps a value, :data:`OFF` turns a criterion off."""
        changes = {k: (None if v == OFF else v) for k, v in changes.items() if v is not None}
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["baseline_bins"] = None if self.baseline_bins is None else [
            [lo, None if math.isinf(hi) else hi] for lo, hi in self.baseline_bins]
        return out

    @classmethod
    def from_dict(cls, values: dict) -> "FilterSettings":
        """Inverse of :meth:`as_dict`."""
        values = dict(values)
        if values.get("baseline_bins") is not None:
            values["baseline_bins"] = tuple((lo, float("inf") if hi is None else hi)
                                            for lo, hi in values["baseline_bins"])
        return cls(**values)


PRESETS = {
    "paper": FilterSettings(),
    "released-code": FilterSettings(
        preset="released-code", window=None, stride=1, max_partners=10, partner_choice="first",
        groups=True, sharpness_window=30, min_baseline=None, baseline_bins=RELEASED_BASELINE_BINS,
        max_axis_angle=70.0, min_valid_depth=0.5, valid_depth_both=True, min_visibility=None,
        depth_ratio=0.9, max_photo_error=None, gain_correction=False, max_pose_correction=None),
}


def settings_for(preset: str, **overrides) -> FilterSettings:
    """The named preset with the given thresholds overridden (None leaves the preset's)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose from {sorted(PRESETS)}")
    return PRESETS[preset].replace(**overrides)
