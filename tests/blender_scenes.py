"""Small .blend scenes the Blendswap tests build: a closed demo-style room plus extra objects."""

import json

import bpy
import numpy as np
import trimesh

from demon_data.annotations.format import Annotation, Box
from demon_data.blendswap.demo import DemoRoom, description
from demon_data.hashing import sha256_of
from render import blender_render, blender_state


def closed_room(name, length=5.0, width=4.0, height=2.6) -> DemoRoom:
    """A room without windows or furniture (lamps and objects are added in Blender)."""
    return DemoRoom(name, length, width, height, 0.0, (0.0, 0.0), "floor_wood", "plaster", windows=[], furniture=[],
                    lamps=[], look_at=((0, 0, 1), (1, 1, 1)))


def build(room: DemoRoom):
    """Build ``room`` in a fresh Blender state; returns its mesh (trimesh, world coordinates)."""
    blender_state.build_scene(description(room))
    return description(room).world_mesh()


def add_box(name, size, centre, material) -> trimesh.Trimesh:
    """A box object with ``material``; returns its triangles."""
    box = trimesh.creation.box(size)
    box.apply_translation(centre)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(box.vertices.tolist(), [], box.faces.tolist())
    mesh.materials.append(material)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return box


def principled(name, **inputs):
    material = bpy.data.materials.new(name)
    bsdf = material.node_tree.nodes["Principled BSDF"]
    for key, value in inputs.items():
        bsdf.inputs[key].default_value = value
    return material


def emission(name, strength, colour=(1.0, 0.95, 0.9)):
    material = bpy.data.materials.new(name)
    tree = material.node_tree
    node = tree.nodes.new("ShaderNodeEmission")
    node.inputs["Color"].default_value = (*colour, 1.0)
    node.inputs["Strength"].default_value = strength
    tree.links.new(node.outputs["Emission"], tree.get_output_node("CYCLES").inputs["Surface"])
    return material


def add_lamp(position, energy):
    light = bpy.data.lights.new("lamp", type="POINT")
    light.energy = energy
    obj = bpy.data.objects.new("lamp", light)
    obj.location = position
    bpy.context.scene.collection.objects.link(obj)


def save(directory, name, cameras: Box, look_at: Box):
    """Save the Blender state as ``directory/NAME.blend`` with its annotation in ``directory/annotations``."""
    path = directory / f"{name}.blend"
    with blender_render.silenced():
        bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=False, check_existing=False)
    annotation = Annotation(path.name, sha256_of(path), 1.0, (cameras,), (look_at,), name=name)
    (directory / "annotations").mkdir(exist_ok=True)
    (directory / "annotations" / f"{name}.json").write_text(json.dumps(annotation.to_json()))
    return path


def linear_luminance(image: np.ndarray) -> np.ndarray:
    """Linear Rec. 709 luminance of an 8-bit sRGB image."""
    x = np.asarray(image, np.float64) / 255.0
    linear = np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)
    return linear @ np.array([0.2126, 0.7152, 0.0722])


def add_camera(camera, active=False, collection=None):
    """A Blender camera object for a :class:`~demon_data.blendswap.scene_cameras.SceneCamera` (36 mm sensor fitted
    horizontally), linked to ``collection`` (default: the scene's); ``active`` makes it the scene's camera."""
    data = bpy.data.cameras.new(camera.name)
    data.sensor_fit, data.sensor_width = "HORIZONTAL", 36.0
    data.lens = 36.0 / 2 / camera.tan_half_fov[0]
    obj = bpy.data.objects.new(camera.name, data)
    matrix = np.eye(4)
    matrix[:3, :3], matrix[:3, 3] = camera.rotation, camera.position
    obj.matrix_world = matrix.T.tolist()  # Blender's matrices are set row by row
    (collection or bpy.context.scene.collection).objects.link(obj)
    if active:
        bpy.context.scene.camera = obj
    return obj


def add_mesh(name, mesh: trimesh.Trimesh, material, collection=None):
    """An object of ``mesh``'s triangles with ``material``, linked to ``collection`` (default: the scene's)."""
    data = bpy.data.meshes.new(name)
    data.from_pydata(mesh.vertices.tolist(), [], mesh.faces.tolist())
    data.materials.append(material)
    obj = bpy.data.objects.new(name, data)
    (collection or bpy.context.scene.collection).objects.link(obj)
    return obj


def save_blend(path):
    with blender_render.silenced():
        bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=False, check_existing=False)
    return path


def _boxes(*specs) -> trimesh.Trimesh:
    """One mesh of boxes, each ``(size, centre)``."""
    parts = []
    for size, centre in specs:
        part = trimesh.creation.box(size)
        part.apply_translation(centre)
        parts.append(part)
    return trimesh.util.concatenate(parts)


#: The interior ``windowed_interior`` builds: x in [-3, 3], y in [-2.5, 2.5], 2.7 high, open at y = -2.5.
INTERIOR = {"x": (-3.0, 3.0), "y": (-2.5, 2.5), "height": 2.7}


