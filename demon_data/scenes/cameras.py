"""Camera pairs for Scenes11, sampled around the scene and checked by ray casting.

Camera 1 looks at a random point on a random object from a Gaussian elevation and a
uniform azimuth and distance. Camera 2 turns by a rotation angle and moves along a random
direction by exactly the baseline that gives a drawn triangulation angle (docs/conventions.md,
Pair measures: median over view-1 pixels). Both angles are drawn from gamma distributions
whose means and standard deviations default to the paper's Table 1 for Scenes11
(rotation 3.3 / 2.1 deg, triangulation 5.3 / 4.4 deg). The drawn angles are kept when a
proposal is rejected, so rejections do not bias the distributions.

For N views (:meth:`Scenes11CameraSampler.sample_sources`) the key camera and the first
source camera are drawn as a pair is; each further source camera is drawn like camera 2
relative to the key camera (its own rotation and triangulation angles and its own ``max_attempts``, the same
checks against the key view), and kept apart from the other sources by
:mod:`demon_data.scenes.source_views`. A scene of at most K views (``--scene-views``) is drawn
so too, and keeps the sources that grew before one ran out of attempts
(:meth:`Scenes11CameraSampler.grown_sources`).

A proposal is rejected, and the reason counted, when a camera is inside geometry (most
rays hit back faces), too close to a surface, sees mostly sky, when no baseline reaches
the triangulation angle, or when view 2 sees less than ``min_visible`` of view 1: occlusion
is tested against view 2's ray-cast depth (:func:`demon_data.geometry.unoccluded`), at the
check resolution, and again at the output size for proposals near the threshold. Where the
unit records its decisions (:class:`Rejections` with ``lines``), each rejected proposal is a
line with its cameras and what its checks measured, and each sample a kept line. What both
camera samplers share (their interface, checks and rejections) is
:mod:`demon_data.scenes.camera_sampler`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from demon_data.geometry import np as geometry
from demon_data.setting_fields import FRACTION, NON_NEGATIVE, POSITIVE, limited

from . import raycast
from .camera_sampler import CameraChecks, CameraSampler, Rejections, pair_sources, relative_visibility, view_measures
from .description import Camera, SceneDescription
from .source_views import gamma


#: Proposals whose check-resolution visibility lies this close above ``min_visible`` are
#: re-measured at the output size (the coarse grid is off by a few per cent at most).
RECHECK_BAND = 0.1
#: Degrees above the horizon.
ELEVATION = {"minimum": -90, "maximum": 90}


@dataclass
class Scenes11CameraOptions(CameraChecks):
    """Scenes11 cameras: camera 1 around a point on the geometry, camera 2 by drawn angles.

    ``max_attempts`` counts pair proposals (each proposes camera 2, and now and then a new
    camera 1), so 200 is about the same budget of rendered checks as Blendswap's 400 camera
    proposals; ``clearance`` 0.3 keeps cameras off the objects that stand in the open. Its
    procedural objects are closed with outward normals, so a view mostly of back faces is one
    from inside an object.
    """

    max_sky: float = limited(0.5, FRACTION)  # reject views with a larger share of sky (rays that escape)
    max_back_facing: float = limited(0.2, FRACTION)  # a larger share of back-face hits means "inside geometry"
    distance_min: float = limited(2.5, POSITIVE)  # camera 1 to its look-at point, uniform
    distance_max: float = limited(8.0, POSITIVE)
    elevation_mean: float = limited(15.0, ELEVATION)  # degrees above the horizon, Gaussian, clipped
    elevation_sd: float = limited(10.0, NON_NEGATIVE)
    elevation_min: float = limited(2.0, ELEVATION)
    elevation_max: float = limited(70.0, ELEVATION)
    target_sd: float = limited(0.3, NON_NEGATIVE)  # Gaussian jitter of the look-at point off the surface
    roll_sd: float = limited(0.0, NON_NEGATIVE)  # degrees
    rotation_mean: float = limited(3.3, POSITIVE)  # degrees, gamma distributed (Table 1, Scenes11)
    rotation_sd: float = limited(2.1, POSITIVE)
    triangulation_mean: float = limited(5.3, POSITIVE)  # degrees, gamma distributed (Table 1, Scenes11)
    triangulation_sd: float = limited(4.4, POSITIVE)


@dataclass
class CameraPair:
    camera1: Camera
    camera2: Camera
    rotation_deg: float  # drawn rotation angle
    triangulation_deg: float  # measured at the check resolution
    visible: float  # share of view 1 that view 2 sees (occlusion tested; output size near the threshold)
    sky1: float
    sky2: float


@dataclass
class Scenes11CameraSampler(CameraSampler):
    """Samples checked camera pairs in one Scenes11 scene (:class:`CameraSampler`)."""

    scene: SceneDescription
    width: int
    height: int
    options: Scenes11CameraOptions = field(default_factory=Scenes11CameraOptions)
    rejections: Rejections = field(default_factory=Rejections)

    def __post_init__(self):
        self.mesh = self.scene.world_mesh()
        self.caster = raycast.intersector(self.mesh)
        self.directions = raycast.sphere_directions()
        self.K = geometry.demon_intrinsics(self.width, self.height)
        self.check_K = geometry.demon_intrinsics(self.options.check_width, self.options.check_height)
        objects = self.scene.face_objects()
        self._object_faces = [np.flatnonzero(objects == i) for i in range(1, len(self.scene.objects))]
        if not self._object_faces:
            raise ValueError(f"scene {self.scene.name} has no objects to look at")

    def sample_pair(self, rng) -> CameraPair | None:
        o = self.options
        rotation, triangulation = self._angles(rng)
        camera1 = view1 = None
        for _ in range(o.max_attempts):
            if camera1 is None:
                camera1 = self._propose_first(rng)
                view1 = self._check_view(camera1)
                if view1 is None:
                    camera1 = None
                    continue
            pair = self._propose_second(rng, camera1, view1, rotation, triangulation)
            if pair is not None:
                return pair
            if rng.uniform() < 0.5:  # try another first camera now and then
                camera1 = None
        return None

    def sample_sources(self, rng, views: int, separation: float) -> list[CameraPair] | None:
        sources, complete = self.grown_sources(rng, views, separation)
        return sources if complete else None

    def grown_sources(self, rng, views: int, separation: float) -> tuple[list[CameraPair], bool]:
        """The checked pairs of up to ``views - 1`` source cameras around one key camera, as
        many as grew before a source's attempts ran out (none where the first pair's did), and
        whether all ``views - 1`` did: an N-view sample needs them all, a scene takes what grew."""
        first = self.sample_pair(rng)
        if first is None:
            return [], False
        key = first.camera1
        # the key view's check cast (sample_pair keeps none), once and only where a further source needs it
        key_view = functools.cache(lambda: self._check_view(key))

        def tries():  # each source its own angles and its own max_attempts
            view1 = key_view()
            rotation, triangulation = self._angles(rng)
            return (self._propose_second(rng, key, view1, rotation, triangulation)
                    for _ in range(self.options.max_attempts))

        sources, growth = [first], pair_sources(key, separation, self.rejections)
        return sources, growth.grow(sources, views - 1, tries)

    def _angles(self, rng) -> tuple[float, float]:
        """Camera 2's rotation and triangulation angle (radians), drawn in this order."""
        o = self.options
        rotation = np.radians(gamma(rng, o.rotation_mean, o.rotation_sd))
        return rotation, np.radians(gamma(rng, o.triangulation_mean, o.triangulation_sd))

    def _camera(self, r, t) -> Camera:
        return Camera(np.asarray(r, float), np.asarray(t, float), self.K, self.width, self.height)

    def _propose_first(self, rng) -> Camera:
        o = self.options
        faces = self._object_faces[int(rng.integers(len(self._object_faces)))]
        target = _surface_point(rng, self.mesh, faces) + rng.normal(0, o.target_sd, 3)
        elevation = np.radians(np.clip(rng.normal(o.elevation_mean, o.elevation_sd), o.elevation_min, o.elevation_max))
        azimuth = rng.uniform(0, 2 * np.pi)
        distance = rng.uniform(o.distance_min, o.distance_max)
        offset = distance * np.array(
            [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
        )
        r, t = geometry.look_at(target + offset, target)
        if o.roll_sd > 0:
            roll = geometry.angle_axis_to_matrix(np.array([0.0, 0.0, np.radians(rng.normal(0, o.roll_sd))]))
            r, t = roll @ r, roll @ t
        return self._camera(r, t)

    def _check_view(self, camera: Camera):
        """The check-resolution ray cast of a valid view, or None (reason counted)."""
        o = self.options
        centre = geometry.camera_center(np.asarray(camera.R), np.asarray(camera.t))
        clearance = raycast.clearance(self.caster, centre, self.directions)
        if clearance < o.clearance:
            self.rejections.reject("too_close", "camera", (camera,), {"clearance": clearance})
            return None
        cast = raycast.cast(self.caster, camera, o.check_width, o.check_height)
        reason = raycast.view_rejection(cast, o.max_back_facing, o.max_sky)
        if reason is not None:
            measured = {"clearance": clearance, **view_measures(cast)} if self.rejections.recording else None
            self.rejections.reject(reason, "camera", (camera,), measured)
            return None
        return cast

    def _propose_second(self, rng, camera1, view1, rotation, triangulation) -> CameraPair | None:
        o = self.options
        axis = _unit(rng)
        delta = geometry.angle_axis_to_matrix(axis * rotation)
        r2 = delta @ np.asarray(camera1.R)
        centre1 = geometry.camera_center(np.asarray(camera1.R), np.asarray(camera1.t))
        direction = _unit(rng)
        baseline = self._baseline_for(view1.depth, camera1, r2, centre1, direction, triangulation)
        if baseline is None:
            self.rejections.reject("no_baseline", "pair", (camera1,), {
                "rotation": float(np.degrees(rotation)), "triangulation": float(np.degrees(triangulation))})
            return None
        camera2 = self._camera(r2, -r2 @ (centre1 + baseline * direction))
        view2 = self._check_view(camera2)
        if view2 is None:
            return None
        r12, t12, visible = relative_visibility(camera1, camera2, view1, view2, self.check_K)
        if o.min_visible <= visible < o.min_visible + RECHECK_BAND:
            visible = self._visible_at_output_size(camera1, camera2)
        if visible < o.min_visible:
            self.rejections.reject("low_visibility", "pair", (camera1, camera2), {
                "rotation": float(np.degrees(rotation)), "baseline": float(baseline), "visibility": visible})
            return None
        measured = float(geometry.median_triangulation_angle(view1.depth, self.check_K, r12, t12))
        return CameraPair(
            camera1,
            camera2,
            float(np.degrees(rotation)),
            float(np.degrees(measured)),
            visible,
            raycast.sky_fraction(view1),
            raycast.sky_fraction(view2),
        )

    def _visible_at_output_size(self, camera1, camera2) -> float:
        """Visibility re-measured on ray casts at the rendered size, so that the stored pair's
        own score (from the rendered depths) meets ``min_visible`` too: a coarse check grid
        moves the share by a few per cent near occluding edges."""
        view1, view2 = raycast.cast(self.caster, camera1), raycast.cast(self.caster, camera2)
        return relative_visibility(camera1, camera2, view1, view2, self.K)[2]

    def _baseline_for(self, depth1, camera1, r2, centre1, direction, angle):
        """The baseline along ``direction`` whose median triangulation angle is ``angle``.

        The angle grows with the baseline until the camera passes the points, so a root
        bracketed in ``[0, 2 * median depth]`` is found with Brent's method.
        """

        def excess(baseline):
            t2 = -r2 @ (centre1 + baseline * direction)
            r12, t12 = geometry.relative_motion(camera1.R, camera1.t, r2, t2)
            return float(geometry.median_triangulation_angle(depth1, self.check_K, r12, t12)) - angle

        import scipy.optimize  # where used: synth and every command's parser import this module

        high = 2.0 * float(np.median(depth1[np.isfinite(depth1)]))
        if excess(high) < 0:
            return None
        return scipy.optimize.brentq(excess, 0.0, high, xtol=1e-6 * high)


def _unit(rng):
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _surface_point(rng, mesh, faces):
    """A point uniformly distributed on the given faces of ``mesh``."""
    areas = mesh.area_faces[faces]
    face = faces[rng.choice(len(faces), p=areas / areas.sum())]
    a, b = rng.uniform(size=2)
    if a + b > 1:
        a, b = 1 - a, 1 - b
    v0, v1, v2 = mesh.vertices[mesh.faces[face]]
    return v0 + a * (v1 - v0) + b * (v2 - v0)
