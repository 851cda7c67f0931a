"""The renderer interface: what a work unit needs from whatever renders its views.

A renderer builds a scene (from the description it knows) and renders cameras, reading
each view back in the sample's conventions (docs/conventions.md: 8-bit sRGB, planar depth
with ``+inf`` sky, camera-frame normals). Blender is one (:class:`render.blender.BlenderRenderer`,
which also opens .blend files); the two ray casters stand in for it where no Blender is
needed (``demon_data/jobs/raycasters.py``): the synth ray caster renders synth scenes whole,
the triangle ray caster gives a scene description's exact depth, the reference for
Blender's Z pass. A job gets its renderer from its render settings
(:func:`demon_data.jobs.renderers.renderer_for`); docs/adding-a-renderer.md says how to add
one. This module imports neither bpy nor any renderer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .description import Camera


@dataclass
class RenderedView:
    image: np.ndarray | None  # [H, W, 3] uint8 sRGB; None from a renderer that makes no image
    depth: np.ndarray | None  # [H, W] float32 planar depth, +inf = sky; None where it was not asked for
    normals: np.ndarray | None = None  # [H, W, 3] float32 camera frame, or None


class Renderer(Protocol):
    def build(self, scene, width: int, height: int, timings: dict | None = None):
        """The renderer's state of ``scene`` (a description it knows), ready for
        ``width`` x ``height`` views; ``timings`` gains the seconds of each stage."""

    def render(self, state, cameras: list[Camera], timings: dict | None = None, *,
               depth: bool = True) -> list[RenderedView]:
        """One view per camera of ``cameras`` in the built ``state``. ``depth=False``: the
        caller needs no depth (a renderer that has it anyway still gives it)."""
