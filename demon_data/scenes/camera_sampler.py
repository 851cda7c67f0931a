"""The interface of the renderers' camera samplers and what they share.

:class:`CameraSampler` is what a renderer's job asks for pairs and N-view samples of one scene:
Scenes11's (:class:`demon_data.scenes.cameras.Scenes11CameraSampler`) and Blendswap's
(:class:`demon_data.blendswap.sampling.PairSampler`) implement how one checked pair and one
N-view sample are drawn; drawing ``count`` of them, counting the samples given up and recording
the kept ones is here, once. Both check their proposals with :class:`CameraChecks`, count and
record rejections in :class:`Rejections`, and grow an N-view sample's sources with
:func:`pair_sources`.
"""

from __future__ import annotations

import abc
from collections import Counter
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from demon_data import decision_lines
from demon_data.geometry import np as geometry
from demon_data.setting_fields import FRACTION, NON_NEGATIVE, check_min_max, limited

from . import raycast
from .description import Camera
from .source_views import SourceViews


class CheckedPair(Protocol):
    """A camera pair a sampler checked: its two cameras and what the checks measured."""

    camera1: Camera
    camera2: Camera
    rotation_deg: float
    triangulation_deg: float  # at the check resolution
    visible: float  # share of view 1 visible in view 2
    sky1: float
    sky2: float


class CameraSampler(abc.ABC):
    """Draws checked camera pairs, and N-view samples of pairs sharing camera 1, in one scene
    at ``width`` x ``height``; ``rejections`` counts the reasons (and records each decision
    where it has ``lines``). A sampler gives up a pair or sample after its ``max_attempts``."""

    width: int
    height: int
    rejections: Rejections

    @abc.abstractmethod
    def sample_pair(self, rng) -> CheckedPair | None:
        """One checked pair, or None where its attempts ran out."""

    @abc.abstractmethod
    def sample_sources(self, rng, views: int, separation: float) -> list[CheckedPair] | None:
        """One N-view sample (``views`` = N): N - 1 checked pairs sharing camera 1, the key
        camera, their cameras 2 kept apart by ``separation`` (:func:`pair_sources`); None where
        its attempts ran out."""

    def grown_sources(self, rng, views: int, separation: float) -> tuple[list[CheckedPair], bool]:
        """The pairs of up to ``views - 1`` source cameras around one key camera, drawn as
        :meth:`sample_sources` draws them: as many as grew before a source's attempts ran out
        (none where the first pair's did), and whether all did (what :meth:`sample_sources`
        asks). A sampler whose renderer writes scenes (:meth:`sample_scenes`) implements it."""
        raise NotImplementedError(f"{type(self).__name__} draws no scenes")

    def sample_pairs(self, rng, count: int) -> list[CheckedPair]:
        """Up to ``count`` pairs (fewer only when a pair exhausts ``max_attempts``)."""
        return draw_pairs(self.sample_pair, rng, count, self.rejections)

    def sample_views(self, rng, count: int, views: int, separation: float) -> list[list[CheckedPair]]:
        """Up to ``count`` N-view samples (:meth:`sample_sources`; fewer only when one exhausts
        ``max_attempts``)."""
        return draw_pairs(lambda generator: self.sample_sources(generator, views, separation), rng, count,
                          self.rejections)

    def sample_scenes(self, rng, count: int, views: int, separation: float) -> list[list[CheckedPair]]:
        """Up to ``count`` scenes of at most ``views`` cameras (``--scene-views``): each the
        pairs that grew around its key camera (:meth:`grown_sources`; a scene takes what grew,
        two views at the least), drawn, counted and recorded as one sample draw."""
        return draw_pairs(lambda generator: self.grown_sources(generator, views, separation)[0] or None, rng, count,
                          self.rejections)


