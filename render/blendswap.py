"""Blender side of ``render-blendswap``: open a .blend, hand its triangles to trimesh, render cameras.

A unit of ``render-blendswap`` is one scene and a block of its pairs: open the scene with its
own materials and lights, export its render-visible triangles (world coordinates) for the
camera checks, sample the pairs with :class:`demon_data.blendswap.sampling.PairSampler`,
render both views of each with the shared backend (:mod:`render.blender_render`) and read
them back (:mod:`render.exr`). Importing this module does not import bpy.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from . import worker  # first: it clears Blender's script folders from a spawned worker's path

#: Object types whose evaluated geometry Blender can turn into a mesh.
_GEOMETRY_TYPES = {"MESH", "CURVE", "SURFACE", "META", "FONT"}


class SceneLoadError(Exception):
    """The .blend file does not open."""


def open_scene(path):
    """Open ``path`` (replacing Blender's state) and return its active scene."""
    from . import blender_render, blender_state

    try:
        with blender_render.silenced():  # "Read blend: ..." would break the progress bars
            return blender_state.load_blend(path)
    except RuntimeError as error:
        raise SceneLoadError(f"{path}: Blender cannot open it: {str(error).strip().splitlines()[-1]}") from None


def scene_triangles(scene):
    """Render-visible triangles of ``scene`` in world coordinates, after modifiers and instancing.

    Returns ``(mesh, face_objects, names)``: one trimesh, the index into ``names`` of each
    triangle's object.
    """
    import bpy
    import trimesh

    hidden_from_render = _show_render_visible(bpy.context.view_layer)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    vertices, faces, face_objects, names, offset = [], [], [], [], 0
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
        finally:
            obj.to_mesh_clear()
        matrix = np.array(instance.matrix_world, dtype=np.float64)
        local = local.reshape(-1, 3)
        vertices.append(local @ matrix[:3, :3].T + matrix[:3, 3])
        faces.append(triangles.reshape(-1, 3) + offset)
        offset += len(local)
        face_objects.append(np.full(count, len(names)))
        names.append(obj.original.name)
    if not faces:
        return trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int)), np.zeros(0, int), names
    mesh = trimesh.Trimesh(np.concatenate(vertices), np.concatenate(faces), process=False)
    return mesh, np.concatenate(face_objects), names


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


def configure(scene, settings, width: int, height: int, overrides, keep_scene_settings: bool = False) -> None:
    """Output, engine and sampling for the views, then the annotation's light and exposure tweaks.

    With ``keep_scene_settings`` only what reading the views back needs is set; the scene's own
    sampling, bounces, denoising and colour management stay as its author left them.
    """
    from . import blender_render

    if keep_scene_settings:
        blender_render.configure_output(scene, width, height, "CYCLES", settings.normals)
    else:
        blender_render.configure(scene, settings, width, height)
    apply_overrides(scene, overrides)


def apply_overrides(scene, overrides) -> None:
    import bpy

    if overrides.exposure is not None:
        # Film exposure scales the rendered radiance itself; the view transform's exposure would
        # not reach the linear EXR that the views are read from.
        scene.cycles.film_exposure = 2.0 ** overrides.exposure
    if overrides.light_scale is not None:
        for light in bpy.data.lights:
            light.energy *= overrides.light_scale
    if overrides.world_scale is not None and scene.world is not None:
        for node in scene.world.node_tree.nodes:
            if node.type == "BACKGROUND":
                node.inputs["Strength"].default_value *= overrides.world_scale


def render_cameras(scene, cameras, settings, timings: dict) -> list:
    """Render ``cameras`` in the configured ``scene`` and read the views back."""
    from . import blender_render, exr

    scratch = "/dev/shm" if Path("/dev/shm").is_dir() else None
    with tempfile.TemporaryDirectory(prefix="demon-blendswap-", dir=scratch) as directory:
        paths = blender_render.render_views(scene, cameras, settings, directory, timings)
        with worker.timed(timings, "readback"):
            return [exr.read_render(path, camera, settings.normals) for path, camera in zip(paths, cameras)]


def blendswap_unit(params: dict, unit: int):
    """Render the pair block ``unit``; see :func:`demon_data.commands.render_blendswap.job`."""
    from demon_data.annotations.checks import scene_problems
    from demon_data.annotations.format import file_sha256, parse_annotation
    from demon_data.blendswap.records import pair_sample
    from demon_data.blendswap.sampling import PairOptions, PairSampler
    from demon_data.blendswap.space import SceneSpace
    from demon_data.executors import UnitResult, unit_rng
    from demon_data.scenes import RenderSettings

    block = params["blocks"][unit]
    entry = params["scenes"][block["scene"]]
    annotation = parse_annotation(entry["annotation"], entry["annotation_file"])
    timings: dict[str, float] = {}
    with worker.timed(timings, "load"):
        if file_sha256(entry["file"]) != annotation.sha256:
            return _skipped("scene_changed")
        try:
            state = open_scene(entry["file"])
        except SceneLoadError:
            return _skipped("unreadable_blend")
        mesh, _, _ = scene_triangles(state)
    with worker.timed(timings, "sample"):
        space = SceneSpace(mesh) if len(mesh.faces) else None
        problems = scene_problems(annotation, space, mesh.bounds if space else None)
        if problems:
            return _skipped(problems[0].reason)
        width, height = params["size"]
        sampler = PairSampler(space, annotation, width, height, PairOptions(**params["cameras"]))
        pairs = sampler.sample_pairs(unit_rng(params["seed"], unit), block["pairs"])
    settings = RenderSettings(**params["render"], seed=params["seed"], threads=worker.worker_threads())
    records = []
    if pairs:
        configure(state, settings, width, height, annotation.overrides, params["keep_scene_settings"])
        views = render_cameras(state, [c for p in pairs for c in (p.camera1, p.camera2)], settings, timings)
        with worker.timed(timings, "encode"):
            for index, pair in enumerate(pairs):
                sample = pair_sample(params, unit, block["first"] + index, annotation, pair, views[2 * index],
                                     views[2 * index + 1])
                records.append(sample.encode())
    counters = {"pairs": len(records), **{f"rejected_{k}": v for k, v in sorted(sampler.rejections.items())}}
    return UnitResult(records=records, counters=counters, timings=timings)


def _skipped(reason: str):
    from demon_data.executors import UnitResult

    return UnitResult(counters={"skipped_blocks": 1, f"skipped_{reason}": 1})


def render_view(scene, camera, settings, overrides) -> np.ndarray:
    """One 8-bit view of the loaded ``scene`` (for previews)."""
    configure(scene, settings, camera.width, camera.height, overrides)
    return render_cameras(scene, [camera], settings, {})[0].image
