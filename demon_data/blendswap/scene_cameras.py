"""A scene's own cameras, as the free space, the proposal and the framing criterion read them.

Blender hands them over (:func:`render.blend_file.scene_cameras`) as :class:`SceneCamera`: this
module knows no Blender.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SceneCamera:
    """A camera of the scene: Blender's convention, looking along -z of ``rotation``, +y up; ``kind``
    "perspective" or "panoramic" (equirectangular, all around)."""

    name: str
    position: tuple[float, float, float]
    rotation: np.ndarray  # [3, 3] camera-to-world, columns: right, up, backward
    tan_half_fov: tuple[float, float]  # tangents of the half angles, horizontal and vertical (perspective)
    kind: str = "perspective"

    def ray_directions(self, image_points) -> np.ndarray:
        """Unit world directions ``[N, 3]`` through image points ``[N, 2]`` (-1 to 1 from edge to edge)."""
        image_points = np.asarray(image_points, float)
        if self.kind == "panoramic":
            longitude, latitude = image_points[:, 0] * np.pi, image_points[:, 1] * np.pi / 2
            local = np.stack([np.sin(longitude) * np.cos(latitude), np.sin(latitude),
                              -np.cos(longitude) * np.cos(latitude)], 1)
        else:
            local = np.concatenate([image_points * self.tan_half_fov, -np.ones((len(image_points), 1))], 1)
        world = local @ np.asarray(self.rotation, float).T
        return world / np.linalg.norm(world, axis=1, keepdims=True)

    def as_camera(self, width: int, height: int):
        """The perspective camera as a :class:`~demon_data.scenes.description.Camera` with a
        ``width`` x ``height`` image (OpenCV convention: x right, y down, z ahead; pixel centres at +0.5)."""
        from ..scenes.description import Camera

        r = np.diag([1.0, -1.0, -1.0]) @ np.asarray(self.rotation, float).T  # Blender's camera axes to OpenCV's
        t = -r @ np.asarray(self.position, float)
        k = np.array([[width / 2 / self.tan_half_fov[0], 0, width / 2], [0, height / 2 / self.tan_half_fov[1], height / 2],
                      [0, 0, 1]])
        return Camera(r, t, k, width, height)


def image_grid(columns: int = 32, rows: int = 24) -> np.ndarray:
    """Image points ``[rows * columns, 2]`` at the centres of a grid over the image (-1 to 1)."""
    u = (np.arange(columns) + 0.5) / columns * 2 - 1
    v = (np.arange(rows) + 0.5) / rows * 2 - 1
    return np.stack([c.ravel() for c in np.meshgrid(u, v)], 1)


def wall_yaw(normals: np.ndarray, weights=None) -> float:
    """The yaw (degrees, -45 to 45) of the walls whose horizontal normals are ``normals`` ``[N, 2+]``
    (counted by ``weights``): the mean of four times their angles, on the circle, over four, so that a
    normal and its opposite, and walls at right angles, count alike."""
    angles = np.arctan2(normals[:, 1], normals[:, 0])
    weights = np.ones(len(angles)) if weights is None else np.asarray(weights, float)
    return math.degrees(math.atan2((weights * np.sin(4 * angles)).sum(), (weights * np.cos(4 * angles)).sum()) / 4)