class Rejections(Counter):
    """A camera sampler's rejections by reason; with ``lines`` (a list: the unit records its
    decisions) also each decision's line (:mod:`demon_data.decision_lines`): a rejected
    proposal with its cameras and measurements, a sample given up, a sample kept. ``draw``
    numbers the unit's sample draws; ``last_kept`` holds the kept lines of the last
    :func:`draw_pairs`, in the order of the samples it returned (a later check may reject one:
    :meth:`overrule`)."""

    def __init__(self, *args, lines: list | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.lines = lines
        self.draw = 0
        self.last_kept: list[dict] = []

    @property
    def recording(self) -> bool:
        return self.lines is not None

    def reject(self, reason: str, proposal: str, cameras=(), measured: dict | None = None) -> None:
        """Count ``reason`` (a snake_case name) and record the ``proposal`` (``camera``, ``pair``,
        ``source``, ``sample``) of ``cameras`` (:func:`camera_pose`) with what was ``measured`` of it."""
        self[reason] += 1
        if self.recording:
            fields = self._fields(proposal, cameras, measured)
            self.lines.append(decision_lines.rejected(reason.replace("_", " "), **fields))

    def keep(self, cameras, measured: dict, sources: list[dict] | None = None) -> None:
        """Record a kept sample of ``cameras`` (key first), its pair's and its further sources' measurements."""
        if self.recording:
            extra = {} if sources is None else {"source_measurements": sources}
            line = decision_lines.kept(**self._fields("sample", cameras, measured), **extra)
            self.lines.append(line)
            self.last_kept.append(line)

    def overrule(self, line: dict | None, reason: str) -> None:
        """Count a kept sample as rejected by a later check's ``reason`` (its line, where recording, too)."""
        self[reason] += 1
        if line is not None:
            line.update(decision=decision_lines.REJECTED, reason=reason.replace("_", " "))

    def _fields(self, proposal, cameras, measured) -> dict:
        return dict(sample=self.draw, proposal=proposal, cameras=[camera_pose(camera) for camera in cameras],
                    measurements=measured or {})


def camera_pose(camera) -> dict:
    """A camera's world-to-camera pose (a :class:`Camera`, or ``(R, t)``) as a decision line holds it."""
    R, t = (camera.R, camera.t) if hasattr(camera, "R") else camera
    return {"R": np.asarray(R, float).tolist(), "t": np.asarray(t, float).tolist()}


def view_measures(cast) -> dict:
    """What :func:`raycast.view_rejection` judges a check view by: its shares of sky and back-face hits."""
    hit = np.isfinite(cast.depth)
    return {"sky": float(1 - hit.mean()), "back_facing": float(cast.back_facing[hit].mean()) if hit.any() else None}


def pair_measures(pair) -> dict:
    """A :class:`CheckedPair`'s measures, as its decision lines hold them."""
    return {"rotation": pair.rotation_deg, "triangulation": pair.triangulation_deg, "visibility": pair.visible,
            "sky1": pair.sky1, "sky2": pair.sky2}


def pair_sources(key: Camera, separation: float, rejections: Rejections) -> SourceViews:
    """The source views of a Scenes11 or Blendswap N-view sample: checked pairs with the key
    camera ``key`` as camera 1, each pair's camera 2 a source camera."""
    return SourceViews(key, key.centre, separation, rejections, centre=lambda pair: pair.camera2.centre,
                       line=lambda pair: (pair.camera2, pair_measures(pair)))


@dataclass
class CameraChecks:
    """The checks that both camera samplers run on a proposed view and pair, at a coarse ray-cast
    resolution; lengths in scene units. Each sampler keeps its own default ``clearance`` and
    ``max_attempts`` (see its options class)."""

    clearance: float = limited(0.3, NON_NEGATIVE)  # minimum distance of a camera centre to any surface
    min_visible: float = limited(0.5, FRACTION)  # share of view 1 visible in view 2
    check_width: int = limited(64, {"minimum": 4})  # ray-cast resolution of the checks
    check_height: int = limited(48, {"minimum": 3})
    max_attempts: int = limited(200, {"minimum": 1})  # proposals per pair before the pair is given up

    def __post_init__(self):
        check_min_max(self)


def draw_pairs(sample_pair, rng, count: int, rejections: Rejections) -> list:
    """Up to ``count`` results of ``sample_pair(rng)`` (a pair, or the pairs of an N-view
    sample sharing camera 1); each None counts as ``pair_given_up``, each result is a kept sample."""
    pairs = []
    rejections.last_kept = []
    for _ in range(count):
        pair = sample_pair(rng)
        if pair is None:
            rejections.reject("pair_given_up", "sample")
        else:
            pairs.append(pair)
            group = pair if isinstance(pair, list) else [pair]
            rejections.keep([group[0].camera1, *(p.camera2 for p in group)], pair_measures(group[0]),
                            [pair_measures(p) for p in group[1:]] or None)
        rejections.draw += 1
    return pairs


def relative_visibility(camera1: Camera, camera2: Camera, view1: raycast.RayCast, view2: raycast.RayCast,
                        check_K: np.ndarray):
    """``(R12, t12, visible)``: the motion from camera 1 to camera 2 and the share of view 1
    that view 2 sees: inside image 2 and not hidden behind nearer geometry in view 2's depth
    (both views cast at the check resolution, whose intrinsics are ``check_K``)."""
    r12, t12 = geometry.relative_motion(camera1.R, camera1.t, camera2.R, camera2.t)
    visible = geometry.visible_fraction(view1.depth, check_K, r12, t12, view2.depth.shape, depth2=view2.depth)
    return r12, t12, float(visible)
