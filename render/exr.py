"""Read a rendered multilayer EXR back in the sample conventions (numpy, no bpy).

- colour: the scene-linear ``Combined`` pass (EXR files skip Blender's view transform)
  encoded with the sRGB transfer function to 8 bits, as Blender's "Standard" view would;
- depth: the planar Z pass; the background sentinel (about 1e10) becomes +inf;
- normals: world-space ``Normal`` rotated into the OpenCV camera frame, unit length,
  flipped to face the camera.
"""

from __future__ import annotations

import numpy as np

from demon_data.codecs import open_exr
from demon_data.scenes.description import Camera

from demon_data.scenes.renderer import RenderedView

#: Z values at or beyond this are the background (Blender writes about 1e10 there).
SKY_DEPTH = 1e9


def read_channels(path) -> dict[str, np.ndarray]:
    """All channels of a multilayer EXR as ``{"Layer.Pass.C": [H, W] float32}``."""
    channels = {}
    with open_exr(str(path)) as exr:
        for part in exr.parts:
            for name, channel in part.channels.items():
                channels[name] = np.asarray(channel.pixels, dtype=np.float32)
    return channels


def _find(channels, pass_name, components):
    for layer_pass in {name.rsplit(".", 1)[0] for name in channels}:
        if layer_pass.split(".")[-1] == pass_name:
            return np.stack([channels[f"{layer_pass}.{c}"] for c in components], -1)
    return None


def linear_to_srgb8(linear: np.ndarray) -> np.ndarray:
    """The sRGB transfer function, clipped to [0, 1] and rounded to 8 bits."""
    x = np.clip(linear, 0.0, 1.0)
    encoded = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.round(encoded * 255).astype(np.uint8)


def read_render(path, camera: Camera, normals: bool = False) -> RenderedView:
    """One rendered view: 8-bit image, depth with +inf sky, optional camera-frame normals."""
    channels = read_channels(path)
    colour = _find(channels, "Combined", "RGB")
    depth = _find(channels, "Depth", "Z")
    if colour is None or depth is None:
        raise ValueError(f"{path}: no Combined or Depth pass in {sorted(channels)}")
    depth = depth[..., 0].astype(np.float32)
    depth[depth >= SKY_DEPTH] = np.inf
    result = RenderedView(linear_to_srgb8(colour), depth)
    if normals:
        world = _find(channels, "Normal", "XYZ")
        if world is None:
            raise ValueError(f"{path}: no Normal pass")
        result.normals = world_to_camera_normals(world, camera, depth)
    return result


def world_to_camera_normals(world: np.ndarray, camera: Camera, depth: np.ndarray) -> np.ndarray:
    """Rotate world normals into the camera frame; unit length, facing the camera, 0 on sky."""
    from demon_data.geometry import np as geometry

    rotated = world.astype(np.float64) @ np.asarray(camera.R, float).T
    length = np.linalg.norm(rotated, axis=-1, keepdims=True)
    rotated = np.divide(rotated, length, out=np.zeros_like(rotated), where=length > 1e-8)
    rays = geometry.backproject(np.ones(depth.shape), np.asarray(camera.K, float))
    facing_away = (rotated * rays).sum(-1, keepdims=True) > 0
    rotated = np.where(facing_away, -rotated, rotated)
    rotated[~np.isfinite(depth)] = 0.0
    return rotated.astype(np.float32)
