"""A reconstruction's images grouped into the scenes of ``filter-colmap --scene-views K``.

A photo collection has no order of frames (its names are often, not always, the capture
order), so a scene is no stretch of it: it is grown from a seed view by **covisibility in the
sparse model**, the 3-D points two images both observe (COLMAP's tracks: what its matching
found them to share). The seed is the first image left, in name order; the scene then takes,
one at a time, the image left that shares the most points with the scene's views together
(ties: name order), until it holds K views or no image left shares a point with it. Camera
distance alone would not do: two cameras side by side can look apart, and the model's unit
is arbitrary.

The thinning is the video filters' (:func:`demon_data.pairs.stretches.moved`), against every
view of the scene: an image closer than the filter's ``min_baseline`` to a view **and** turned
less than ``min_rotation`` degrees from it is a near-duplicate, left out of every scene. A view must decode and hold the filter's
``min_valid_depth`` (:func:`demon_data.pairs.stretches.depth_trouble`); an image that does not,
or that the reader marked unusable, is *untrusted*, and listed, with its reason, by the scene
whose views share the most points with it (none where it shares none). A seed left without a
second view makes no scene. Scenes do not share views.
"""

from __future__ import annotations

import collections
import dataclasses

import numpy as np

from demon_data.pairs.engine import SequenceFilter
from demon_data.pairs.stretches import Stretch, depth_trouble, moved
from demon_data.scene_record import MIN_VIEWS

#: What the grouping counts of the images that are no view (``scene images left out: <why>``):
#: near-duplicates of a view, seeds left without a second view (no usable image left shares a
#: point with them but near-duplicates), and untrusted images no scene lists (sharing no point
#: with any scene).
LEFT_OUT = "scene images left out: "
NEAR_DUPLICATES, ALONE, UNLISTED = (LEFT_OUT + why for why in (
    "near-duplicate of a view", "no second view", "untrusted, in no scene"))


@dataclasses.dataclass
class Grouping:
    """The scenes (their views in the order grown, the seed first, and their untrusted
    images) and how many images each reason of :data:`LEFT_OUT` left out."""

    scenes: list[Stretch]
    left_out: collections.Counter


class _Grower:
    """The state of one grouping: the usable images left, the untrusted ones and the counts."""

    def __init__(self, engine: SequenceFilter, shared: np.ndarray, min_rotation: float):
        self.engine, self.shared, self.min_rotation = engine, shared, min_rotation
        self.min_baseline = engine.settings.min_baseline or 0.0
        self.untrusted = {index: frame.problem[0] for index, frame in enumerate(engine.sequence.frames)
                          if frame.problem}
        self.left = [index for index in range(len(engine.sequence.frames)) if index not in self.untrusted]
        self.left_out = collections.Counter()

    def take(self, index: int) -> bool:
        """Remove image ``index`` from those left; whether it can be a view (else untrusted)."""
        self.left.remove(index)
        trouble = depth_trouble(self.engine, index)
        if trouble is not None:
            self.untrusted[index] = trouble
        return trouble is None

    def ranked(self, views: list[int]) -> list[int]:
        """The images left sharing a point with ``views``, most points shared first."""
        linked = self.shared[np.ix_(views, self.left)].sum(0)
        order = np.argsort(-linked, kind="stable")
        return [self.left[k] for k in order if linked[k] > 0]

    def duplicate(self, views: list[int], index: int) -> bool:
        return not moved(self.engine, index, views, self.min_baseline, self.min_rotation)

    def grow(self, seed: int, count: int) -> list[int]:
        """The views of the scene grown from ``seed`` (a view), at most ``count``."""
        views = [seed]
        while len(views) < count:
            added = self._next(views)
            if added is None:
                break
            views.append(added)
        return views

    def _next(self, views: list[int]) -> int | None:
        """The next view of a scene (None: no image left shares a point with it); the
        near-duplicates and untrusted images ranked before it leave the images left."""
        for index in self.ranked(views):
            if self.duplicate(views, index):
                self.left.remove(index)
                self.left_out[NEAR_DUPLICATES] += 1
            elif self.take(index):
                return index
        return None


def group(engine: SequenceFilter, shared: np.ndarray, views: int, min_rotation: float) -> Grouping:
    """The scenes of at most ``views`` views of the filter's images; ``shared[a, b]``: the 3-D
    points images ``a`` and ``b`` (indices into the sequence) both observe."""
    grower = _Grower(engine, shared, min_rotation)
    scenes = []
    while grower.left:
        seed = grower.left[0]
        if not grower.take(seed):
            continue
        scene = grower.grow(seed, views)
        if len(scene) >= MIN_VIEWS:
            scenes.append(scene)
        else:
            grower.left_out[ALONE] += 1
    return Grouping(_with_untrusted(scenes, grower, shared), grower.left_out)


def _with_untrusted(scenes: list[list[int]], grower: _Grower, shared: np.ndarray) -> list[Stretch]:
    """The scenes with each untrusted image listed by the one sharing the most points with it
    (ties: the first); those sharing none are counted as :data:`UNLISTED`."""
    listed = [[] for _ in scenes]
    for index in sorted(grower.untrusted):
        points = [int(shared[index, scene].sum()) for scene in scenes]
        if points and max(points) > 0:
            listed[int(np.argmax(points))].append((index, grower.untrusted[index]))
        else:
            grower.left_out[UNLISTED] += 1
    return [Stretch(scene, entries) for scene, entries in zip(scenes, listed)]
