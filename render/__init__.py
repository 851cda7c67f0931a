"""The Blender backend: the only package that imports bpy.

- :mod:`render.blender_state` builds Blender state from a
  :class:`demon_data.scenes.SceneDescription`, or loads an existing ``.blend`` file;
- :mod:`render.blender_render` renders a list of cameras with given settings to EXR files;
- :mod:`render.exr` reads those EXR files back as 8-bit images, planar depth and normals
  (numpy only, no bpy);
- :mod:`render.worker` holds the executor unit functions of the rendering commands.

Importing this package does not import bpy; the Blender modules do, on first use.
"""
