"""The renderer interface: what a work unit needs from whatever renders its views.

A renderer builds a scene (from the description it knows) and renders cameras, reading
each view back in the sample's conventions (docs/conventions.md: 8-bit sRGB, planar depth
with ``+inf`` sky, camera-frame normals). A scene-file renderer also opens real scenes
(.blend files, ``render-blendswap``) and tells what the camera sampler needs of them: the
triangles camera rays meet, the scene's own cameras; it configures and exposes the opened
scene, then renders it the same way. Blender is one of each; the two ray casters stand in
for it where no Blender is needed (``demon_data/jobs/raycasters.py``): the synth ray caster
renders synth scenes whole, the triangle ray caster gives a scene description's exact depth,
the reference for Blender's Z pass. Which class renders which engine is registered in
:mod:`demon_data.scenes.backends`; a job gets its renderer from its render settings
(:func:`demon_data.jobs.renderers.renderer_for`, :func:`~demon_data.jobs.renderers.scene_file_renderer_for`);
docs/adding-a-renderer.md says how to add one. This module imports neither bpy nor any renderer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from .description import Camera

if TYPE_CHECKING:  # the annotations only: the synth writer imports this module and builds no mesh
    import trimesh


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


class SceneLoadError(Exception):
    """A scene file does not open (the message names it)."""


@dataclass
class OpenedFile:
    """A real scene file as a :class:`SceneFileRenderer` opened it."""

    state: object  # the renderer's state of the scene, which its other methods take
    changes: str  # what was changed so that it renders as its author meant, one line (each sample's meta keeps it)
    see_through: frozenset[str]  # the materials camera rays pass: glass, and back faces the author culled
    panes: frozenset[str]  # those of them that are glass
    metres_per_unit: float | None = None  # the length of one scene unit as the file states it (None: it does not)


@runtime_checkable
class SceneFileRenderer(Renderer, Protocol):
    def open(self, path) -> OpenedFile:
        """Open the scene file ``path`` (:class:`SceneLoadError` where it does not open), ready to render
        as its author meant."""

    def triangles(self, state, leave_out: frozenset[str] = frozenset(),
                  one_sided: frozenset[str] = frozenset()) -> trimesh.Trimesh:
        """The render-visible triangles of the opened ``state`` in world coordinates, without those of the
        materials ``leave_out`` (e.g. ``OpenedFile.panes``); those of ``one_sided`` (e.g. the culled
        ones, ``see_through - panes``) are marked in ``mesh.metadata["one_sided"]``, a bool per
        triangle: camera rays pass their back faces (:func:`demon_data.scenes.raycast.intersector`)."""

    def cameras(self, state) -> list[tuple]:
        """The scene's own perspective cameras, the active one first: ``(name, position, rotation,
        tan_half_fov)`` each, the fields of :class:`demon_data.blendswap.scene_cameras.SceneCamera`."""

    def other_cameras(self, state) -> list[str]:
        """``"NAME (kind)"`` of each camera :meth:`cameras` leaves out (orthographic, panoramic)."""

    def configure(self, state, width: int, height: int, overrides, keep_scene_settings: bool = False,
                  persistent: bool = True) -> None:
        """Ready ``state`` for ``width`` x ``height`` views with the renderer's settings (with
        ``keep_scene_settings``: the scene's own sampling) and an annotation's ``overrides``
        (:class:`demon_data.annotations.format.Overrides`: exposure, lamp and sky scales), from the file
        as it was opened whatever configured it before; ``persistent`` keeps the scene synchronised
        between views."""

    def probe_exposure(self, state, cameras: list[Camera], overrides) -> tuple[float, float]:
        """``(stops, median)``: the exposure of ``state`` from probe renders of ``cameras``' poses, and the
        probes' median luminance before it."""
