"""Cameras for synth scenes, shaped like Scenes11's (small rotation, moderate baseline).

The key camera (camera 1) looks at a random object from a random distance, azimuth and
elevation; each source camera (camera 2, and for N views cameras 3..N) is the key camera
moved by a random baseline proportional to the viewing distance and turned by a small
random rotation (Gamma-distributed angles, matching the paper's Table 1 means), drawn
independently of the other sources.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..geometry import np as gn
from ..scenes.source_views import gamma
from .scene import SynthScene


@dataclasses.dataclass(frozen=True)
class SynthCameraOptions:
    min_distance: float = 3.0
    max_distance: float = 8.0
    min_elevation_deg: float = 8.0
    max_elevation_deg: float = 40.0
    baseline_ratio_mean: float = 0.15  # baseline / viewing distance
    baseline_ratio_sd: float = 0.12
    rotation_mean_deg: float = 3.3
    rotation_sd_deg: float = 2.1
    min_clearance: float = 0.25  # camera centre to any surface
    max_sky_fraction: float = 0.6
    min_visible_fraction: float = 0.5
    max_attempts: int = 50


def random_rotation(rng: np.random.Generator, angle: float) -> np.ndarray:
    axis = rng.normal(size=3)
    return gn.angle_axis_to_matrix(axis / np.linalg.norm(axis) * angle)


def clearance(scene: SynthScene, point: np.ndarray) -> float:
    """A lower bound of the distance from ``point`` to the scene's surfaces (negative inside)."""
    spheres = np.linalg.norm(scene.sphere_centres - point, axis=-1) - scene.sphere_radii
    boxes = np.linalg.norm(scene.box_centres - point, axis=-1) - np.linalg.norm(scene.box_half_sizes, axis=-1)
    return float(min(point[2], *spheres, *boxes))


@dataclasses.dataclass(frozen=True)
class KeyCamera:
    """The key camera's world-to-camera pose, its centre and its distance to the object it looks at."""

    R: np.ndarray
    t: np.ndarray
    eye: np.ndarray
    distance: float


def propose_key(rng: np.random.Generator, scene: SynthScene, options: SynthCameraOptions) -> KeyCamera:
    target = scene.object_centres[rng.integers(len(scene.object_centres))]
    distance = rng.uniform(options.min_distance, options.max_distance)
    elevation = np.radians(rng.uniform(options.min_elevation_deg, options.max_elevation_deg))
    azimuth = rng.uniform(0, 2 * np.pi)
    offset = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    eye = target + distance * offset
    r, t = gn.look_at(eye, target)
    return KeyCamera(r, t, eye, distance)


def propose_source(rng: np.random.Generator, key: KeyCamera, options: SynthCameraOptions):
    """A source camera's world-to-camera pose ``(R, t)`` relative to the key camera."""
    direction = rng.normal(size=3)
    baseline = key.distance * gamma(rng, options.baseline_ratio_mean, options.baseline_ratio_sd)
    eye = key.eye + baseline * direction / np.linalg.norm(direction)
    r = random_rotation(rng, np.radians(gamma(rng, options.rotation_mean_deg, options.rotation_sd_deg))) @ key.R
    return r, -r @ eye


def propose_pair(rng: np.random.Generator, scene: SynthScene, options: SynthCameraOptions):
    """One proposal: world-to-camera poses ``(R1, t1, R2, t2)`` of the key camera and a source camera."""
    return propose_pair_and_key(rng, scene, options)[0]


def propose_pair_and_key(rng: np.random.Generator, scene: SynthScene, options: SynthCameraOptions):
    """:func:`propose_pair`'s poses and the :class:`KeyCamera` (further sources are drawn from it)."""
    key = propose_key(rng, scene, options)
    return (key.R, key.t, *propose_source(rng, key, options)), key


def _too_close(scene, r, t, options: SynthCameraOptions, measured: dict, name: str) -> str | None:
    measured[name] = clearance(scene, gn.camera_center(r, t))
    return "too_close_to_geometry" if measured[name] < options.min_clearance else None


def _low_visibility(key_pose, source_pose, depth1, depth2, k, size, options: SynthCameraOptions,
                    measured: dict) -> str | None:
    r12, t12 = gn.relative_motion(*key_pose, *source_pose)
    width, height = size
    visible = gn.visible_fraction(depth1, k, r12, t12, (height, width), depth2=depth2)
    measured["visibility"] = float(visible)
    return "low_visibility" if visible < options.min_visible_fraction else None


def rejection_reason(scene, pose, depth1, depth2, k, size, options: SynthCameraOptions,
                     measured: dict | None = None) -> str | None:
    """Why a proposal is rejected (None when it is kept), from preview depths of both views
    (visibility counts only the view-1 points view 2 is not occluded from); what the checks
    measured up to the decision goes into ``measured``."""
    measured = {} if measured is None else measured
    r1, t1, r2, t2 = pose
    reason = _too_close(scene, r1, t1, options, measured, "clearance1") or _too_close(
        scene, r2, t2, options, measured, "clearance2")
    if reason is None:
        measured["sky"] = float(np.isinf(depth1).mean())
        if measured["sky"] > options.max_sky_fraction:
            reason = "mostly_sky"
    return reason or _low_visibility((r1, t1), (r2, t2), depth1, depth2, k, size, options, measured)


def source_rejection(scene, key: KeyCamera, pose, depth1, depth2, k, size, options: SynthCameraOptions,
                     measured: dict | None = None) -> str | None:
    """Why a further source camera ``pose`` is rejected (None when it is kept), from the key
    view's and its own preview depth: too close to the geometry, or too little of the key view
    visible in it; what the checks measured goes into ``measured``."""
    measured = {} if measured is None else measured
    return _too_close(scene, *pose, options, measured, "clearance") or _low_visibility(
        (key.R, key.t), pose, depth1, depth2, k, size, options, measured)
