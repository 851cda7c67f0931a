"""Exact ray casting and shading of a :class:`SynthScene` (numpy; torch at the public boundary).

Depth is the planar camera z of the first hit through each pixel centre (+inf for sky);
images average ``supersample x supersample`` rays per pixel. Intersections are closed-form: a
plane, the slabs of yawed boxes, the quadric of spheres. A camera ray is tested only against
the objects whose projected bounds hold its pixel (the image rectangle of the object's corners,
or of a sphere's bounding cube, padded by a pixel: the image of a convex object lies inside it,
so culling changes no hit). Objects are visited in a fixed order (ground, boxes, spheres) and
one wins only when strictly nearer, so ties resolve the same way for every ray. Depth and
normals are float64; image rays float32 (colour needs no more).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from .scene import SynthScene

_EPS = 1e-9
_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float64)
#: All rays, for objects without screen bounds (rays of any origin and direction).
_EVERY_RAY = Ellipsis


@dataclasses.dataclass
class Hits:
    distance: torch.Tensor  # [N] ray parameter s (planar depth for camera rays with z = 1); inf: sky
    normal: torch.Tensor  # [N, 3] world normal, facing the ray
    surface: torch.Tensor  # [N] texture row (0 ground, then boxes, then spheres), -1 for sky


@dataclasses.dataclass
class _Rays:
    """Rays as components: ``origin`` three scalars (one camera) or arrays, ``direction`` three
    arrays of one shape (``[N]``, or ``[H, W]`` for a camera's pixels)."""

    origin: tuple
    direction: tuple

    def block(self, index):
        origin = tuple(c if np.ndim(c) == 0 else c[index] for c in self.origin)
        return origin, tuple(c[index] for c in self.direction)


@dataclasses.dataclass
class _FirstHits:
    distance: np.ndarray  # ray parameter, inf for sky
    surface: np.ndarray  # texture row, -1 for sky
    face: np.ndarray | None  # on a box: 2 * axis + (1 where the outward normal is +axis)


def _ground(rays: _Rays) -> np.ndarray:
    oz, dz = rays.origin[2], rays.direction[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(dz < -_EPS, -oz / dz, np.inf)
    return np.where((s > _EPS) & (oz > 0), s, np.inf).astype(dz.dtype)


def _box(origin, direction, centre, half, cos, sin):
    """Slab test of a box yawed by ``atan2(sin, cos)``: ray parameter (inf on a miss) and face."""
    ox, oy, oz = (o - c for o, c in zip(origin, centre))
    dx, dy, dz = direction
    local_origin = (cos * ox + sin * oy, cos * oy - sin * ox, oz)
    local_direction = (cos * dx + sin * dy, cos * dy - sin * dx, dz)
    near, far = [], []
    with np.errstate(divide="ignore", invalid="ignore"):
        for lo, ld, h in zip(local_origin, local_direction, half):
            safe = np.where(np.abs(ld) < 1e-30, ld.dtype.type(1e-30), ld)
            t1, t2 = (-h - lo) / safe, (h - lo) / safe
            near.append(np.minimum(t1, t2))
            far.append(np.maximum(t1, t2))
    t_near = np.maximum(np.maximum(near[0], near[1]), near[2])
    t_far = np.minimum(np.minimum(far[0], far[1]), far[2])
    s = np.where((t_far >= t_near) & (t_near > _EPS), t_near, np.inf)
    axis = np.where(near[0] == t_near, 0, np.where(near[1] == t_near, 1, 2))
    towards = np.choose(axis, local_direction) < 0  # the face seen is the one on the ray's side
    return s, (2 * axis + towards).astype(np.int8)


def _sphere(origin, direction, centre, radius, a):
    """Nearest root in front of the origin (inf on a miss); ``a`` is ``|direction|^2``."""
    ox, oy, oz = (o - c for o, c in zip(origin, centre))
    dx, dy, dz = direction
    b = 2 * (ox * dx + oy * dy + oz * dz)
    c = ox * ox + oy * oy + oz * oz - radius * radius
    disc = b * b - 4 * a * c
    root = np.sqrt(np.maximum(disc, 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        near, far = (-b - root) / (2 * a), (-b + root) / (2 * a)
    s = np.where(near > _EPS, near, far)
    return np.where((disc >= 0) & (s > _EPS), s, np.inf)


def _keep_nearer(hits: _FirstHits, index, s, row, face=None) -> None:
    distance = hits.distance[index]
    nearer = s < distance
    np.copyto(distance, s, where=nearer)
    np.copyto(hits.surface[index], row, where=nearer)
    if face is not None:
        np.copyto(hits.face[index], face, where=nearer)


def _first_hits(scene: SynthScene, rays: _Rays, blocks) -> _FirstHits:
    """``blocks[i]``: the rays object ``i`` (boxes, then spheres) may hit, None for none."""
    dtype = rays.direction[0].dtype.type
    distance = _ground(rays)
    hits = _FirstHits(distance, np.zeros(distance.shape, np.int64), np.zeros(distance.shape, np.int8))
    box_count = len(scene.box_yaws)
    cosines, sines = np.cos(scene.box_yaws), np.sin(scene.box_yaws)
    for i, index in enumerate(blocks[:box_count]):
        if index is not None:
            origin, direction = rays.block(index)
            s, face = _box(origin, direction, scene.box_centres[i].astype(dtype), scene.box_half_sizes[i].astype(dtype),
                           dtype(cosines[i]), dtype(sines[i]))
            _keep_nearer(hits, index, s, 1 + i, face)
    squared = sum(d * d for d in rays.direction) if len(scene.sphere_radii) else None
    for i, index in enumerate(blocks[box_count:]):
        if index is not None:
            origin, direction = rays.block(index)
            s = _sphere(origin, direction, scene.sphere_centres[i].astype(dtype), dtype(scene.sphere_radii[i]),
                        squared[index])
            _keep_nearer(hits, index, s, 1 + box_count + i)
    hits.surface[np.isinf(hits.distance)] = -1
    return hits


def _points(rays: _Rays, distance) -> tuple:
    finite = np.where(np.isinf(distance), 0, distance)
    return tuple(o + finite * d for o, d in zip(rays.origin, rays.direction))


def _face_normals(scene: SynthScene, dtype) -> np.ndarray:
    """``[1 + 6 B, 3]``: the ground's normal, then each box's faces (face ``2 * axis + outward``)."""
    cos, sin = np.cos(scene.box_yaws), np.sin(scene.box_yaws)
    zero, one = np.zeros_like(cos), np.ones_like(cos)
    axes = np.stack([np.stack([cos, sin, zero], -1), np.stack([-sin, cos, zero], -1),
                     np.stack([zero, zero, one], -1)], 1)  # [B, axis, world]
    faces = np.stack([-axes, axes], 2).reshape(-1, 3)
    return np.concatenate([[[0.0, 0.0, 1.0]], faces]).astype(dtype)


def _normals(scene: SynthScene, rays: _Rays, hits: _FirstHits, points) -> tuple:
    """World normals (x, y, z) of the first hits, facing the ray; (0, 0, 1) for sky."""
    dtype = rays.direction[0].dtype
    table = _face_normals(scene, dtype)
    box_count = len(scene.box_yaws)
    on_box = (hits.surface >= 1) & (hits.surface <= box_count)
    code = np.where(on_box, 1 + 6 * (hits.surface - 1) + hits.face, 0)
    normal = [np.take(table[:, j], code) for j in range(3)]
    on_sphere = hits.surface > box_count
    if on_sphere.any():
        sphere = hits.surface[on_sphere] - 1 - box_count
        centres, radii = scene.sphere_centres.astype(dtype), scene.sphere_radii.astype(dtype)
        for j in range(3):
            normal[j][on_sphere] = (points[j][on_sphere] - centres[sphere, j]) / radii[sphere]
    return tuple(normal)


def _light(scene: SynthScene, cosine):
    """Lambertian light for the cosine between normal and sun, with the scene's ambient floor."""
    dtype = np.asarray(cosine).dtype.type
    return dtype(scene.ambient) + dtype(1 - scene.ambient) * np.maximum(cosine, 0)


def _shade(scene: SynthScene, rays: _Rays, hits: _FirstHits, blocks) -> np.ndarray:
    """Linear RGB channels (three arrays of the rays' shape) in [0, 1]: textured Lambertian
    surfaces, a sky gradient.

    Each surface is shaded in its block of rays (``blocks`` as for :func:`_first_hits`) with
    its own texture constants and light (a box face's is a constant)."""
    dtype = rays.direction[0].dtype
    texture, sun = scene.texture, scene.sun.astype(dtype)
    waves, phases = texture.waves.astype(dtype), texture.phases.astype(dtype)
    colour_a, colour_b = texture.colour_a.astype(dtype), texture.colour_b.astype(dtype)
    horizon, zenith = scene.sky_horizon.astype(dtype), scene.sky_zenith.astype(dtype)
    up = np.sqrt(np.maximum(rays.direction[2] / np.sqrt(sum(d * d for d in rays.direction)), 0))
    colour = [horizon[j] + (zenith[j] - horizon[j]) * up for j in range(3)]
    face_light = _light(scene, _face_normals(scene, dtype) @ sun)
    box_count = len(scene.box_yaws)
    for row, index in enumerate([_EVERY_RAY, *blocks]):
        on = None if index is None else hits.surface[index] == row
        if on is None or not on.any():
            continue
        origin, direction = rays.block(index)
        distance = hits.distance[index]
        with np.errstate(invalid="ignore"):  # sky rays in the block: masked out below
            points = tuple(o + distance * d for o, d in zip(origin, direction))
            waves_dot = [sum(waves[row, k, j] * points[j] for j in range(3)) + phases[row, k] for k in range(2)]
            pattern = dtype.type(0.5) + dtype.type(0.25) * (np.sin(waves_dot[0]) + np.sin(waves_dot[1]))
        if row <= box_count:
            lit = face_light[0] if row == 0 else np.take(face_light[6 * row - 5: 6 * row + 1], hits.face[index])
        else:
            sphere = row - 1 - box_count
            centre, radius = scene.sphere_centres[sphere].astype(dtype), dtype.type(scene.sphere_radii[sphere])
            with np.errstate(invalid="ignore"):
                lit = _light(scene, sum((points[j] - centre[j]) / radius * sun[j] for j in range(3)))
        for j in range(3):
            surface = (colour_a[row, j] + (colour_b[row, j] - colour_a[row, j]) * pattern) * lit
            np.copyto(colour[j][index], surface, where=on)
    return tuple(np.clip(channel, 0, 1, out=channel) for channel in colour)


def _torch_rays(origins: torch.Tensor, directions: torch.Tensor) -> _Rays:
    o, d = origins.numpy(), directions.numpy()
    return _Rays(tuple(o[:, j] for j in range(3)), tuple(np.ascontiguousarray(d[:, j]) for j in range(3)))


def _every_ray(scene: SynthScene) -> list:
    return [_EVERY_RAY] * (len(scene.box_yaws) + len(scene.sphere_radii))


def cast(scene: SynthScene, origins: torch.Tensor, directions: torch.Tensor) -> Hits:
    """First hits of rays ``origins + s * directions`` (``[N, 3]`` each)."""
    rays = _torch_rays(origins, directions)
    hits = _first_hits(scene, rays, _every_ray(scene))
    normal = np.stack(_normals(scene, rays, hits, _points(rays, hits.distance)), -1)
    return Hits(torch.from_numpy(hits.distance), torch.from_numpy(normal), torch.from_numpy(hits.surface))


def _object_corners(scene: SynthScene) -> np.ndarray:
    """World corners ``[O, 8, 3]`` of each box, then of each sphere's bounding cube."""
    cos, sin = np.cos(scene.box_yaws)[:, None], np.sin(scene.box_yaws)[:, None]
    local = _CORNERS[None] * scene.box_half_sizes[:, None]
    box = np.stack([cos * local[..., 0] - sin * local[..., 1], sin * local[..., 0] + cos * local[..., 1],
                    local[..., 2]], -1)
    sphere = _CORNERS[None] * scene.sphere_radii[:, None, None]
    return np.concatenate([box + scene.box_centres[:, None], sphere + scene.sphere_centres[:, None]])


def _pixel_blocks(scene: SynthScene, r, t, k, height, width) -> list:
    """Per object the pixel rectangle (a pair of slices) whose centre rays may hit it, or None.

    The image of a convex object lies in the bounding box of its projected corners; one wholly
    behind the camera is never hit, one reaching behind it may cover the whole image."""
    projected = (_object_corners(scene) @ np.asarray(r).T + np.asarray(t)) @ np.asarray(k).T
    z = projected[..., 2]
    in_front, behind = (z > 1e-6).all(1), (z <= 0).all(1)
    uv = projected[..., :2] / np.where(z > 1e-6, z, 1.0)[..., None]
    limit = np.array([width, height])
    low = np.clip(np.floor(uv.min(1) - 0.5) - 1, 0, limit).astype(np.int64)  # pixel x's centre: x + 0.5
    high = np.clip(np.ceil(uv.max(1) - 0.5) + 2, 0, limit).astype(np.int64)
    blocks = []
    for front, back, (x0, y0), (x1, y1) in zip(in_front, behind, low, high):
        if back:
            blocks.append(None)
        elif not front:
            blocks.append((slice(None), slice(None)))
        else:
            blocks.append((slice(y0, y1), slice(x0, x1)) if x1 > x0 and y1 > y0 else None)
    return blocks


def _camera_rays(r, t, k, height, width, dtype) -> _Rays:
    """Rays ``R^T K^-1 [x + 0.5, y + 0.5, 1]`` through every pixel centre, as ``[H, W]`` components."""
    r = np.asarray(r, np.float64)
    m = r.T @ np.linalg.inv(np.asarray(k, np.float64))
    x = np.arange(width, dtype=np.float64)[None] + 0.5
    y = np.arange(height, dtype=np.float64)[:, None] + 0.5
    direction = tuple((m[j, 0] * x + m[j, 1] * y + m[j, 2]).astype(dtype) for j in range(3))
    centre = -r.T @ np.asarray(t, np.float64)
    return _Rays(tuple(centre.astype(dtype)), direction)


def render_depth(scene: SynthScene, r, t, k, size):
    """Planar depth ``[H, W]`` float64 and camera-frame normals ``[H, W, 3]`` through pixel centres."""
    width, height = size
    rays = _camera_rays(r, t, k, height, width, np.float64)
    hits = _first_hits(scene, rays, _pixel_blocks(scene, r, t, k, height, width))
    normal = np.stack(_normals(scene, rays, hits, _points(rays, hits.distance)), -1) @ np.asarray(r, np.float64).T
    normal[np.isinf(hits.distance)] = 0
    return hits.distance, normal


def render_image(scene: SynthScene, r, t, k, size, supersample: int = 2) -> np.ndarray:
    """An ``[H, W, 3]`` uint8 image, ``supersample^2`` rays per pixel averaged (float32 rays)."""
    width, height = size
    k_fine = np.asarray(k, np.float64).copy()
    k_fine[:2] *= supersample
    fine = (height * supersample, width * supersample)
    rays = _camera_rays(r, t, k_fine, *fine, np.float32)
    blocks = _pixel_blocks(scene, r, t, k_fine, *fine)
    channels = _shade(scene, rays, _first_hits(scene, rays, blocks), blocks)
    totals = [sum(c[i::supersample, j::supersample] for i in range(supersample) for j in range(supersample))
              for c in channels]
    return np.round(np.stack(totals, -1) * np.float32(1 / supersample**2) * 255).astype(np.uint8)
