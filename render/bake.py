"""Procedural materials baked into image textures, once per scene, for Workbench.

Workbench cannot evaluate shader nodes: it paints a material's single colour, or, in its
texture colour mode, the image of the material's active image-texture node at the mesh's
UVs. So before a Workbench scene renders, the procedural base colours are baked (Cycles'
diffuse-colour bake, one sample per texel, no lighting) into two images:

- an atlas for every object without UVs of its own, unwrapped together with Smart UV
  Project so that their islands share one image;
- the ground, mapped planar over the square that holds the objects plus the cameras'
  reach (``ground_reach`` beyond the outermost object) and repeated beyond it.

Objects that bring their own UV texture (assets) keep it. The baked colours are the very
albedo Cycles renders, so both engines show the same texture; only the lighting differs.
"""

from __future__ import annotations

import bpy
import numpy as np

from demon_data.scenes.description import SceneDescription

from .blender_render import silenced

GROUND = "ground"
#: Beyond the outermost object the ground keeps full texture detail over this distance
#: (scene units; Scenes11's cameras stand at most 8 from the point they look at).
GROUND_REACH = 8.0
_ISLAND_MARGIN = 0.01  # share of the atlas between UV islands
_BAKE_MARGIN = 4  # pixels the baked colours are extended beyond each island


def bake_textures(scene, description: SceneDescription, atlas_size: int, threads: int) -> None:
    """Bake the procedural objects of ``scene`` (built from ``description``) into image
    textures of ``atlas_size`` pixels (the ground gets twice as many per side), on
    ``threads`` render threads."""
    meshes = {obj.name: obj for obj in scene.objects if obj.type == "MESH"}
    own_uv = {obj.name for obj in description.objects if obj.uv is not None}
    ground = meshes.get(GROUND)
    objects = [obj for name, obj in meshes.items() if name != GROUND and name not in own_uv]
    if ground is None and not objects:
        return
    if objects:
        _smart_unwrap(objects)
        _target(objects, bpy.data.images.new("atlas", atlas_size, atlas_size))
    if ground is not None:
        _planar_ground_uv(ground, _ground_extent(description))
        _target([ground], bpy.data.images.new("ground-texture", 2 * atlas_size, 2 * atlas_size))
    _bake_colour(scene, objects + ([ground] if ground is not None else []), threads)


def _select_only(objects) -> None:
    for obj in bpy.context.view_layer.objects:
        obj.select_set(False)
    for obj in objects:
        obj.select_set(True)
    bpy.context.view_layer.objects.active = objects[0]


def _smart_unwrap(objects) -> None:
    _select_only(objects)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.uv.smart_project(island_margin=_ISLAND_MARGIN)
    bpy.ops.object.mode_set(mode="OBJECT")


def _ground_extent(description: SceneDescription) -> float:
    """Half-width of the square around the origin that the ground's image covers."""
    points = [obj.world_vertices()[:, :2] for obj in description.objects if obj.name != GROUND]
    reach = float(np.abs(np.concatenate(points)).max()) if points else 0.0
    return reach + GROUND_REACH


def _planar_ground_uv(ground, half_width: float) -> None:
    mesh = ground.data
    corners = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", corners)
    loops = np.empty(len(mesh.loops), np.int32)
    mesh.loops.foreach_get("vertex_index", loops)
    world = np.asarray(ground.matrix_world)
    xy = (corners.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3])[:, :2]
    uv = (xy[loops] + half_width) / (2 * half_width)
    layer = mesh.uv_layers.get("UVMap") or mesh.uv_layers.new(name="UVMap")
    layer.data.foreach_set("uv", uv.astype(np.float32).ravel())


def _target(objects, image) -> None:
    """Make ``image`` the active image node (the bake target and what Workbench shows) of
    every material on ``objects``."""
    for obj in objects:
        for slot in obj.material_slots:
            nodes = slot.material.node_tree.nodes
            node = nodes.new("ShaderNodeTexImage")
            node.image = image
            node.interpolation = "Linear"
            nodes.active = node


def _bake_colour(scene, objects, threads: int) -> None:
    """One diffuse-colour bake of ``objects`` joined into one mesh (one scene sync, not one per object)."""
    engine, samples = scene.render.engine, scene.cycles.samples
    scene.render.engine = "CYCLES"
    scene.render.threads_mode, scene.render.threads = "FIXED", threads
    scene.cycles.device = "CPU"
    scene.cycles.samples = 1
    scene.cycles.use_denoising = False
    _select_only(objects)
    if len(objects) > 1:
        bpy.ops.object.join()
    with silenced():
        bpy.ops.object.bake(type="DIFFUSE", pass_filter={"COLOR"}, margin=_BAKE_MARGIN, use_clear=True)
    scene.render.engine, scene.cycles.samples = engine, samples
