"""Limits on the stored measurements of a scene's pairs: which ordered pairs a train-time
sampler may draw (docs/scenes.md, "Views drawn at training time").

The limits are the pair filter's criteria by their setting names (``min_baseline``,
``max_baseline``, ``max_rotation``, ``min_visibility``, ``max_pose_correction``), compared as the
filter compares them (:mod:`demon_data.pairs.registry`), plus ``min_covisibility`` and
``max_covisibility`` on the stored views. A preset takes the filter preset's values of those
settings. ``verdict`` (on by default) also asks for the writer's verdict ``kept``: it holds the
criteria a scene stores no measurement of (valid depth, angular speed, depth consistency, the
pose check's own limits). A measurement that is null (not measured) fails a limit on it, as a
NaN fails the filter's criterion.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from demon_data.errors import InputError
from demon_data.pairs.presets import settings_for
from demon_data.scene_record import KEPT, SceneRecord

#: ``(limit, measurement, comparison)`` in the order a shortfall is reported.
LIMITS = (
    ("min_baseline", "baseline", np.greater_equal),
    ("max_baseline", "baseline", np.less),
    ("max_rotation", "rotation", np.less_equal),
    ("min_visibility", "visibility", np.greater_equal),
    ("max_pose_correction", "pose_correction", np.less_equal),
    ("min_covisibility", "covisibility", np.greater_equal),
    ("max_covisibility", "covisibility", np.less_equal),
)
#: The limits a filter preset sets (its settings of the same names).
FROM_FILTER = tuple(name for name, _, _ in LIMITS if not name.endswith("covisibility"))


@dataclasses.dataclass(frozen=True)
class ViewLimits:
    """Each limit a number or None (off); ``verdict``: only pairs the writer kept."""

    min_baseline: float | None = None
    max_baseline: float | None = None
    max_rotation: float | None = None
    min_visibility: float | None = None
    max_pose_correction: float | None = None
    min_covisibility: float | None = None
    max_covisibility: float | None = None
    verdict: bool = True

    @classmethod
    def from_preset(cls, preset: str, **changes) -> "ViewLimits":
        """The filter preset's values of :data:`FROM_FILTER`, with ``changes`` applied."""
        try:
            settings = settings_for(preset)
        except ValueError as error:
            raise InputError(str(error)) from None
        return dataclasses.replace(cls(**{name: getattr(settings, name) for name in FROM_FILTER}), **changes)

    @classmethod
    def parse(cls, preset: str | None, items: list[str] | tuple[str, ...]) -> "ViewLimits":
        """``--view-preset`` and ``--view-limit NAME=VALUE`` (VALUE a number or ``off``) as limits."""
        changes = {}
        for item in items:
            name, _, value = item.partition("=")
            if name not in {field.name for field in dataclasses.fields(cls)} or not value:
                raise InputError(f"--view-limit {item}: expected NAME=VALUE, NAME one of "
                                 f"{', '.join(f.name for f in dataclasses.fields(cls))}")
            changes[name] = _value(name, value, item)
        return cls.from_preset(preset, **changes) if preset else cls(**changes)

    def steps(self, record: SceneRecord):
        """``(limit, [K, K] bool matrix of the pairs it admits)`` for each limit that is on."""
        if self.verdict:
            yield "verdict", np.array([[v == KEPT for v in row] for row in record.verdict], bool)
        for name, measurement, compare in LIMITS:
            threshold = getattr(self, name)
            if threshold is not None:
                with np.errstate(invalid="ignore"):
                    yield name, compare(record.matrices[measurement], threshold)  # NaN compares false

    def admitted(self, record: SceneRecord) -> np.ndarray:
        """The ``[K, K]`` bool matrix of the ordered pairs (row: key view) every limit admits."""
        admits = ~np.eye(record.count, dtype=bool)
        for _, passed in self.steps(record):
            admits &= passed
        return admits

    def shortfall(self, records: list[SceneRecord]) -> str:
        """Which limit, applied in turn, leaves no pair of ``records``, and how many it left."""
        left = [~np.eye(record.count, dtype=bool) for record in records]
        count = sum(int(m.sum()) for m in left)
        for position, name in enumerate(_names(self)):
            before = count
            left = [m & dict(self.steps(r))[name] for m, r in zip(left, records)]
            count = sum(int(m.sum()) for m in left)
            if count == 0:
                shown = "verdict kept" if name == "verdict" else f"{name} {getattr(self, name):g}"
                return f"{shown} leaves 0 of the {before} ordered pairs the limits before it admit"
        return f"the limits admit {count} ordered pairs"


def _names(limits: ViewLimits) -> list[str]:
    return (["verdict"] if limits.verdict else []) + [n for n, _, _ in LIMITS if getattr(limits, n) is not None]


def _value(name: str, value: str, item: str):
    if name == "verdict":
        if value not in ("on", "off"):
            raise InputError(f"--view-limit {item}: verdict is on or off")
        return value == "on"
    if value == "off":
        return None
    try:
        number = float(value)
    except ValueError:
        number = -1.0
    if not number >= 0:
        raise InputError(f"--view-limit {item}: expected a number >= 0 or 'off'")
    return number
