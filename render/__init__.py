"""The Blender backend: the only package that imports bpy.

- :mod:`render.blender_state` builds Blender state from a
  :class:`demon_data.scenes.SceneDescription`, or loads an existing ``.blend`` file;
- :mod:`render.blender_render` renders a list of cameras with given settings to EXR files;
- :mod:`render.views` renders cameras and reads the views back (``render_and_read``), for
  both renderers;
- :mod:`render.exr` reads those EXR files back as 8-bit images, planar depth and normals
  (numpy only, no bpy);
- :mod:`render.blendswap` opens a .blend and exports its triangles, applies an annotation's
  overrides; :mod:`render.blendswap_inspection` is what ``annotate`` and
  ``check-annotations`` run in Blender; :mod:`render.demo_scenes` saves the demo interiors.

The work units that drive them are in :mod:`demon_data.jobs`. Importing this package does
not import bpy; the Blender modules do, on first use.
"""

import importlib.util
import re
import sys

from demon_data.errors import InputError

if "bpy" not in sys.modules:
    # A spawned worker inherits its parent's sys.path. Where the parent had imported bpy, that
    # path holds Blender's bundled script folders, whose pure-Python "bpy" package would
    # shadow the compiled module and fail on "import _bpy"; drop them until bpy loads.
    sys.path[:] = [p for p in sys.path if not re.search(r"[/\\]bpy[/\\][0-9.]+[/\\]scripts", p)]


def require_bpy() -> None:
    """Stop with a one-line error where Blender's Python module is not installed."""
    if importlib.util.find_spec("bpy") is None:
        raise InputError("bpy is not installed (Python 3.11: pip install 'demon-data[render]')")
