"""Blender side of .blend scenes: open one, hand its triangles to trimesh, apply an annotation's overrides.

:class:`render.blender.BlenderRenderer` opens, configures and reads a scene with these, behind the
scene-file interface (:class:`demon_data.scenes.renderer.SceneFileRenderer`); the camera checks
get its render-visible triangles (world coordinates) from :func:`scene_triangles`. Opening a
scene keeps its settings as loaded (:class:`AsLoaded`) on it, so that configuring it starts
from the file's values whatever configured it before. Importing this module does not import bpy.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass

import numpy as np

from demon_data.scenes.renderer import SceneLoadError

#: Object types whose evaluated geometry Blender can turn into a mesh.
_GEOMETRY_TYPES = {"MESH", "CURVE", "SURFACE", "META", "FONT"}


#: The scene's custom property that holds its :class:`AsLoaded` (JSON).
AS_LOADED_PROPERTY = "demon_data_as_loaded"


@dataclass
class AsLoaded:
    """What configuring a scene may change, as the file had it: every property a Cycles configure
    sets (``"owner.name"`` -> value, :func:`render.blender_render.assign`), the energy of each lamp
    and the strength of each background node of the world."""

    fields: dict
    lights: dict  # light name -> energy
    world: dict  # background node name -> strength

    @classmethod
    def capture(cls, scene) -> "AsLoaded":
        import bpy

        from . import blender_render

        world = {} if scene.world is None or scene.world.node_tree is None else {
            node.name: node.inputs["Strength"].default_value for node in _backgrounds(scene.world)}
        return cls(blender_render.read(scene, blender_render.configured_paths()),
                   {light.name: light.energy for light in bpy.data.lights}, world)

    @classmethod
    def of(cls, scene) -> "AsLoaded":
        """The settings :func:`open_scene` kept on ``scene``."""
        if AS_LOADED_PROPERTY not in scene:
            raise ValueError(f"scene {scene.name!r} was not opened by render.blend_file.open_scene")
        return cls(**json.loads(scene[AS_LOADED_PROPERTY]))


def open_scene(path):
    """Open ``path`` (replacing Blender's state) and return its active scene, its settings as loaded kept on it."""
    from . import blender_render, blender_state

    try:
        with blender_render.silenced():  # "Read blend: ..." would break the progress bars
            scene = blender_state.load_blend(path)
    except RuntimeError as error:
        raise SceneLoadError(f"{path}: Blender cannot open it: {str(error).strip().splitlines()[-1]}") from None
    scene[AS_LOADED_PROPERTY] = json.dumps(asdict(AsLoaded.capture(scene)))
    return scene


def scene_triangles(scene, skip_materials=frozenset(), one_sided=frozenset()):
    """Render-visible triangles of ``scene`` in world coordinates, after modifiers and instancing.

    Returns ``(mesh, face_objects, names)``: one trimesh, the index into ``names`` of each
    triangle's object. Triangles whose material's full name is in ``skip_materials`` (those
    camera rays pass through) are left out; ``mesh.metadata["one_sided"]`` marks (a bool per
    triangle) those of the materials ``one_sided`` (camera rays pass their back faces).
    """
    import bpy
    import trimesh

    hidden_from_render = _show_render_visible(bpy.context.view_layer)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    vertices, faces, face_objects, names, flags, offset = [], [], [], [], [], 0
    for instance in depsgraph.object_instances:
        obj = instance.object
        if obj.type not in _GEOMETRY_TYPES or obj.original.name in hidden_from_render:
            continue
        mesh = obj.to_mesh()
        try:
            mesh.calc_loop_triangles()
            count = len(mesh.loop_triangles)
            if count == 0:
                continue
            local = np.empty(len(mesh.vertices) * 3, np.float64)
            mesh.vertices.foreach_get("co", local)
            triangles = np.empty(count * 3, np.int64)
            mesh.loop_triangles.foreach_get("vertices", triangles)
            triangles = triangles.reshape(-1, 3)
            slots = np.empty(count, np.int64)
            mesh.loop_triangles.foreach_get("material_index", slots)
            skipped, sided = (_slots_of(obj, materials) for materials in (skip_materials, one_sided))
            kept = ~np.isin(slots, skipped)
            triangles, sides = triangles[kept], np.isin(slots[kept], sided)
            count = len(triangles)
        finally:
            obj.to_mesh_clear()
        if count == 0:
            continue
        matrix = np.array(instance.matrix_world, dtype=np.float64)
        local = local.reshape(-1, 3)
        vertices.append(local @ matrix[:3, :3].T + matrix[:3, 3])
        faces.append(triangles + offset)
        offset += len(local)
        face_objects.append(np.full(count, len(names)))
        flags.append(sides)
        names.append(obj.original.name)
    if not faces:
        return trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int)), np.zeros(0, int), names
    mesh = trimesh.Trimesh(np.concatenate(vertices), np.concatenate(faces), process=False)
    mesh.metadata["one_sided"] = np.concatenate(flags)
    return mesh, np.concatenate(face_objects), names


