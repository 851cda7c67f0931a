"""Which renderer renders a job's settings: the backend registered for the engine of its
:class:`render.render_settings.RenderSettings` (:mod:`demon_data.scenes.backends`), behind the
renderer interfaces (:mod:`demon_data.scenes.renderer`).

The rendering jobs ask :func:`renderer_for` (scene descriptions) or :func:`scene_file_renderer_for`
(real .blend scenes) and name no backend; a new engine is one registration
(docs/adding-a-renderer.md).
"""

from __future__ import annotations

import importlib
import os

from render.render_settings import RenderSettings

from ..errors import InputError
from ..scenes.backends import BACKENDS, scene_file_engines
from ..scenes.renderer import Renderer, SceneFileRenderer


def renderer_for(settings: RenderSettings) -> Renderer:
    """The renderer of ``settings.engine``, rendering with ``settings`` (its backend's module is imported here)."""
    module, name = BACKENDS[settings.engine].renderer.split(":")
    return getattr(importlib.import_module(module), name)(settings)


def scene_file_renderer_for(settings: RenderSettings) -> SceneFileRenderer:
    """The renderer of ``settings.engine`` where its backend renders real .blend scenes; else an
    :class:`InputError` that says so in one line."""
    if not BACKENDS[settings.engine].scene_files:
        raise InputError(f"the {settings.engine} engine does not render .blend scenes; "
                         f"choose {' or '.join(scene_file_engines())}")
    return renderer_for(settings)


def worker_threads() -> int:
    """Render threads: the executor's per-worker count, else every core (in-process runs).

    Mesa's software OpenGL (Workbench) reads its own thread count when Blender first opens
    a context; it gets the same number.
    """
    threads = int(os.environ.get("DEMON_WORKER_THREADS", 0)) or len(os.sched_getaffinity(0))
    os.environ.setdefault("LP_NUM_THREADS", str(threads))
    return threads
