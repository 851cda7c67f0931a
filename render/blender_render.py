"""Render a list of cameras with given settings; each view becomes one multilayer EXR.

The EXR holds the linear colour (``Combined``), Cycles' planar Z pass (``Depth``) and,
when asked, world-space normals (``Normal``); :mod:`render.exr` turns them into the
sample's conventions.
"""

from __future__ import annotations

import os
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import bpy
import numpy as np
import torch

from demon_data.geometry import blender_to_opencv_camera_to_world, camera_center
from demon_data.scenes.description import Camera

from .render_settings import RenderSettings

#: Sensor width in mm; any value works, the focal length is expressed relative to it.
_SENSOR_WIDTH = 36.0


def configure(scene, settings: RenderSettings, width: int, height: int) -> None:
    """Engine, sampling, passes, colour management and EXR output for ``scene``."""
    assign(scene, render_fields(settings, width, height))


def render_fields(settings: RenderSettings, width: int, height: int) -> dict:
    """Every scene property :func:`configure` sets, ``"owner.name"`` -> value (owners: :func:`assign`)."""
    engine = "CYCLES" if settings.engine == "cycles" else "BLENDER_WORKBENCH"
    fields = {
        **output_fields(width, height, engine, settings.normals),
        "render.threads_mode": "FIXED",
        "render.threads": settings.threads,
        "render.use_persistent_data": settings.persistent_data,
        "render.film_transparent": False,
        "render.filter_size": settings.pixel_filter_width,
    }
    if settings.engine == "cycles":
        return {**fields, **{f"cycles.{name}": value for name, value in _cycles_values(settings).items()}}
    return {
        **fields,
        "shading.light": "STUDIO",
        "shading.background_type": "WORLD",
        "shading.color_type": "TEXTURE" if settings.workbench_texture_size else "MATERIAL",  # baked: render/bake.py
        "shading.use_world_space_lighting": True,  # lighting fixed in the world, not to the view
        "shading.show_shadows": True,
        "shading.show_cavity": False,
        "shading.show_specular_highlight": False,
        "display.render_aa": settings.workbench_aa,
    }


def _cycles_values(settings: RenderSettings) -> dict:
    return {
        "device": "CPU",
        "samples": settings.samples,
        "use_adaptive_sampling": settings.adaptive_threshold > 0,
        "adaptive_threshold": settings.adaptive_threshold,
        "adaptive_min_samples": settings.adaptive_min_samples,
        "use_light_tree": settings.light_tree,
        "seed": settings.seed,
        "use_animated_seed": False,
        "use_denoising": settings.denoise,
        "max_bounces": settings.max_bounces,
        "diffuse_bounces": settings.diffuse_bounces,
        "glossy_bounces": settings.glossy_bounces,
        "transmission_bounces": 0,
        "volume_bounces": 0,
        "transparent_max_bounces": 2,
        "caustics_reflective": False,
        "caustics_refractive": False,
        "sample_clamp_indirect": settings.clamp_indirect,
    }


def output_fields(width: int, height: int, engine: str = "CYCLES", normals: bool = False) -> dict:
    """Only what reading the views back needs: engine, size, passes, 32-bit multilayer EXR.

    Everything else keeps the scene's own values (``--scene-settings`` renders this way).
    """
    return {
        "render.engine": engine,
        "render.resolution_x": width,
        "render.resolution_y": height,
        "render.resolution_percentage": 100,
        "render.pixel_aspect_x": 1.0,
        "render.pixel_aspect_y": 1.0,
        "layer.use_pass_combined": True,
        "layer.use_pass_z": True,
        "layer.use_pass_normal": normals,
        "image.media_type": "MULTI_LAYER_IMAGE",  # before the format, which it limits
        "image.file_format": "OPEN_EXR_MULTILAYER",
        "image.color_depth": "32",
        "image.exr_codec": "NONE",
    }


def configured_paths() -> list[str]:
    """Every property a Cycles :func:`configure` sets, and the film exposure (an annotation's override)."""
    return [*render_fields(RenderSettings(), 1, 1), "cycles.film_exposure"]