def _slots_of(obj, materials) -> list[int]:
    """The material slots of ``obj`` holding one of ``materials`` (full names)."""
    return [i for i, slot in enumerate(obj.material_slots)
            if slot.material is not None and slot.material.original.name_full in materials]


def glass_materials(names) -> set[str]:
    """Those of the materials ``names`` (full names, e.g. ``SceneFixes.see_through``) that are glass
    (:func:`render.glass.is_see_through`), not materials whose culled back faces camera rays pass."""
    import bpy

    from .glass import is_see_through

    return {m.name_full for m in bpy.data.materials if m.name_full in names and is_see_through(m)}


#: Where Blender's startup file puts its camera (2.79 and earlier, 2.80 and later), all looking the same
#: way: a camera still there is one nobody placed, no evidence of where the scene is meant to be seen from.
STARTUP_CAMERA_POSITIONS = ((7.48113, -6.50764, 5.34367), (7.35889, -6.92579, 4.95831))
STARTUP_CAMERA_FORWARD = (-0.6515582, 0.6141704, -0.4452454)


def scene_cameras(scene) -> list[tuple]:
    """The perspective and panoramic cameras of ``scene`` that someone placed, the active one first,
    then by name: where the author meant the scene to be seen from. Each is ``(name, position,
    rotation, tan_half_fov, kind)``, the fields of :class:`demon_data.blendswap.scene_cameras.SceneCamera`
    (Blender's convention: ``rotation`` is camera-to-world, looking along its -z with +y up; ``kind``
    "perspective" or "panoramic", whose ``tan_half_fov`` is unused). Other cameras are in
    :func:`other_cameras`."""
    render = scene.render
    aspect = (render.resolution_x * render.pixel_aspect_x) / max(render.resolution_y * render.pixel_aspect_y, 1e-9)
    cameras = []
    for name, obj, matrix in _camera_objects(scene):
        kind = _kind(obj, matrix)
        if kind in ("perspective", "panoramic"):
            rotation = matrix[:3, :3] / np.linalg.norm(matrix[:3, :3], axis=0)
            fov = _tan_half_fov(obj.data, aspect) if kind == "perspective" else (np.pi, np.pi / 2)
            cameras.append((name, tuple(matrix[:3, 3]), rotation, fov, kind))
    return cameras


def other_cameras(scene) -> list[str]:
    """``"NAME (why)"`` for each camera :func:`scene_cameras` leaves out: orthographic ones, and Blender's
    startup camera where the startup file puts it."""
    return [f"{name} ({kind})" for name, obj, matrix in _camera_objects(scene)
            if (kind := _kind(obj, matrix)) not in ("perspective", "panoramic")]


