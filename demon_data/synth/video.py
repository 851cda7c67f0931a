"""Synthetic RGB-D videos with exact depth and poses, for the filter tests and benchmark.

The scene is the inside of a box room with a few boxes standing in it; every surface
carries a procedural colour pattern (a function of the 3-D surface point, so every view of a
point has the same colour). Rays through the pixel centres are intersected with the walls
and boxes exactly, giving planar depth.
A trajectory is a list of world-to-camera poses; :func:`render_video` returns images and
depth maps that :func:`demon_data.sources.sun3d.write_sequence` and
:func:`demon_data.sources.tum.write_sequence` store in the real layouts.
"""

from __future__ import annotations

import numpy as np
import torch

from demon_data import geometry

ROOM_HALF_SIZE = (2.0, 1.5, 2.5)  # x, y, z half extents in metres, centred on the origin
#: Boxes standing in the room (centre, half extents), so that depth has edges.
BOXES = (((-0.5, 0.3, 1.2), (0.3, 0.4, 0.3)), ((0.5, -0.3, 1.5), (0.25, 0.25, 0.25)),
         ((0.1, 0.6, 0.9), (0.2, 0.2, 0.2)), ((1.0, 0.5, 1.0), (0.2, 0.4, 0.3)),
         ((-1.1, -0.5, 1.8), (0.3, 0.3, 0.3)))


def _texture(points: torch.Tensor) -> torch.Tensor:
    """RGB on [0, 1] of surface points ``[..., 3]``: sums of sinusoids of several scales."""
    x, y, z = points.unbind(-1)
    channels = []
    for phase, freqs in ((0.0, (3.1, 7.3, 17.0)), (1.3, (4.7, 11.0, 23.0)), (2.9, (2.3, 9.1, 29.0))):
        value = 0.5
        for k, f in enumerate(freqs):
            value = value + 0.16 / (k + 1) ** 0.5 * torch.sin(f * (x + 0.7 * y - 0.4 * z) + phase) \
                * torch.cos(f * (0.6 * x - y + 0.9 * z) - phase)
        channels.append(value)
    return torch.stack(channels, -1).clamp(0, 1)


def render_room(K: np.ndarray, R: np.ndarray, t: np.ndarray, size: tuple[int, int],
                half_size=ROOM_HALF_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """Render one view of the room: ``(image H x W x 3 uint8, depth H x W float32)``.

    The camera centre must lie inside the room and outside the boxes.
    """
    width, height = size
    Kt = torch.as_tensor(K, dtype=torch.float64)[None]
    Rt = torch.as_tensor(R, dtype=torch.float64)[None]
    tt = torch.as_tensor(t, dtype=torch.float64)[None]
    rays = geometry.pixel_rays(Kt, height, width)[0]  # camera frame, z = 1
    directions = rays @ Rt[0]  # world frame: R^T r for each ray
    origin = geometry.camera_center(Rt, tt)[0]
    half = torch.as_tensor(half_size, dtype=torch.float64)
    safe = torch.where(directions.abs() < 1e-12, torch.full_like(directions, 1e-12), directions)
    exits = torch.maximum((half - origin) / safe, (-half - origin) / safe)
    depth = exits.min(-1).values  # camera z, since the camera-frame ray has z = 1
    for centre, extent in BOXES:
        lo = (torch.as_tensor(centre) - torch.as_tensor(extent) - origin) / safe
        hi = (torch.as_tensor(centre) + torch.as_tensor(extent) - origin) / safe
        near = torch.minimum(lo, hi).max(-1).values
        far = torch.maximum(lo, hi).min(-1).values
        hit = (near <= far) & (near > 0)
        depth = torch.where(hit, torch.minimum(depth, near), depth)
    points = origin + depth[..., None] * directions
    image = (_texture(points) * 255.0 + 0.5).to(torch.uint8).numpy()
    return image, depth.to(torch.float32).numpy()


def orbit_trajectory(count: int, step: float = 0.02, radius: float = 0.6, seed: int = 0):
    """World-to-camera poses ``(R (N,3,3), t (N,3))`` of a camera wandering inside the room.

    The centre moves about ``step`` metres per frame along a smooth loop while the camera
    looks at a slowly moving target on the far side, like a hand-held sweep.
    """
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * np.pi, 3)
    s = np.arange(count) * step / radius
    eye = np.stack([radius * np.cos(s + phase[0]), 0.3 * radius * np.sin(1.7 * s + phase[1]),
                    0.5 * radius * np.sin(s + phase[2])], 1)
    target = np.stack([1.2 * np.sin(0.5 * s), 0.3 * np.cos(0.8 * s), np.full(count, 2.4)], 1)
    R, t = geometry.look_at(torch.as_tensor(eye), torch.as_tensor(target),
                            torch.tensor([0.0, -1.0, 0.0], dtype=torch.float64).expand(count, 3))
    return R.numpy(), t.numpy()


def render_video(K: np.ndarray, R: np.ndarray, t: np.ndarray, size: tuple[int, int]):
    """Images and depth maps of every pose: two lists."""
    views = [render_room(K, R[i], t[i], size) for i in range(len(R))]
    return [v[0] for v in views], [v[1] for v in views]


def video_with_faults(count: int, size: tuple[int, int], step: float = 0.02, seed: int = 0,
                      perturbed: int | None = None, wrong_depth: tuple[int, int] | None = None,
                      looking_away: int | None = None, perturb_degrees: float = 3.0, K=None):
    """A room video (at DeMoN's intrinsics unless ``K`` is given) with planted faults.

    ``perturbed``: that frame's recorded pose is rotated by ``perturb_degrees`` about its
    camera's y axis (the image is rendered from the true pose). ``wrong_depth = (a, b)``:
    frame ``a`` carries the depth map of frame ``b``. ``looking_away``: that frame is
    rendered and posed turned by 150 degrees. Returns ``(K, images, depths, R, t)`` with the
    recorded (possibly faulty) poses.
    """
    K = geometry.demon_intrinsics(*size).numpy() if K is None else np.asarray(K, np.float64)
    R, t = orbit_trajectory(count, step=step, seed=seed)
    if looking_away is not None:
        _turn_in_place(R, t, looking_away, 150.0)
    images, depths = render_video(K, R, t, size)
    if perturbed is not None:
        _turn_in_place(R, t, perturbed, perturb_degrees)
    if wrong_depth is not None:
        depths[wrong_depth[0]] = depths[wrong_depth[1]].copy()
    return K, images, depths, R, t


def _turn_in_place(R, t, index, degrees):
    """Rotate camera ``index`` about its own y axis, keeping its centre (in place)."""
    turn = geometry.angle_axis_to_matrix(torch.tensor([0.0, np.radians(degrees), 0.0], dtype=torch.float64))
    new_R, new_t = geometry.compose_pose(torch.as_tensor(R[index]), torch.as_tensor(t[index]),
                                         turn, torch.zeros(3, dtype=torch.float64))
    R[index], t[index] = new_R.numpy(), new_t.numpy()
