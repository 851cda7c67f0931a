"""Depth maps by ray casting a scene's triangles with trimesh (embree when installed).

This is the independent reference for Blender's Z pass and the camera sampler's eyes:
one ray per pixel centre, planar depth, +inf where the ray escapes to the sky.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from demon_data.geometry import camera_center, pixel_rays

from .description import Camera

if TYPE_CHECKING:
    import trimesh


@dataclass
class RayCast:
    depth: np.ndarray  # [H, W] planar depth, +inf where nothing is hit
    back_facing: np.ndarray  # [H, W] bool: the first hit is a triangle's back side
    distance: np.ndarray  # [H, W] Euclidean distance from the camera centre (+inf on sky)
    triangle: np.ndarray  # [H, W] index of the first triangle hit, -1 on sky


def intersector(mesh: trimesh.Trimesh):
    """A reusable ray intersector (embree if available, else trimesh's own); where
    ``mesh.metadata["one_sided"]`` marks triangles, rays pass their back faces (:class:`OneSidedCaster`)."""
    import trimesh  # where used: the synth writer and every command's parser import this module and need no mesh

    try:
        from trimesh.ray.ray_pyembree import RayMeshIntersector

        caster = RayMeshIntersector(mesh)
    except ImportError:
        caster = trimesh.ray.ray_triangle.RayMeshIntersector(mesh)
    one_sided = mesh.metadata.get("one_sided")
    return OneSidedCaster(caster, np.asarray(one_sided, bool)) if one_sided is not None and np.any(one_sided) else caster


class OneSidedCaster:
    """A ray intersector whose rays pass the back faces of the ``one_sided`` triangles, as camera rays
    pass the back faces of a material whose author culled them (a room's black box seen from inside)."""

    def __init__(self, caster, one_sided: np.ndarray, passes: int = 8):
        self.caster, self.mesh, self.one_sided, self.passes = caster, caster.mesh, one_sided, passes

    def intersects_location(self, origins, directions, multiple_hits=False):
        """``(locations, rays, triangles)`` of each ray's first hit that is not a one-sided back face."""
        origins = np.array(np.broadcast_to(origins, np.shape(directions)), float)
        directions = np.asarray(directions, float)
        found_at, found_rays, found_triangles = [], [], []
        pending, start = np.arange(len(origins)), origins.copy()
        for _ in range(self.passes):
            hits, index, triangles = self.caster.intersects_location(start[pending], directions[pending],
                                                                     multiple_hits=False)
            rays = pending[index]
            passed = self.one_sided[triangles] & ((self.mesh.face_normals[triangles] * directions[rays]).sum(1) > 0)
            found_at.append(hits[~passed])
            found_rays.append(rays[~passed])
            found_triangles.append(triangles[~passed])
            pending = rays[passed]
            if not len(pending):
                break
            start[pending] = hits[passed] + 1e-5 * directions[pending]
        return np.concatenate(found_at), np.concatenate(found_rays), np.concatenate(found_triangles)


def pixel_rays_world(camera: Camera, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """``(centre [3], rays [H * W, 3])``: the camera centre and its rays through the pixel centres of a
    ``width`` x ``height`` grid (K rescaled to it), in world coordinates, each of length 1 at z = 1."""
    k = np.asarray(camera.K, float).copy()
    k[0] *= width / camera.width
    k[1] *= height / camera.height
    r = torch.as_tensor(np.asarray(camera.R, float))
    t = torch.as_tensor(np.asarray(camera.t, float))
    rays_camera = pixel_rays(torch.as_tensor(k)[None], height, width)[0].reshape(-1, 3)  # z = 1
    return camera_center(r, t).numpy(), (rays_camera @ r).numpy()  # R^T d: camera rays in world coordinates


def cast(caster, camera: Camera, width: int | None = None, height: int | None = None) -> RayCast:
    """Ray-cast ``camera`` through pixel centres; ``width``/``height`` rescale K to a smaller grid."""
    width, height = width or camera.width, height or camera.height
    origin, directions = pixel_rays_world(camera, width, height)
    origins = np.broadcast_to(origin, directions.shape)
    locations, ray_index, triangle_index = caster.intersects_location(origins, directions, multiple_hits=False)
    count = height * width
    depth = np.full(count, np.inf)
    distance = np.full(count, np.inf)
    back = np.zeros(count, bool)
    triangle = np.full(count, -1)
    offsets = locations - origin
    # Planar depth: the hit's distance along the ray divided by the ray's length at z = 1.
    along = np.linalg.norm(offsets, axis=1)
    depth[ray_index] = along / np.linalg.norm(directions[ray_index], axis=1)
    distance[ray_index] = along
    normals = caster.mesh.face_normals[triangle_index]
    back[ray_index] = (normals * directions[ray_index]).sum(1) > 0
    triangle[ray_index] = triangle_index
    shape = (height, width)
    return RayCast(depth.reshape(shape), back.reshape(shape), distance.reshape(shape), triangle.reshape(shape))


def hit_distances(caster, origins, directions) -> np.ndarray:
    """Distance to the first hit of each ray (+inf: none) from ``origins`` along unit ``directions``
    (``[N, 3]`` each, or one of them a single point or direction)."""
    origins, directions = np.broadcast_arrays(np.asarray(origins, float), np.asarray(directions, float))
    locations, rays, _ = caster.intersects_location(origins, directions, multiple_hits=False)
    distance = np.full(len(origins), np.inf)
    distance[rays] = np.linalg.norm(locations - origins[rays], axis=1)
    return distance


def sphere_directions(count: int = 256) -> np.ndarray:
    """``count`` unit vectors spread evenly over the sphere (a Fibonacci lattice)."""
    index = np.arange(count) + 0.5
    z = 1 - 2 * index / count
    angle = np.pi * (1 + 5**0.5) * index
    radius = np.sqrt(1 - z * z)
    return np.stack([radius * np.cos(angle), radius * np.sin(angle), z], 1)


def clearance(caster, point, directions: np.ndarray) -> float:
    """Distance from ``point`` to the nearest surface hit along ``directions`` (+inf if none).

    With 256 directions a surface is missed only if it is smaller than about a seventh of
    its distance, which is what a camera-placement check needs, at a fraction of the cost
    of an exact closest-point query.
    """
    origins = np.broadcast_to(np.asarray(point, float), directions.shape)
    locations, _, _ = caster.intersects_location(origins, directions, multiple_hits=False)
    if len(locations) == 0:
        return float("inf")
    return float(np.linalg.norm(locations - point, axis=1).min())


def view_rejection(view: RayCast, max_back_facing: float, max_sky: float) -> str | None:
    """Why a camera's check view is unusable, or None.

    ``inside_geometry``: more than ``max_back_facing`` of its hits are back faces;
    ``mostly_sky``: more than ``max_sky`` of its rays escape.
    """
    hit = np.isfinite(view.depth)
    if hit.any() and view.back_facing[hit].mean() > max_back_facing:
        return "inside_geometry"
    if 1 - hit.mean() > max_sky:
        return "mostly_sky"
    return None


def sky_fraction(view: RayCast) -> float:
    """Share of the view's rays that escape to the sky."""
    return float(np.isinf(view.depth).mean())