def _wall_with_windows(axis, at, span, height, windows, thickness=0.12):
    """Boxes of a wall at ``axis`` = ``at`` over ``span`` (along the other horizontal axis) with
    ``windows`` openings ``(from, to, sill, top)``: the wall below, above and between them."""
    pieces, edges = [], [span[0]] + [v for w in windows for v in w[:2]] + [span[1]]
    for low, high in zip(edges[::2], edges[1::2]):  # solid stretches between openings
        pieces.append((low, high, 0.0, height))
    for low, high, sill, top in windows:
        pieces += [(low, high, 0.0, sill), (low, high, top, height)]
    specs = []
    for low, high, bottom, top in pieces:
        size = [0.0, 0.0, top - bottom]
        centre = [0.0, 0.0, (bottom + top) / 2]
        size[axis], centre[axis] = thickness, at
        size[1 - axis], centre[1 - axis] = high - low, (low + high) / 2
        specs.append((size, centre))
    panes = [([0.01 if a == axis else high - low for a in (0, 1)] + [top - sill],
              [at if a == axis else (low + high) / 2 for a in (0, 1)] + [(sill + top) / 2])
             for low, high, sill, top in windows]
    return _boxes(*specs), _boxes(*panes)


def windowed_interior(path, camera):
    """Save a motel-like interior as ``path``: a floor, a ceiling, a solid wall at x-, windowed walls at
    y+ (two windows) and x+ (one), an open front at y-, glass panes in the windows, a bed, a couch, a
    table, a figure on the bed, a lamp inside and a sun, and outside a 400 x 400 landscape 0.4 below
    the floor with a car and trees; ``camera`` (a SceneCamera) is the active camera."""
    blender_state.reset()
    (x0, x1), (y0, y1), height = INTERIOR["x"], INTERIOR["y"], INTERIOR["height"]
    wall = principled("wall", **{"Base Color": (0.55, 0.6, 0.45, 1.0)})
    floor = principled("carpet", **{"Base Color": (0.45, 0.3, 0.25, 1.0), "Roughness": 0.9})
    cloth = principled("cloth", **{"Base Color": (0.7, 0.65, 0.5, 1.0)})
    dark = principled("wood", **{"Base Color": (0.25, 0.15, 0.1, 1.0)})
    glass = principled("glass", **{"Transmission Weight": 1.0, "Roughness": 0.0})
    grass = principled("grass", **{"Base Color": (0.2, 0.45, 0.15, 1.0)})
    add_mesh("floor", _boxes(((x1 - x0, y1 - y0, 0.1), (0, 0, -0.05))), floor)
    add_mesh("ceiling", _boxes(((x1 - x0, y1 - y0, 0.1), (0, 0, height + 0.05))), wall)
    add_mesh("wall x-", _boxes(((0.12, y1 - y0, height), (x0 - 0.06, 0, height / 2))), wall)
    back, back_panes = _wall_with_windows(1, y1 + 0.06, (x0 - 0.12, x1 + 0.12), height,
                                          [(-2.2, -0.8, 0.9, 2.1), (0.6, 2.2, 0.9, 2.1)])
    side, side_panes = _wall_with_windows(0, x1 + 0.06, (y0, y1), height, [(-1.0, 1.0, 0.9, 2.1)])
    add_mesh("wall y+", back, wall)
    add_mesh("wall x+", side, wall)
    add_mesh("panes", trimesh.util.concatenate([back_panes, side_panes]), glass)
    add_mesh("bed", _boxes(((2.0, 1.6, 0.5), (-1.6, 1.4, 0.25)), ((0.1, 1.6, 1.0), (-2.65, 1.4, 0.5))), cloth)
    add_mesh("figure", _boxes(((0.5, 0.35, 0.3), (-1.4, 1.3, 0.65)), ((0.25, 0.25, 0.25), (-2.0, 1.3, 0.65))), dark)
    add_mesh("couch", _boxes(((1.8, 0.8, 0.45), (1.5, -0.2, 0.225)), ((1.8, 0.2, 0.5), (1.5, 0.1, 0.7))), cloth)
    add_mesh("table", _boxes(((0.8, 0.8, 0.05), (0.8, 1.7, 0.72)), ((0.06, 0.06, 0.7), (0.8, 1.7, 0.35))), dark)
    add_mesh("landscape", _boxes(((400, 400, 0.1), (0, 0, -0.45))), grass)
    add_mesh("car", _boxes(((4.2, 1.8, 1.4), (1.0, 9.0, 0.3))), principled("paint", **{"Base Color": (0.6, 0.1, 0.1, 1.0)}))
    add_mesh("trees", _boxes(*[((0.5, 0.5, 4.0), (x, y, 1.6)) for x, y in ((-6, 14), (5, 20), (12, 6), (-15, 30))]),
             dark)
    add_lamp((0.0, 0.0, 2.3), 400.0)
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", type="SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (0.7, 0.2, 0.5)
    bpy.context.scene.collection.objects.link(sun)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 640, 480
    add_camera(camera, active=True)
    return save_blend(path)


def hallway_with_a_linked_camera(path, mesh, camera):
    """Save ``mesh`` (a hallway) and ``camera`` in a collection that only an instance (an empty)
    places in the scene, the way a set linked from a library arrives; the camera is the active one."""
    blender_state.reset()
    collection = bpy.data.collections.new("hallway set")
    add_mesh("hallway", mesh, principled("plaster", **{"Base Color": (0.7, 0.7, 0.65, 1.0)}), collection)
    obj = add_camera(camera, collection=collection)
    instance = bpy.data.objects.new("hallway instance", None)
    instance.instance_type, instance.instance_collection = "COLLECTION", collection
    bpy.context.scene.collection.objects.link(instance)
    bpy.context.scene.camera = obj
    add_lamp((3.0, 0.0, 2.2), 300.0)
    return save_blend(path)
