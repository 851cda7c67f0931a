"""Render cameras in a built Blender scene and read the views back: one path for both renderers.

``render-scenes11`` builds its state from a scene description, ``render-blendswap`` opens a
.blend; either way :func:`render_and_read` renders the cameras to EXR files in a scratch
folder (in memory where ``/dev/shm`` exists) and reads them back as images, planar depth
and normals.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from demon_data.executors import timed


def worker_threads() -> int:
    """Render threads: the executor's per-worker count, else every core (in-process runs).

    Mesa's software OpenGL (Workbench) reads its own thread count when Blender first opens
    a context; it gets the same number.
    """
    threads = int(os.environ.get("DEMON_WORKER_THREADS", 0)) or len(os.sched_getaffinity(0))
    os.environ.setdefault("LP_NUM_THREADS", str(threads))
    return threads


def render_and_read(state, cameras, settings, timings: dict | None = None) -> list:
    """Render ``cameras`` in the configured Blender scene ``state`` and read the views back.

    Returns one :class:`render.exr.RenderedView` per camera; ``timings`` gains the render
    stages and ``readback``.
    """
    from . import blender_render, exr

    timings = {} if timings is None else timings
    scratch = "/dev/shm" if Path("/dev/shm").is_dir() else None
    with tempfile.TemporaryDirectory(prefix="demon-render-", dir=scratch) as directory:
        paths = blender_render.render_views(state, cameras, settings, directory, timings)
        with timed(timings, "readback"):
            return [exr.read_render(path, camera, settings.normals) for path, camera in zip(paths, cameras)]
