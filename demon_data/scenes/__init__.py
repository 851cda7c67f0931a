"""Scene descriptions in plain Python: geometry, materials, lights and cameras.

Nothing here imports Blender. :mod:`render` turns a :class:`SceneDescription` into Blender
state (how it renders: :mod:`render.render_settings`); the samplers (:mod:`.scenes11`,
:mod:`.cameras`) and the ray caster (:mod:`.raycast`) work on the same description with
trimesh alone, so scene logic is testable without bpy.
"""

from .description import Camera, Lamp, Material, MeshObject, SceneDescription, Sun, World

__all__ = ["Camera", "Lamp", "Material", "MeshObject", "SceneDescription", "Sun", "World"]
