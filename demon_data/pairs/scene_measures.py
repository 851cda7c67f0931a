"""Every ordered pair of a scene's views measured (:mod:`demon_data.scene_record`).

Row by row (view ``i`` as view 1, every other view as view 2), ``BATCH`` pairs at a time, so a
scene's memory is its decoded frames and one batch whatever K is:

- ``baseline``, ``rotation``: the filter's pose measures (:meth:`SequenceFilter.pose_scores`);
- ``visibility``: the filter's visibility criterion as the filter measures it, on the source
  frames at its ``check_stride`` without the occlusion test, so a pair the pair filter keeps
  has the same score here;
- ``covisibility``: on the stored views (their size and K, what a trainer reads), every pixel,
  occlusion tested against view j's stored depth (``geometry.visible_fraction`` with ``depth2``);
- ``verdict`` and ``pose_correction``: the filter's criteria run on the row as candidates
  (:meth:`SequenceFilter.partners`, no partner limit): each pair's first failing criterion or
  ``kept``, and the photometric pose check's correction on every pair that reaches it (the
  pairs that pass every cheaper criterion: where the pair filter would run it), null elsewhere
  and where the settings turn the check off.

A rendered scene (:func:`measure_rendered`) has no pair filter and no source frames beside its
views: its depth and motion are exact, ``visibility`` is the same share as ``covisibility``
without the occlusion test, ``pose_correction`` is null, and the verdict is the renderer's own
visibility check (occlusion tested) on the stored views.
"""

from __future__ import annotations

import numpy as np
import torch

from demon_data import geometry
from demon_data.pairs import criteria
from demon_data.pairs.engine import SequenceFilter
from demon_data.sample import View
from demon_data.scene_record import KEPT, NAMES

#: Pairs measured at once.
BATCH = 8
#: What a scene writer counts of its scenes, in the order the summary prints them.
SCENES, VIEWS, LARGEST, MEASURED, POSE_CHECKED, UNTRUSTED = COUNTERS = (
    "scenes", "scene views", "largest scene views", "scene pairs measured", "scene pairs pose-checked",
    "untrusted frames in scenes")


def _chunks(items: list[int]):
    for start in range(0, len(items), BATCH):
        yield list(range(start, min(start + BATCH, len(items))))


def _visibility(engine: SequenceFilter, index: int, others: list[int], pose: dict) -> list[float]:
    """The filter's visibility of frame ``index`` in each of ``others`` (its ``pose`` scores)."""
    depth = engine.frames.get(index).depth_t
    values = []
    for rows in _chunks(others):
        K = engine.K.expand(len(rows), 3, 3)
        depth1, K1 = criteria.subgrid(depth.expand(len(rows), *depth.shape), K, engine.settings.check_stride)
        R12 = pose["R12"][rows].to(engine.K.device, torch.float32)
        t12 = pose["t12"][rows].to(engine.K.device, torch.float32)
        values += criteria.visibility(depth1, K1, R12, t12, tuple(depth.shape), K).tolist()
    return values


def _tensor(array) -> torch.Tensor:
    return torch.from_numpy(np.asarray(array, np.float64))


def _covisibility(views: list[View], i: int, others: list[int], occlusion: bool = True) -> list[float]:
    """Covisibility of stored view ``i`` in each of the views ``others`` (0-based); without
    ``occlusion``, the share that lands inside them in front whatever hides it."""
    key = views[i]
    depth1 = _tensor(key.depth)
    values = []
    for rows in _chunks(others):
        chosen = [views[others[row]] for row in rows]
        R12, t12 = geometry.relative_motion(_tensor(key.R), _tensor(key.t), _tensor([v.R for v in chosen]),
                                            _tensor([v.t for v in chosen]))
        depth2 = torch.stack([_tensor(view.depth) for view in chosen])
        K2 = torch.stack([_tensor(view.K) for view in chosen])
        values += geometry.visible_fraction(depth1.expand(len(rows), *depth1.shape), _tensor(key.K).expand(len(rows), 3, 3),
                                            R12, t12, tuple(depth2.shape[1:]), K2,
                                            depth2=depth2 if occlusion else None).tolist()
    return values


def _verdicts(engine: SequenceFilter, index: int, others: list[int]) -> dict[int, tuple[str, float]]:
    """Each candidate's verdict and pose correction (NaN where the check did not run)."""
    start = len(engine.decisions)
    engine.partners(index, others)
    return {decision.j: (decision.reason, float(decision.scores.get("pose_correction", np.nan)))
            for decision in engine.decisions[start:]}


def measure(engine: SequenceFilter, frames: list[int], views: list[View]):
    """The ``[K, K]`` matrices of :data:`~demon_data.scene_record.NAMES` and the verdict matrix
    of the scene of sequence frames ``frames`` stored as ``views`` (the engine records decisions
    and admits K - 1 partners)."""
    count = len(frames)
    matrices = {name: np.full((count, count), np.nan) for name in NAMES}
    verdict = [[None] * count for _ in range(count)]
    for i, index in enumerate(frames):
        columns = [j for j in range(count) if j != i]
        others = [frames[j] for j in columns]
        pose = engine.pose_scores(index, others)
        measured = {"baseline": pose["baseline"].tolist(), "rotation": pose["rotation"].tolist(),
                    "visibility": _visibility(engine, index, others, pose),
                    "covisibility": _covisibility(views, i, columns)}
        judged = _verdicts(engine, index, others)
        for position, j in enumerate(columns):
            for name, values in measured.items():
                matrices[name][i, j] = values[position]
            reason, correction = judged[others[position]]
            verdict[i][j] = reason
            matrices["pose_correction"][i, j] = correction
    return matrices, verdict


def measure_rendered(views: list[View], min_visible: float, rejected: str):
    """The ``[K, K]`` matrices and the verdict matrix of a rendered scene of ``views`` (each with
    its depth): ``kept`` where view j sees at least ``min_visible`` of view i, occlusion tested
    (the renderer's pair check), else ``rejected`` (its name for that check)."""
    count = len(views)
    matrices = {name: np.full((count, count), np.nan) for name in NAMES}
    R, t = _tensor([view.R for view in views]), _tensor([view.t for view in views])
    for i in range(count):
        columns = [j for j in range(count) if j != i]
        R12, t12 = geometry.relative_motion(R[i].expand(len(columns), 3, 3), t[i].expand(len(columns), 3),
                                            R[columns], t[columns])
        measured = {"covisibility": _covisibility(views, i, columns),
                    "visibility": _covisibility(views, i, columns, occlusion=False),
                    "baseline": criteria.baseline(t12).tolist(), "rotation": criteria.rotation_deg(R12).tolist()}
        for name, values in measured.items():
            matrices[name][i, columns] = values
    covisible = matrices["covisibility"] >= min_visible
    verdict = [[None if i == j else KEPT if covisible[i, j] else rejected for j in range(count)]
               for i in range(count)]
    return matrices, verdict
