"""Filter settings: one dataclass with the candidate settings and every declared criterion's
settings (:mod:`demon_data.pairs.registry`), and the two presets.

:class:`FilterSettings` writes each field out; its default, help text, limits and preset values
are the field's declaration (:data:`CANDIDATE_SETTINGS` or a criterion's ``settings``), and
``tests/test_filters_settings.py`` checks that the fields are exactly the declared settings.
A threshold that is None (:data:`OFF`) turns its criterion off.

``paper`` (supplementary C): baseline >= 5 cm, at least 50 % of view 1 visible in view 2, a
photo-consistency criterion; candidates within a frame window of each reference frame. The
paper's criterion is "a high photo-consistency error"; here it is the photometric pose check
(:mod:`demon_data.pairs.alignment`): the rotation by which direct alignment corrects the
stored pose must stay below :data:`~demon_data.pairs.registry.POSE_CORRECTION_DEFAULT` degrees. On real video an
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
pose was perturbed by a few degrees: ``registry.POSE_CORRECTION_DEFAULT`` on the real TUM
frames (``bench/studies/pose.py``), ``registry.PHOTO_ERROR_DEFAULT`` on synthetic video
(``bench/studies/photo.py``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

from demon_data.pairs.criteria import RELEASED_BASELINE_BINS
from demon_data.pairs.declaration import Criterion, Setting
from demon_data.pairs.registry import CRITERIA, RELEASED

#: The value of a threshold that is off (``off`` on the command line).
OFF = None


def number_or_off(text: str):
    """Command-line type of a threshold: a number, or ``off`` (:data:`OFF`) to disable the criterion."""
    import argparse

    if text.lower() == "off":
        return OFF
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0:  # every threshold is a distance, angle, fraction or error
        raise argparse.ArgumentTypeError(f"expected a number >= 0 or 'off', not {text!r}")
    return value


def count_or_off(text: str):
    """Command-line type of a count that may be turned off: a whole number >= 1, or ``off`` (:data:`OFF`)."""
    import argparse

    value = number_or_off(text)
    if value is OFF:
        return OFF
    if value < 1 or not value.is_integer():
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1 or 'off', not {text!r}")
    return int(value)


#: How candidates are generated and partners chosen, before any criterion.
CANDIDATE_SETTINGS = (
    Setting("preset", str, "paper"),
    Setting("window", int | None, 30, "largest frame offset between a reference and a candidate (paper: 30)",
            presets={RELEASED: None}),
    Setting("min_offset", int, 1, "smallest frame offset (default 1)", limits={"minimum": 1}),
    Setting("stride", int, 10, "every N-th usable frame is a reference (paper: 10)", presets={RELEASED: 1},
            limits={"minimum": 1}),
    Setting("max_partners", int, 3, "pairs kept per reference (per baseline bin; paper: 3, chosen at random; "
                                    "released-code: 10)", presets={RELEASED: 10}, limits={"minimum": 1}),
    Setting("partner_choice", str, "random", presets={RELEASED: "first"}),  # among survivors, or in frame order
    Setting("groups", bool, False, presets={RELEASED: True}),  # every ordered pair inside reference + partners
    Setting("sharpness_window", int | None, None, "non-maximum suppression window of the sharp-frame selection, "
                                                  "in frames (released-code: 30)", presets={RELEASED: 30}),
    Setting("check_stride", int, 3, "measure depth and image criteria on every N-th pixel of view 1 in each "
                                    "direction, N odd (default 3; 1 measures every pixel)", limits={"minimum": 1}),
    Setting("baseline_bins", tuple[tuple[float, float], ...] | None, None, presets={RELEASED: RELEASED_BASELINE_BINS}),
)


def declared_settings(criteria) -> tuple[Setting, ...]:
    """:data:`CANDIDATE_SETTINGS`, then the settings of each criterion of ``criteria``, in order:
    the fields of a settings class of those criteria."""
    settings = CANDIDATE_SETTINGS + tuple(s for criterion in criteria for s in criterion.settings)
    names = [s.name for s in settings]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"settings declared twice: {', '.join(repeated)}")
    return settings


_DECLARED = {s.name: s for s in declared_settings(CRITERIA)}


def _declared(name: str):
    """The dataclass field of the declared setting ``name``: its default, help text and limits."""
    return _DECLARED[name].dataclass_field()


@dataclasses.dataclass(frozen=True)
class FilterSettings:
    """Candidate generation and thresholds; a criterion whose thresholds are None is off.

    A settings class for more criteria derives from this one, sets ``CRITERIA`` and adds their
    settings as fields (``tests/test_filters_declared.py``)."""

    #: The criteria the engine runs under these settings, in order.
    CRITERIA: ClassVar[tuple[Criterion, ...]] = CRITERIA

    # How candidates are generated (CANDIDATE_SETTINGS)
    preset: str = _declared("preset")
    window: int | None = _declared("window")
    min_offset: int = _declared("min_offset")
    stride: int = _declared("stride")
    max_partners: int = _declared("max_partners")
    partner_choice: str = _declared("partner_choice")
    groups: bool = _declared("groups")
    sharpness_window: int | None = _declared("sharpness_window")
    check_stride: int = _declared("check_stride")
    baseline_bins: tuple[tuple[float, float], ...] | None = _declared("baseline_bins")
    # The criteria's settings (registry.CRITERIA), in the registry's order
    min_baseline: float | None = _declared("min_baseline")
    max_baseline: float | None = _declared("max_baseline")
    max_axis_angle: float | None = _declared("max_axis_angle")
    max_rotation: float | None = _declared("max_rotation")
    max_angular_speed: float | None = _declared("max_angular_speed")
    max_shutter_skew: float | None = _declared("max_shutter_skew")
    shutter_readout: float | None = _declared("shutter_readout")
    min_valid_depth: float | None = _declared("min_valid_depth")
    valid_depth_both: bool = _declared("valid_depth_both")
    min_visibility: float | None = _declared("min_visibility")
    depth_ratio: float | None = _declared("depth_ratio")
    min_depth_finite: float = _declared("min_depth_finite")
    min_depth_consistent: float = _declared("min_depth_consistent")
    max_photo_error: float | None = _declared("max_photo_error")
    gain_correction: bool = _declared("gain_correction")
    max_rotation_sd: float | None = _declared("max_rotation_sd")
    min_spread: float | None = _declared("min_spread")
    max_pose_correction: float | None = _declared("max_pose_correction")

    def __post_init__(self):
        if self.check_stride < 1 or self.check_stride % 2 == 0:
            raise ValueError(f"check_stride must be odd and >= 1, not {self.check_stride}")
        if self.partner_choice not in ("random", "first"):
            raise ValueError(f"partner_choice must be 'random' or 'first', not {self.partner_choice!r}")
        for name in ("stride", "max_partners", "min_offset"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, not {getattr(self, name)}")
        for setting in declared_settings(self.CRITERIA):
            value = getattr(self, setting.name)
            if setting.kind == float | None and not (value is OFF or isinstance(value, (int, float))):
                raise ValueError(f"{setting.name} must be a number or OFF (None), not {value!r}")

    def replace(self, **changes):
        """A copy with ``changes`` applied (a threshold set to :data:`OFF` turns its criterion off)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["baseline_bins"] = None if self.baseline_bins is None else [
            [lo, None if math.isinf(hi) else hi] for lo, hi in self.baseline_bins]
        return out

    @classmethod
    def from_dict(cls, values: dict):
        """Inverse of :meth:`as_dict`."""
        values = dict(values)
        if values.get("baseline_bins") is not None:
            values["baseline_bins"] = tuple((lo, float("inf") if hi is None else hi)
                                            for lo, hi in values["baseline_bins"])
        return cls(**values)

    def checks_depth2(self) -> bool:
        """Whether a criterion that is on reads view 2's depth (a kept pair then stores it)."""
        return any(c.checks_depth2 and c.on(self) for c in self.CRITERIA)


def presets(cls) -> dict:
    """``paper`` (every setting's default) and each preset a setting of ``cls`` names."""
    declared = declared_settings(cls.CRITERIA)
    names = ["paper"] + sorted({preset for s in declared for preset in s.presets})
    return {preset: cls(**{s.name: s.presets[preset] for s in declared if preset in s.presets},
                        **({} if preset == "paper" else {"preset": preset})) for preset in names}


PRESETS = presets(FilterSettings)


def settings_for(preset: str, **changes):
    """The named preset with ``changes`` applied (a threshold set to :data:`OFF` turns its criterion off)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose from {sorted(PRESETS)}")
    return PRESETS[preset].replace(**changes)
