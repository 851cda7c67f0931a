"""Which renderer renders a job's settings: each engine of :class:`render.render_settings.RenderSettings`
and the backend behind the renderer interface (:mod:`demon_data.scenes.renderer`) that renders it.

The rendering jobs ask :func:`renderer_for` and name no backend; a new engine is one entry of
:data:`BACKENDS` (docs/adding-a-renderer.md).
"""

from __future__ import annotations

from render.blender import BlenderRenderer
from render.render_settings import RenderSettings

from ..scenes.renderer import Renderer

#: Engine -> the backend class, made with the settings.
BACKENDS = {"cycles": BlenderRenderer, "workbench": BlenderRenderer}


def renderer_for(settings: RenderSettings) -> Renderer:
    """The renderer of ``settings.engine``, rendering with ``settings``."""
    return BACKENDS[settings.engine](settings)
