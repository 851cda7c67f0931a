"""Camera pairs in an annotated scene, sampled the way DeMoN's Blendswap set was.

Paper (supplementary): "We sample camera positions and targets uniformly over the annotated
volumes. When sampling a camera pair we use the same target point but add individual uniform
noise to its position. The noise level depends on the distance of each camera to this target
point." Here camera ``i`` at distance ``d_i`` from the shared target ``T`` looks at
``T + u_i``, ``u_i`` uniform in the cube of half-width ``noise_factor * d_i``.

Both camera positions are uniform in the camera volumes. A camera is rejected (and the reason
counted) where no camera may stand (``not_free``: outside the scene's measured free space,
:mod:`demon_data.blendswap.free_space`), too close to a surface, too close to its target, looking
almost straight up or down, or showing what a person would not keep (mostly sky or backdrop, a
close-up, flat depth, one surface: :mod:`demon_data.blendswap.view_content`), and, where the
annotation names scene cameras
(``framing``), sharing less than its ``min_shared`` of the view with what they see
(:mod:`demon_data.blendswap.framing`); a pair is rejected when less than ``min_visible``
of view 1 is visible in view 2. A rejected camera is drawn again with the same target; after
``retries_per_target`` rejections the target is drawn again too.

For N views (:meth:`PairSampler.sample_sources`) a pair is drawn as above, its camera 1 the key
camera; each further source camera is drawn the same way for the same target (position
uniform in the camera volumes, its own target noise) and checked as camera 2 against the key
camera (baseline ratio, visibility), within ``max_attempts`` proposals for all further sources,
and kept apart from the other sources by :mod:`demon_data.scenes.source_views`.

The paper gives no limit on how far apart the two cameras may be; in room-sized volumes
unlimited pairs turn by 40 degrees on average (sd 37), far more than its Table 1 (23.1 /
17.1 deg for Blendswap). So pairs whose baseline exceeds ``max_baseline_ratio`` times the
cameras' mean distance to the target are rejected too. With the defaults, 150 rendered pairs
of the three demo rooms measure (``demon-data stats``) rotation 28.2 / 17.8 deg and
triangulation angle 20.2 / 10.3 deg (Table 1: 23.1 / 17.1 and 20.1 / 13.6).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from ..annotations.format import Annotation
from ..geometry import np as geometry
from ..recent import RecentResults, fingerprint
from ..scenes import raycast
from ..scenes.camera_sampler import CameraChecks, CameraSampler, Rejections, pair_sources, relative_visibility
from ..scenes.description import Camera
from ..setting_fields import FRACTION, NON_NEGATIVE, limited
from . import free_space, view_content
from .framing import SceneFraming, framing_of
from .free_space import FreeSpace
from .space import SceneSpace
from .view_content import ContentLimits
from .volumes import Region


@dataclass
class PairOptions(CameraChecks, ContentLimits):
    """How pairs are drawn and checked (lengths in scene units).

    ``max_attempts`` counts camera proposals (two per pair at the least), hence 400 against
    Scenes11's 200 pair proposals; ``clearance`` 0.2 lets cameras stand between furniture in
    room-sized volumes.
    """

    clearance: float = limited(0.2, NON_NEGATIVE)
    max_attempts: int = limited(400, {"minimum": 1})
    noise_factor: float = limited(0.05, NON_NEGATIVE)  # target noise half-width per unit of camera-target distance
    min_target_distance: float = limited(0.5, NON_NEGATIVE)  # a camera nearer its target than this is rejected
    # reject a view whose optical axis has |z| above this (roll undefined)
    max_vertical: float = limited(0.97, FRACTION)
    # reject pairs whose baseline exceeds this times the mean target distance (0: off)
    max_baseline_ratio: float = limited(0.9, NON_NEGATIVE)
    retries_per_target: int = limited(20, {"minimum": 1})
    # reject a rendered view with a larger share of near-black or near-white pixels
    max_clipped: float = limited(0.5, FRACTION)
    # reject a rendered view whose mean grey gradient is below this (flat)
    min_gradient: float = limited(0.005, NON_NEGATIVE)


@dataclass
class SampledPair:
    camera1: Camera
    camera2: Camera
    target: np.ndarray  # the shared target before noise
    aims: tuple[np.ndarray, np.ndarray]  # the noisy targets the two cameras look at
    rotation_deg: float
    triangulation_deg: float  # at the check resolution
    visible: float  # share of view 1 visible in view 2 (check resolution)
    sky1: float
    sky2: float


@dataclass
class PairSampler(CameraSampler):
    """Draws checked camera pairs for one annotated Blendswap scene (:class:`CameraSampler`)."""

    space: SceneSpace
    annotation: Annotation
    width: int
    height: int
    options: PairOptions = field(default_factory=PairOptions)
    rejections: Rejections = field(default_factory=Rejections)
    framing: SceneFraming | None = None  # the scene's cameras whose view every sampled view must share
    free_space: FreeSpace | None = None  # the scene's measured free space (None: measured on ``space``)

    def __post_init__(self):
        a = self.annotation
        self.cameras = Region(a.camera_volumes, a.exclusion_volumes)
        self.targets = Region(a.look_at_volumes, a.exclusion_volumes)
        self.K = geometry.demon_intrinsics(self.width, self.height)
        self.check_K = geometry.demon_intrinsics(self.options.check_width, self.options.check_height)
        if self.free_space is None:
            self.free_space = measure_free_space(self.space, a, self.options)
        # The clear spaces the camera volumes lie in and the look-at volumes are seen from: not an object's inside.
        self.spaces = self.free_space.seeing(self.space, self.free_space.holding(a.camera_volumes), a.camera_volumes,
                                             a.look_at_volumes)
        self.limits: ContentLimits = self.options  # relaxed by the scene's cameras' views in :func:`scene_sampler`
        self.backdrop = view_content.backdrop_distance(self.free_space)
        self.near = self.options.near / (a.metres_per_unit or 1.0)
        if self.annotation.overrides.noise_factor is not None:
            self.noise_factor = self.annotation.overrides.noise_factor
        else:
            self.noise_factor = self.options.noise_factor

    def sample_pair(self, rng) -> SampledPair | None:
        attempts = 0
        while attempts < self.options.max_attempts:
            target = self.targets.sample(rng)
            if target is None:
                self.rejections.reject("target_excluded", "camera")
                attempts += 1
                continue
            first = None
            for _ in range(self.options.retries_per_target):
                attempts += 1
                view = self.propose(rng, target)
                if view is None:
                    continue
                if first is None:
                    first = view
                    continue
                pair = self._pair(target, first, view)
                if pair is not None:
                    return pair
        return None

    def sample_sources(self, rng, views: int, separation: float) -> list[SampledPair] | None:
        sources, complete = self.grown_sources(rng, views, separation)
        return sources if complete else None

    def grown_sources(self, rng, views: int, separation: float) -> tuple[list[SampledPair], bool]:
        """The pairs around one key camera (:meth:`CameraSampler.grown_sources`): they share
        camera 1, the key camera, and the target; one budget of ``max_attempts`` for all
        further sources."""
        first = self.sample_pair(rng)
        if first is None:
            return [], False
        o = self.options
        # the key view's check cast, made once and only where a further source needs it
        key_cast = functools.cache(lambda: raycast.cast(self.space.caster, first.camera1, o.check_width,
                                                        o.check_height))

        def propose():
            key = (first.camera1, key_cast(), first.aims[0])
            view = self.propose(rng, first.target)
            return None if view is None else self._pair(first.target, key, view)

        tries = (propose() for _ in range(o.max_attempts))  # one budget for all further sources
        sources, growth = [first], pair_sources(first.camera1, separation, self.rejections)
        return sources, growth.grow(sources, views - 1, lambda: tries)

    def propose(self, rng, target) -> tuple[Camera, raycast.RayCast, np.ndarray] | None:
        """One camera in the camera volumes looking at the noisy target, with its check ray cast."""
        o = self.options
        centre = self.cameras.sample(rng)
        if centre is None:
            self.rejections.reject("camera_excluded", "camera")
            return None
        distance = float(np.linalg.norm(target - centre))
        measured = {"target_distance": distance}
        if distance < o.min_target_distance:
            self.rejections.reject("near_target", "camera", (), measured)
            return None
        aim = target + rng.uniform(-1.0, 1.0, 3) * self.noise_factor * distance
        forward = (aim - centre) / np.linalg.norm(aim - centre)
        measured["vertical"] = float(abs(forward[2]))
        if abs(forward[2]) > o.max_vertical:
            self.rejections.reject("vertical", "camera", (), measured)
            return None
        measured["clearance"] = float(self.space.clearance(centre)[0])
        if measured["clearance"] < o.clearance:
            self.rejections.reject("too_close", "camera", (), measured)
            return None
        if not self.free_space.admits(centre[None], self.spaces)[0]:
            self.rejections.reject("not_free", "camera", (), measured)
            return None
        r, t = geometry.look_at(centre, aim)
        camera = Camera(r, t, self.K, self.width, self.height)
        cast = raycast.cast(self.space.caster, camera, o.check_width, o.check_height)
        shown = view_content.measure(cast, self.space.mesh, self.backdrop, self.near, o.surface_share)
        reason = view_content.rejection(shown, self.limits)
        if reason is not None:
            self.rejections.reject(reason, "camera", (camera,), {**measured, **shown})
            return None
        if self.framing is not None:
            shared = self.framing.shared(camera, cast)[0]
            if shared < self.framing.min_shared:
                self.rejections.reject("little_shared", "camera", (camera,), {**measured, "shared": shared})
                return None
        return camera, cast, aim

    def _pair(self, target, first, second) -> SampledPair | None:
        (camera1, view1, aim1), (camera2, view2, aim2) = first, second
        if self.options.max_baseline_ratio > 0:
            c1 = geometry.camera_center(camera1.R, camera1.t)
            c2 = geometry.camera_center(camera2.R, camera2.t)
            reach = np.linalg.norm(c1 - target) + np.linalg.norm(c2 - target)
            if np.linalg.norm(c2 - c1) > self.options.max_baseline_ratio * reach / 2:
                self.rejections.reject("wide_baseline", "pair", (camera1, camera2),
                                       {"baseline_ratio": float(2 * np.linalg.norm(c2 - c1) / reach)})
                return None
        r12, t12, visible = relative_visibility(camera1, camera2, view1, view2, self.check_K)
        if visible < self.options.min_visible:
            self.rejections.reject("low_visibility", "pair", (camera1, camera2), {"visibility": visible})
            return None
        return SampledPair(
            camera1,
            camera2,
            np.asarray(target, float),
            (aim1, aim2),
            float(np.degrees(geometry.rotation_angle(r12))),
            float(np.degrees(geometry.median_triangulation_angle(view1.depth, self.check_K, r12, t12))),
            visible,
            raycast.sky_fraction(view1),
            raycast.sky_fraction(view2),
        )


def scene_sampler(space: SceneSpace, free: FreeSpace, annotation: Annotation, cameras, width: int, height: int,
                  options: PairOptions | None = None, rejections: Rejections | None = None) -> PairSampler:
    """The sampler of one opened scene: ``space`` what camera rays meet, ``free`` its free space over the
    annotation's volumes (:func:`measure_free_space`), ``cameras`` the scene's own
    (:class:`~demon_data.blendswap.scene_cameras.SceneCamera`; their views are the content criterion's reference
    where they stand in the camera volumes' free space). ValueError names a framing camera the scene lacks."""
    o = options or PairOptions()
    framing = framing_of(annotation, space, [c for c in cameras if c.kind == "perspective"])
    sampler = PairSampler(space, annotation, width, height, o, Rejections() if rejections is None else rejections,
                          framing, free)
    sampler.limits = o.relaxed_by([content_of(sampler, camera) for camera in cameras
                                   if camera.kind == "perspective" and free.admits(np.asarray(camera.position)[None],
                                                                                   sampler.spaces)[0]])
    return sampler


#: The free space last measured in this process (a grid of up to 4 million cells: one is kept).
_RECENT = RecentResults(1)


def measure_free_space(structure: SceneSpace, annotation: Annotation, options: PairOptions) -> FreeSpace:
    """The free space the sampler and the annotation checks use: every triangle that stops a camera
    (``structure``: window panes too) over the annotation's volumes, clear at the sampler's clearance.

    Measured once for consecutive calls on the same triangles, volumes and clearance (a worker
    rendering one scene's blocks; annotate's preview, its checks and a render in one process):
    the measure is a function of those alone, and its grids are returned read-only."""
    boxes = annotation.camera_volumes + annotation.look_at_volumes
    key = (fingerprint(structure.mesh.vertices), fingerprint(structure.mesh.faces), boxes, options.clearance)
    return _RECENT.get(key, lambda: _read_only(free_space.measure(
        structure, options=free_space.FreeSpaceOptions(clearance=options.clearance), boxes=boxes)))


def _read_only(free: FreeSpace) -> FreeSpace:
    for grid in (free.clearance_grid, free.spaces, free.camera_space):
        grid.flags.writeable = False
    return free


def content_of(sampler: PairSampler, camera) -> dict:
    """The content measures (:mod:`.view_content`) of a scene camera's view, cast as the sampler casts its own."""
    o = sampler.options
    cast = raycast.cast(sampler.space.caster, camera.as_camera(o.check_width, o.check_height))
    return view_content.measure(cast, sampler.space.mesh, sampler.backdrop, sampler.near, o.surface_share)
