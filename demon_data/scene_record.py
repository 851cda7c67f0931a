"""What a scene record adds to a format-2 sample: every ordered pair of its views measured,
and the frames its writer did not trust (docs/conventions.md, "A scene"; docs/scenes.md).

A scene is a format-2 sample whose ``meta.json`` also holds ``measurements``: one K x K
matrix per measurement of :data:`MEASUREMENTS` (row ``i``, column ``j``: view ``i + 1`` as
view 1 of the pair, view ``j + 1`` as view 2; null on the diagonal and where not measured),
the ``verdict`` matrix (``kept``, or the pair filter's criterion that rejected the pair) and
``untrusted``: the frames inside the stretch that the writer left out, each with its reason.
Declared once here: :class:`demon_data.sample.Sample` encodes and reads it, ``verify``
checks it (:func:`problems`), and reading a scene as pairs takes the pairs it admits
(:meth:`SceneRecord.admitted`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

#: Digits a measurement is stored with (enough for any threshold, a third of the JSON).
DIGITS = 6
KEPT = "kept"
#: The fewest views a scene holds (a pair), and the most: a scene's views are held decoded while
#: its K(K-1) ordered pairs are measured (docs/scenes.md: memory and time at 32), and its
#: meta.json holds K x K matrices; the multi-view trainers draw up to 24 views a step.
MIN_VIEWS, MAX_VIEWS = 2, 32
#: Degrees of turn that make a frame no near-duplicate however little it moved (``--scene-min-rotation``).
MIN_ROTATION = 5.0
VERDICT = "verdict"


@dataclasses.dataclass(frozen=True)
class Measurement:
    """A K x K matrix of ``meta.json`` ``measurements``: its name (the pair filter's score name
    where the filter measures it), the range a measured value lies in, and what it is."""

    name: str
    low: float
    high: float
    meaning: str


#: The measurements of every ordered pair, in the order ``meta.json`` lists them.
MEASUREMENTS = (
    Measurement("covisibility", 0.0, 1.0, "share of view i's valid depth inside view j and agreeing with j's depth "
                                          "(occlusion tested), on the stored views"),
    Measurement("visibility", 0.0, 1.0, "the pair filter's visibility score, on the source frames as it measures it"),
    Measurement("baseline", 0.0, math.inf, "distance between the camera centres, in the unit of t"),
    Measurement("rotation", 0.0, 180.0, "angle of the relative rotation, degrees"),
    Measurement("pose_correction", 0.0, math.inf, "the photometric pose check's correction, degrees; null where "
                                                  "the check did not run"),
)
NAMES = tuple(measurement.name for measurement in MEASUREMENTS)


def _stored(value: float):
    return None if not np.isfinite(value) else round(float(value), DIGITS)


@dataclasses.dataclass
class SceneRecord:
    """The measurements of a scene of ``K`` views: ``matrices`` maps each name of
    :data:`NAMES` to a ``[K, K]`` float64 array (NaN: null), ``verdict`` is K lists of K
    (None on the diagonal) and ``untrusted`` a list of ``{"frame", "reason"}``."""

    matrices: dict[str, np.ndarray]
    verdict: list[list[str | None]]
    untrusted: list[dict[str, str]] = dataclasses.field(default_factory=list)

    @property
    def count(self) -> int:
        return len(self.verdict)

    def meta(self) -> dict[str, Any]:
        """The ``meta.json`` entries: ``measurements`` (with ``verdict``) and ``untrusted``."""
        measurements = {name: [[_stored(value) for value in row] for row in self.matrices[name]] for name in NAMES}
        return {"measurements": {**measurements, VERDICT: [list(row) for row in self.verdict]},
                "untrusted": [dict(entry) for entry in self.untrusted]}

    @classmethod
    def from_meta(cls, meta: dict) -> "SceneRecord | None":
        """The record of a decoded ``meta.json``; None for a sample that is not a scene."""
        measurements = meta.get("measurements")
        if measurements is None:
            return None
        matrices = {name: np.array([[np.nan if v is None else v for v in row] for row in measurements[name]],
                                   np.float64) for name in NAMES}
        return cls(matrices, [list(row) for row in measurements[VERDICT]], list(meta.get("untrusted", [])))

    def admitted(self) -> list[tuple[int, int, dict[str, Any]]]:
        """The ordered pairs a scene reads as (0-based ``i``, ``j``, their scores): those whose
        verdict is ``kept``, row by row; the scores are the pair's measured values by name."""
        pairs = []
        for i, row in enumerate(self.verdict):
            for j, verdict in enumerate(row):
                if verdict == KEPT:
                    scores = {name: float(self.matrices[name][i, j]) for name in NAMES
                              if np.isfinite(self.matrices[name][i, j])}
                    pairs.append((i, j, scores))
        return pairs


def problems(meta: dict, members: set[str]) -> list[str]:
    """Everything wrong with a scene's ``measurements`` and ``untrusted`` (``members``: the
    record's member names without extension, ``depth2``, ...); empty where it is no scene."""
    measurements = meta.get("measurements")
    if measurements is None:
        return []
    count = len(meta.get("views", []))
    if not isinstance(measurements, dict):
        return ["measurements must be an object"]
    found = [f"measurements lack {name}" for name in (*NAMES, VERDICT) if name not in measurements]
    if found:
        return found
    for measurement in MEASUREMENTS:
        found += _matrix_problems(measurement.name, measurements[measurement.name], count,
                                  lambda v, m=measurement: isinstance(v, (int, float)) and not isinstance(v, bool)
                                  and m.low <= v <= m.high, f"a number in [{measurement.low:g}, {measurement.high:g}]")
    found += _matrix_problems(VERDICT, measurements[VERDICT], count, lambda v: isinstance(v, str), "a string")
    if not found:
        found += _depth_problems(measurements, count, members)
    return found + _untrusted_problems(meta)


def _matrix_problems(name: str, matrix, count: int, valid, described: str) -> list[str]:
    """A K x K list of lists, null on the diagonal, every other entry null or ``valid``."""
    if not (isinstance(matrix, list) and len(matrix) == count
            and all(isinstance(row, list) and len(row) == count for row in matrix)):
        return [f"measurements {name} is not {count} x {count} (one row and column per view)"]
    found = []
    for i, row in enumerate(matrix):
        if row[i] is not None:
            found.append(f"measurements {name}[{i}][{i}] is not null (the diagonal)")
        bad = [j for j, value in enumerate(row) if j != i and value is not None and not valid(value)]
        if bad:
            found.append(f"measurements {name}[{i}][{bad[0]}] is not {described}")
    return found


def _depth_problems(measurements: dict, count: int, members: set[str]) -> list[str]:
    """Covisibility of a pair is measured from both views' depth: the record stores both."""
    measured = {number for i, row in enumerate(measurements["covisibility"]) for j, value in enumerate(row)
                if value is not None for number in (i + 1, j + 1)}
    missing = sorted(number for number in measured if f"depth{number}" not in members)
    return [f"covisibility measured for views {missing} without their depth"] if missing else []


def _untrusted_problems(meta: dict) -> list[str]:
    entries = meta.get("untrusted")
    if not isinstance(entries, list) or not all(
            isinstance(entry, dict) and set(entry) == {"frame", "reason"} and all(isinstance(v, str)
                                                                                  for v in entry.values())
            for entry in entries):
        return ["untrusted must be a list of {frame, reason} strings"]
    views = set(meta.get("frames", []))
    both = sorted(entry["frame"] for entry in entries if entry["frame"] in views)
    return [f"untrusted frames are views too: {both}"] if both else []
