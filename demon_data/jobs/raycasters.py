"""The two ray casters behind the renderer interface (:mod:`demon_data.scenes.renderer`), where they stand in
for Blender.

- :class:`SynthRayCaster` renders synth scenes whole (``demon_data/synth/raycast.py``):
  exact depth and normals, supersampled images; the ``synth`` writer renders with it.
- :class:`TriangleRayCaster` gives the exact planar depth of a scene description's triangles
  (``demon_data/scenes/raycast.py``) and no image: the reference for Blender's Z pass.

Thin adapters: the ray casters themselves know nothing of the interface.
"""

from __future__ import annotations

import numpy as np

from ..scenes.renderer import RenderedView

from ..scenes import raycast
from ..synth.raycast import render_depth, render_image


class SynthRayCaster:
    """A :class:`demon_data.synth.scene.SynthScene` ray-cast exactly, ``supersample``^2 rays per image pixel."""

    def __init__(self, supersample: int = 2):
        self.supersample = supersample

    def build(self, scene, width: int | None = None, height: int | None = None, timings: dict | None = None):
        return scene  # the ray caster reads the scene as it is

    def render(self, scene, cameras, timings: dict | None = None, *, depth: bool = True) -> list[RenderedView]:
        views = []
        for camera in cameras:
            pose, size = (camera.R, camera.t, camera.K), (camera.width, camera.height)
            planar, normals = render_depth(scene, *pose, size) if depth else (None, None)
            image = render_image(scene, *pose, size, self.supersample)
            views.append(RenderedView(image, None if planar is None else planar.astype(np.float32),
                                      None if normals is None else normals.astype(np.float32)))
        return views


class TriangleRayCaster:
    """A :class:`demon_data.scenes.SceneDescription`'s triangles ray-cast with trimesh: depth only."""

    def build(self, description, width: int | None = None, height: int | None = None, timings: dict | None = None):
        return raycast.intersector(description.world_mesh())

    def render(self, caster, cameras, timings: dict | None = None, *, depth: bool = True) -> list[RenderedView]:
        return [RenderedView(None, raycast.cast(caster, camera).depth.astype(np.float32)) for camera in cameras]
