"""The Blender backend: the only package that imports bpy.

- :mod:`render.render_settings` says how to render (:class:`RenderSettings`) and holds each
  renderer's defaults (``PRESETS``), which the commands' flags are made from; no bpy;
- :mod:`render.blender` is Blender behind the renderer interfaces (build a scene or open a
  .blend, render cameras, read the views back; :mod:`demon_data.scenes.renderer`) that the work
  units call, the one entry point of rendering (the ray casters are the other backends,
  ``demon_data/jobs/raycasters.py``; ``demon_data/scenes/backends.py`` registers which engine is which);
- :mod:`render.blender_state` builds Blender state from a
  :class:`demon_data.scenes.SceneDescription`, or loads and saves ``.blend`` files;
- :mod:`render.blender_render` renders a list of cameras with given settings to EXR files;
- :mod:`render.exr` reads those EXR files back as 8-bit images, planar depth and normals,
  and :mod:`render.exposure` measures probe renders (numpy only, no bpy);
- :mod:`render.blend_file` opens a .blend and exports its triangles, applies an annotation's
  overrides; :mod:`render.scene_fixes` and :mod:`render.glass` prepare it for Cycles;
  :mod:`render.bake` bakes procedural textures for Workbench.

This package imports only scene descriptions (:mod:`demon_data.scenes`), the geometry and
the codecs of ``demon_data``; the work units that drive it are in :mod:`demon_data.jobs`.
Importing it does not import bpy; the Blender modules do, on first use.
"""

import importlib.abc
import importlib.util
import re
import sys

from demon_data.errors import InputError


class _CompiledBpyFirst(importlib.abc.MetaPathFinder):
    """Clears the way for the compiled bpy module when it is first imported in this process.

    A worker process starts with its parent's sys.path (spawned or forked from a forkserver,
    the path is set again as each worker starts). Where the parent had imported bpy, that path
    holds Blender's bundled script folders, whose pure-Python "bpy" package would shadow the
    compiled module and fail on "import _bpy": they are dropped just before the first import
    of bpy. Then this finder steps aside, since the compiled module adds those folders back
    and imports the package from them while it loads."""

    def find_spec(self, name, path=None, target=None):
        if name == "bpy":
            sys.path[:] = [p for p in sys.path if not re.search(r"[/\\]bpy[/\\][0-9.]+[/\\]scripts", p)]
            sys.meta_path.remove(self)
        return None  # the usual finders find it


if "bpy" not in sys.modules and not any(isinstance(finder, _CompiledBpyFirst) for finder in sys.meta_path):
    sys.meta_path.insert(0, _CompiledBpyFirst())


def require_bpy() -> None:
    """Stop with a one-line error where Blender's Python module is not installed."""
    if importlib.util.find_spec("bpy") is None:
        raise InputError("bpy is not installed (Python 3.11: pip install 'demon-data[render]')")