def _kind(obj, matrix) -> str:
    """What a camera is: "perspective", "panoramic", "orthographic", or the startup camera nobody moved."""
    forward = -matrix[:3, 2] / np.linalg.norm(matrix[:3, 2])
    if (any(np.allclose(matrix[:3, 3], position, atol=1e-3) for position in STARTUP_CAMERA_POSITIONS)
            and np.allclose(forward, STARTUP_CAMERA_FORWARD, atol=1e-3)):
        return "Blender's startup camera, where the startup file puts it"
    return {"PERSP": "perspective", "PANO": "panoramic", "ORTHO": "orthographic"}.get(obj.data.type,
                                                                                      obj.data.type.lower())


def _camera_objects(scene) -> list[tuple]:
    """``(name, object, world matrix)`` of every camera of ``scene``, the active one first, then by
    name: those linked into its collections (excluded ones too), those a collection instance
    places (a set linked from a library brings its camera so; the instance's placement is
    where it stands), and the active camera even where it is linked nowhere in the scene (Blender
    renders from it all the same)."""
    import bpy

    depsgraph = bpy.context.evaluated_depsgraph_get()
    found = {}
    own = [scene.camera] if scene.camera is not None and scene.camera.type == "CAMERA" else []
    for obj in own + [obj for obj in scene.objects if obj.type == "CAMERA"]:
        found.setdefault(obj.name, (obj, np.array(obj.evaluated_get(depsgraph).matrix_world, dtype=np.float64)))
    for instance in depsgraph.object_instances:
        if instance.is_instance and instance.object.type == "CAMERA":
            found.setdefault(instance.object.original.name,
                             (instance.object.original, np.array(instance.matrix_world, dtype=np.float64)))
    active = scene.camera.name if own else None
    return [(name, obj, matrix) for name, (obj, matrix) in sorted(found.items(), key=lambda item: (item[0] != active, item[0]))]


def _tan_half_fov(data, aspect: float) -> tuple[float, float]:
    """Tangents of a Blender camera's half angles (horizontal, vertical) for an image ``aspect`` wide."""
    fit = data.sensor_fit
    horizontal = fit == "HORIZONTAL" or (fit == "AUTO" and aspect >= 1)
    sensor = data.sensor_width if fit != "VERTICAL" else data.sensor_height
    tangent = sensor / 2 / data.lens
    return (tangent, tangent / aspect) if horizontal else (tangent * aspect, tangent)


def _show_render_visible(view_layer) -> set[str]:
    """Show in the viewport every object the render sees, so that the (viewport) depsgraph
    exports it: authors often hide a ceiling or a wall while they work. Returns the names of
    the objects the render does not see (their own or a collection's render switch is off)."""
    hidden = set()

    def walk(layer_collection, render_off):
        render_off = render_off or layer_collection.collection.hide_render
        if layer_collection.exclude:
            return
        layer_collection.hide_viewport = False
        layer_collection.collection.hide_viewport = False
        for obj in layer_collection.collection.objects:
            if render_off or obj.hide_render:
                hidden.add(obj.name)
            else:
                obj.hide_viewport = False
                obj.hide_set(False, view_layer=view_layer)
        for child in layer_collection.children:
            walk(child, render_off)

    walk(view_layer.layer_collection, False)
    return hidden


def apply_overrides(scene, overrides, loaded: AsLoaded) -> None:
    """The annotation's exposure, lamp and sky scales (:class:`demon_data.annotations.format.Overrides`),
    each of the value ``loaded`` (the file's), which stays where the annotation sets none."""
    import bpy

    # Film exposure scales the rendered radiance itself; the view transform's exposure would
    # not reach the linear EXR that the views are read from.
    scene.cycles.film_exposure = (loaded.fields["cycles.film_exposure"] if overrides.exposure is None
                                  else 2.0 ** overrides.exposure)
    light_scale = 1.0 if overrides.light_scale is None else overrides.light_scale
    for name, energy in loaded.lights.items():
        bpy.data.lights[name].energy = energy * light_scale
    world_scale = 1.0 if overrides.world_scale is None else overrides.world_scale
    for node in _backgrounds(scene.world) if loaded.world else ():
        node.inputs["Strength"].default_value = loaded.world[node.name] * world_scale


def _backgrounds(world) -> list:
    return [node for node in world.node_tree.nodes if node.type == "BACKGROUND"]