def _owners(scene) -> dict:
    return {"render": scene.render, "image": scene.render.image_settings, "layer": scene.view_layers[0],
            "cycles": scene.cycles, "display": scene.display, "shading": scene.display.shading}


def assign(scene, fields: dict) -> None:
    """Set ``fields`` (``"owner.name"`` -> value, in order) on ``scene``; the owners are the scene's
    render and image settings, its first view layer, its Cycles, display and Workbench shading settings."""
    owners = _owners(scene)
    for path, value in fields.items():
        owner, name = path.split(".")
        setattr(owners[owner], name, value)


def read(scene, paths) -> dict:
    """The values of ``paths`` (as in :func:`assign`) on ``scene``."""
    owners = _owners(scene)
    return {path: getattr(owners[path.split(".")[0]], path.split(".")[1]) for path in paths}


def set_camera(scene, camera: Camera, settings: RenderSettings) -> bpy.types.Object:
    """Place Blender's camera so that its projection equals ``camera.K`` exactly.

    Blender cameras look down local -Z with +Y up (docs/conventions.md, Cameras). With the
    sensor fitted horizontally, the focal length in pixels is ``lens / sensor_width * W``
    and a shift moves the principal point by ``shift * W`` pixels in both axes.
    """
    k = np.asarray(camera.K, float)
    width, height = camera.width, camera.height
    if abs(k[0, 0] - k[1, 1]) > 1e-6 * k[0, 0] or abs(k[0, 1]) > 1e-12:
        raise ValueError(f"Blender cameras need square pixels and no skew; got K={k.tolist()}")
    obj = scene.camera
    if obj is None:
        obj = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
        scene.collection.objects.link(obj)
        scene.camera = obj
    data = obj.data
    data.type = "PERSP"
    data.sensor_fit = "HORIZONTAL"
    data.sensor_width = _SENSOR_WIDTH
    data.lens = k[0, 0] / width * _SENSOR_WIDTH
    data.shift_x = (width / 2 - k[0, 2]) / width
    data.shift_y = (k[1, 2] - height / 2) / width
    data.clip_start = settings.clip_start
    data.clip_end = settings.clip_end
    obj.matrix_world = camera_to_world_blender(camera).T.tolist()  # Blender: column vectors
    return obj


def camera_to_world_blender(camera: Camera) -> np.ndarray:
    """Blender's 4x4 camera-to-world matrix for an OpenCV world-to-camera pose."""
    r = torch.as_tensor(np.asarray(camera.R, float))
    t = torch.as_tensor(np.asarray(camera.t, float))
    opencv = torch.eye(4, dtype=torch.float64)
    opencv[:3, :3] = r.T
    opencv[:3, 3] = camera_center(r, t)
    return blender_to_opencv_camera_to_world(opencv).numpy()  # the axis flip is its own inverse


def render_views(
    scene, cameras: list[Camera], settings: RenderSettings, directory: str | Path, timings: dict | None = None
) -> list[Path]:
    """Render every camera of ``cameras`` to ``directory/view{i:03d}.exr``; returns the paths.

    ``timings`` (optional) accumulates the seconds spent inside Blender's renderer.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for index, camera in enumerate(cameras):
        if (camera.width, camera.height) != (scene.render.resolution_x, scene.render.resolution_y):
            raise ValueError("all cameras must have the configured resolution")
        set_camera(scene, camera, settings)
        path = directory / f"view{index:03d}.exr"
        scene.render.filepath = str(path)
        start = time.perf_counter()
        with silenced():
            bpy.ops.render.render(write_still=True)
        if timings is not None:
            timings["render"] = timings.get("render", 0.0) + time.perf_counter() - start
        paths.append(path)
    return paths


@contextmanager
def silenced():
    """Keep Blender's per-render log lines (and Mesa's EGL chatter) off the terminal.

    Errors still arrive as Python exceptions from ``bpy.ops``.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        os.dup2(null.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
