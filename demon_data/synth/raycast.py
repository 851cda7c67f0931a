"""Exact ray casting and shading of a :class:`SynthScene` in torch (float64).

Depth is the planar camera z of the first hit through each pixel centre (+inf for sky);
images average ``supersample x supersample`` rays per pixel.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from ..geometry import camera_center, pixel_rays
from .scene import SynthScene

_CHUNK = 1 << 16
_EPS = 1e-9


@dataclasses.dataclass
class Hits:
    distance: torch.Tensor  # [N] ray parameter s (planar depth for camera rays with z = 1); inf: sky
    normal: torch.Tensor  # [N, 3] world normal, facing the ray
    surface: torch.Tensor  # [N] texture row (0 ground, then boxes, then spheres), -1 for sky


def _t(array, like: torch.Tensor | None = None) -> torch.Tensor:
    return torch.as_tensor(np.asarray(array), dtype=torch.float64 if like is None else like.dtype)


def _closest(current: Hits, distance, normal, surface) -> Hits:
    better = distance < current.distance
    return Hits(
        torch.where(better, distance, current.distance),
        torch.where(better[:, None], normal, current.normal),
        torch.where(better, surface, current.surface),
    )


def _ground(origins, directions):
    s = torch.where(directions[:, 2] < -_EPS, -origins[:, 2] / directions[:, 2], torch.full_like(origins[:, 2], np.inf))
    s = torch.where((s > _EPS) & (origins[:, 2] > 0), s, torch.full_like(s, np.inf))
    normal = torch.zeros_like(origins)
    normal[:, 2] = 1
    return s, normal, torch.zeros_like(s, dtype=torch.long)


def _spheres(origins, directions, centres, radii, first_row):
    if len(radii) == 0:
        return None
    oc = origins[:, None, :] - centres[None]
    a = (directions * directions).sum(-1, keepdim=True)
    b = 2 * (oc * directions[:, None, :]).sum(-1)
    c = (oc * oc).sum(-1) - radii[None] ** 2
    disc = b * b - 4 * a * c
    root = torch.sqrt(disc.clamp_min(0))
    near = (-b - root) / (2 * a)
    far = (-b + root) / (2 * a)
    s = torch.where(near > _EPS, near, far)
    s = torch.where((disc >= 0) & (s > _EPS), s, torch.full_like(s, np.inf))
    s, index = s.min(1)
    points = origins + s[:, None] * directions
    normal = (points - centres[index]) / radii[index, None]
    return s, normal, index + first_row


def _boxes(origins, directions, centres, half_sizes, yaws, first_row):
    if len(yaws) == 0:
        return None
    cos, sin = torch.cos(yaws), torch.sin(yaws)
    zero, one = torch.zeros_like(cos), torch.ones_like(cos)
    # Rows of world-to-box rotations (rotation by -yaw about z).
    to_box = torch.stack([torch.stack([cos, sin, zero], -1), torch.stack([-sin, cos, zero], -1),
                          torch.stack([zero, zero, one], -1)], -2)
    local_origin = torch.einsum("bij,nbj->nbi", to_box, origins[:, None, :] - centres[None])
    local_direction = torch.einsum("bij,nj->nbi", to_box, directions)
    safe = torch.where(local_direction.abs() < 1e-30, torch.full_like(local_direction, 1e-30), local_direction)
    t1 = (-half_sizes[None] - local_origin) / safe
    t2 = (half_sizes[None] - local_origin) / safe
    t_near, axis = torch.minimum(t1, t2).max(-1)
    t_far = torch.maximum(t1, t2).min(-1).values
    s = torch.where((t_far >= t_near) & (t_near > _EPS), t_near, torch.full_like(t_near, np.inf))
    s, index = s.min(1)
    picked_axis = axis.gather(1, index[:, None])[:, 0]
    rows = torch.arange(len(s))
    sign = -torch.sign(local_direction[rows, index, picked_axis])
    local_normal = torch.zeros(len(s), 3, dtype=origins.dtype)
    local_normal[rows, picked_axis] = sign
    normal = torch.einsum("nji,nj->ni", to_box[index], local_normal)
    return s, normal, index + first_row


def cast(scene: SynthScene, origins: torch.Tensor, directions: torch.Tensor) -> Hits:
    """First hits of rays ``origins + s * directions`` (``[N, 3]`` each)."""
    hits = Hits(*_ground(origins, directions))
    box_count = len(scene.box_yaws)
    for found in (
        _boxes(origins, directions, *(_t(a, origins) for a in (scene.box_centres, scene.box_half_sizes, scene.box_yaws)), 1),
        _spheres(origins, directions, _t(scene.sphere_centres, origins), _t(scene.sphere_radii, origins), 1 + box_count),
    ):
        if found is not None:
            hits = _closest(hits, *found)
    hits.surface = torch.where(torch.isinf(hits.distance), torch.full_like(hits.surface, -1), hits.surface)
    return hits


def shade(scene: SynthScene, origins, directions, hits: Hits) -> torch.Tensor:
    """Linear RGB ``[N, 3]`` in [0, 1]: textured Lambertian surfaces, a sky gradient."""
    texture = scene.texture
    row = hits.surface.clamp_min(0)
    points = origins + torch.nan_to_num(hits.distance, posinf=0.0)[:, None] * directions
    waves = _t(texture.waves, origins)[row]
    phases = _t(texture.phases, origins)[row]
    pattern = 0.5 + 0.25 * torch.sin(torch.einsum("nkj,nj->nk", waves, points) + phases).sum(-1)
    colour_a, colour_b = _t(texture.colour_a, origins)[row], _t(texture.colour_b, origins)[row]
    albedo = colour_a + (colour_b - colour_a) * pattern[:, None]
    light = scene.ambient + (1 - scene.ambient) * (hits.normal @ _t(scene.sun, origins)).clamp_min(0)
    surface = albedo * light[:, None]
    up = (directions[:, 2] / directions.norm(dim=-1)).clamp_min(0).sqrt()[:, None]
    horizon, zenith = _t(scene.sky_horizon, origins), _t(scene.sky_zenith, origins)
    sky = horizon + (zenith - horizon) * up
    return torch.where((hits.surface >= 0)[:, None], surface, sky).clamp(0, 1)


def _camera_rays(r, t, k, height, width):
    rays = pixel_rays(_t(k)[None], height, width)[0].reshape(-1, 3)
    directions = rays @ _t(r)  # R^T ray, row-wise
    origins = camera_center(_t(r), _t(t)).expand_as(directions)
    return origins, directions


def _chunks(function, origins, directions):
    parts = [function(origins[i : i + _CHUNK], directions[i : i + _CHUNK]) for i in range(0, len(origins), _CHUNK)]
    return [torch.cat(items) for items in zip(*parts)]


def render_depth(scene: SynthScene, r, t, k, size):
    """Planar depth ``[H, W]`` float64 and camera-frame normals ``[H, W, 3]`` through pixel centres."""
    width, height = size
    origins, directions = _camera_rays(r, t, k, height, width)

    def depth_and_normal(o, d):
        hits = cast(scene, o, d)
        return hits.distance, hits.normal

    depth, normal = _chunks(depth_and_normal, origins, directions)
    normal_camera = normal @ _t(r).T
    normal_camera = torch.where(torch.isinf(depth)[:, None], torch.zeros_like(normal_camera), normal_camera)
    return depth.reshape(height, width).numpy(), normal_camera.reshape(height, width, 3).numpy()


def render_image(scene: SynthScene, r, t, k, size, supersample: int = 2) -> np.ndarray:
    """An ``[H, W, 3]`` uint8 image, ``supersample^2`` rays per pixel averaged (float32 rays)."""
    width, height = size
    k_fine = np.asarray(k, np.float64).copy()
    k_fine[:2] *= supersample
    origins, directions = _camera_rays(r, t, k_fine, height * supersample, width * supersample)
    origins, directions = origins.float(), directions.float()  # colour needs no float64
    (colour,) = _chunks(lambda o, d: (shade(scene, o, d, cast(scene, o, d)),), origins, directions)
    colour = colour.reshape(height, supersample, width, supersample, 3).mean((1, 3))
    return np.round(colour.numpy() * 255).astype(np.uint8)
