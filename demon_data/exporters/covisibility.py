"""The pairs of a sample's views that a pair list holds, each with its covisibility: the score
its writer stored, else measured from the two views' depth and poses. A scene gives the pairs
its record admits, scored by its ``covisibility`` matrix (docs/export-dust3r.md)."""

from __future__ import annotations

import math
from typing import NamedTuple

from ..geometry import np as geometry
from ..sample import Sample, View

#: The score names a writer stores covisibility under (docs/conventions.md): ``visible``
#: (the renderers' ``pair_scores``), ``visibility`` (the video filters' criterion).
SCORE_NAMES = ("visible", "visibility")


class Pair(NamedTuple):
    """Views ``first`` and ``second`` (1-based) of a sample, the fraction of ``first``'s
    valid depth visible in ``second`` (``covisibility``), and whether it is the stored score."""

    first: int
    second: int
    covisibility: float
    stored: bool


def sample_pairs(sample: Sample, measure: bool = False) -> list[Pair]:
    """The key view with each source view, in view order (docs/conventions.md, reading as
    pairs), each with its stored covisibility, else (or with ``measure``) the measured one; a
    scene's admitted pairs instead (:func:`scene_pairs`)."""
    if sample.scene_record is not None:
        return scene_pairs(sample, measure)
    return [_pair(sample, sample.keyview, number, measure) for number in sample.source_numbers]


def scene_pairs(sample: Sample, measure: bool = False) -> list[Pair]:
    """The ordered pairs a scene admits (verdict ``kept``, row by row:
    :meth:`demon_data.scene_record.SceneRecord.admitted`), each with its ``covisibility`` entry, else (or with ``measure``) measured. Not its
    ``visibility``: that is the pair filter's score on the source frames, without the occlusion
    test; ``covisibility`` is the one measured on the stored views, occlusion-tested."""
    pairs = []
    for i, j, scores in sample.scene_record.admitted():
        stored = None if measure else scores.get("covisibility")
        covisibility = measured_covisibility(sample.views[i], sample.views[j]) if stored is None else stored
        pairs.append(Pair(i + 1, j + 1, covisibility, stored is not None))
    return pairs


def _pair(sample: Sample, first: int, second: int, measure: bool) -> Pair:
    stored = None if measure else stored_covisibility(sample, second)
    if stored is not None:
        return Pair(first, second, stored, True)
    views = sample.views
    return Pair(first, second, measured_covisibility(views[first - 1], views[second - 1]), False)


def stored_covisibility(sample: Sample, number: int) -> float | None:
    """The covisibility its writer stored for the key view and source view ``number`` (the
    sample's scores updated with the view's, as :meth:`Sample.pair` merges them), or None."""
    scores = {**sample.scores, **sample.views[number - 1].scores}
    for name in SCORE_NAMES:
        value = scores.get(name)
        if isinstance(value, (int, float)) and math.isfinite(value):
            return float(value)
    return None


def measured_covisibility(first: View, second: View) -> float:
    """The visibility criterion of ``pair_scores``, occlusion-tested with ``second``'s depth:
    the share of ``first``'s pixels with depth whose point lies in front of ``second``, inside
    its image and not hidden there."""
    R12, t12 = geometry.relative_motion(first.R, first.t, second.R, second.t)
    return float(geometry.visible_fraction(first.depth, first.K, R12, t12, second.depth.shape, k2=second.K,
                                           depth2=second.depth))
