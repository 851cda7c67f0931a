"""How much of a view the scene's own cameras also see: the sampler's framing criterion.

A scene's author framed it from its cameras, so what they see is what the scene is meant to
show. A candidate view's pixels are cast onto the scene's triangles (the sampler's check rays,
:mod:`demon_data.scenes.raycast`); each surface point is projected into every scene camera and
is *shared* with it when it falls inside that camera's image and the ray from that camera
towards it meets nothing nearer (cast back on the same triangles). A view's shared fraction is
the share of its pixels, sky included (as not shared), that the scene camera sharing most
shares. :class:`SceneFraming` holds the cameras and the threshold the sampler rejects below.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scenes import raycast
from ..scenes.description import Camera
from .space import SceneSpace
from .scene_cameras import SceneCamera

#: A surface point counts as seen when the ray back from the scene camera meets nothing nearer than
#: this share of its distance (the point itself lies on the triangle the ray meets).
OCCLUSION_TOLERANCE = 0.005


def view_points(camera: Camera, cast: raycast.RayCast) -> np.ndarray:
    """World points ``[N, 3]`` of the pixels of ``cast`` (rays through ``camera`` at the cast's size) that hit."""
    height, width = cast.depth.shape
    centre, rays = raycast.pixel_rays_world(camera, width, height)
    hit = np.isfinite(cast.distance.ravel())
    directions = rays[hit] / np.linalg.norm(rays[hit], axis=1, keepdims=True)
    return centre + directions * cast.distance.ravel()[hit, None]


def seen_by(space: SceneSpace, scene_camera: SceneCamera, points) -> np.ndarray:
    """Which ``points`` ``[N, 3]`` (on the scene's surfaces) ``scene_camera`` sees: inside its image, unoccluded."""
    points = np.atleast_2d(np.asarray(points, float))
    position = np.asarray(scene_camera.position, float)
    offsets = points - position
    local = offsets @ np.asarray(scene_camera.rotation, float)  # camera coordinates: right, up, backward
    ahead = -local[:, 2]
    tan_x, tan_y = scene_camera.tan_half_fov
    with np.errstate(divide="ignore", invalid="ignore"):
        inside = ((ahead > 1e-9) & (np.abs(local[:, 0]) <= tan_x * ahead) & (np.abs(local[:, 1]) <= tan_y * ahead))
    seen = np.zeros(len(points), bool)
    candidates = np.flatnonzero(inside)
    if not len(candidates):
        return seen
    distance = np.linalg.norm(offsets[candidates], axis=1)
    directions = offsets[candidates] / distance[:, None]
    reach = raycast.hit_distances(space.caster, position, directions)
    seen[candidates] = reach >= distance * (1 - OCCLUSION_TOLERANCE)
    return seen


@dataclass
class SceneFraming:
    """The scene's cameras (the active one first) and the least shared fraction a sampled view must have."""

    space: SceneSpace  # what camera rays meet
    cameras: tuple[SceneCamera, ...]
    min_shared: float

    def shared(self, camera: Camera, cast: raycast.RayCast) -> tuple[float, str]:
        """``(fraction, name)``: the shared fraction of ``camera``'s view ``cast`` and the scene camera giving it."""
        points = view_points(camera, cast)
        counts = [int(seen_by(self.space, scene_camera, points).sum()) if len(points) else 0
                  for scene_camera in self.cameras]
        best = int(np.argmax(counts))
        return counts[best] / cast.depth.size, self.cameras[best].name

    def measure(self, camera: Camera, width: int = 128, height: int = 96) -> float:
        """The shared fraction of ``camera``'s view cast at ``width`` x ``height`` (an independent check)."""
        return self.shared(camera, raycast.cast(self.space.caster, camera, width, height))[0]


def framing_of(annotation, space: SceneSpace, cameras) -> SceneFraming | None:
    """The criterion an annotation asks for (None: it names no scene camera); ``cameras`` are the
    scene's (:class:`SceneCamera`). ValueError names a camera the annotation wants and the scene lacks."""
    if annotation.framing is None:
        return None
    by_name = {camera.name: camera for camera in cameras}
    missing = [name for name in annotation.framing.cameras if name not in by_name]
    if missing:
        raise ValueError(f"the annotation frames views by camera {missing[0]!r}, which the scene does not have "
                         f"(it has: {', '.join(by_name) or 'none'})")
    return SceneFraming(space, tuple(by_name[name] for name in annotation.framing.cameras),
                        annotation.framing.min_shared)
