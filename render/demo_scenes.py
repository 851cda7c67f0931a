"""Build the demo interiors of :mod:`demon_data.blendswap.demo` in Blender and save them as .blend files."""

from __future__ import annotations

from pathlib import Path

import bpy

from demon_data.blendswap.demo import DemoRoom, description, world_lamps

from . import blender_render, blender_state


def build_room(room: DemoRoom) -> bpy.types.Scene:
    """Reset Blender and build the room: meshes and materials by the shared backend, then its lamps."""
    scene = blender_state.build_scene(description(room))
    for index, lamp in enumerate(world_lamps(room)):
        light = bpy.data.lights.new(f"lamp{index}", type="POINT")
        light.energy = lamp.energy
        light.color = lamp.color
        light.shadow_soft_size = lamp.radius
        obj = bpy.data.objects.new(f"lamp{index}", light)
        obj.location = lamp.position
        scene.collection.objects.link(obj)
    return scene


def save_room(room: DemoRoom, path: str | Path) -> Path:
    """Build ``room`` and save it (uncompressed) to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    build_room(room)
    with blender_render.silenced():  # "Info: Saved as ..." would break the progress bar
        bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=False, check_existing=False)
    return path
