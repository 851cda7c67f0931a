"""The renderer backends, each registered once: the engine it renders, its class, and whether
it also renders real scene files.

A :class:`Backend` names its class by module and name rather than importing it, so that the
registry sits below every backend: the render settings (:mod:`render.render_settings`) take
their engine choices from it without importing a renderer, and a backend's module is imported
only when a renderer of its engine is made (:func:`demon_data.jobs.renderers.renderer_for`).
A new renderer is its module and one :func:`register_backend` call at the end of this file
(docs/adding-a-renderer.md).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Backend:
    engine: str  # the name ``RenderSettings.engine`` and ``--engine`` give it
    #: ``"module:Class"``: a :class:`demon_data.scenes.renderer.Renderer`, made with the ``RenderSettings``
    renderer: str
    #: Also a :class:`demon_data.scenes.renderer.SceneFileRenderer`: opens real .blend scenes (``render-blendswap``).
    scene_files: bool = False


#: Engine -> its backend, in registration order.
BACKENDS: dict[str, Backend] = {}


def register_backend(backend: Backend) -> None:
    if backend.engine in BACKENDS:
        raise ValueError(f"engine {backend.engine!r} is registered twice")
    BACKENDS[backend.engine] = backend


def scene_file_engines() -> list[str]:
    """The engines whose backend renders real .blend scenes."""
    return [engine for engine, backend in BACKENDS.items() if backend.scene_files]


register_backend(Backend("cycles", "render.blender:BlenderRenderer", scene_files=True))
# Real scenes are prepared for Cycles and exposed through its film (render/scene_fixes.py, render/exposure.py).
register_backend(Backend("workbench", "render.blender:BlenderRenderer"))
