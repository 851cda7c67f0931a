"""Scenes Blendswap meets in the wild, built small: glass before an object, a dark room lit by one
emissive panel, and a scene made for EEVEE (tiny renders)."""

import numpy as np
import pytest

pytest.importorskip("bpy")

import bpy  # noqa: E402
import trimesh  # noqa: E402

from blender_scenes import add_box, add_lamp, build, closed_room, emission, linear_luminance, principled, save  # noqa: E402
from demon_data.annotations.format import Box  # noqa: E402
from demon_data.cli import build_parser  # noqa: E402
from demon_data.commands.render_blendswap import job_params, plan_scenes  # noqa: E402
from demon_data.jobs.blendswap import blendswap_unit  # noqa: E402
from demon_data.sample import Sample  # noqa: E402
from demon_data.scenes import raycast  # noqa: E402
from demon_data.scenes.description import Camera  # noqa: E402
from demon_data.shards.reader import decode_member  # noqa: E402
from warping import warp_errors  # noqa: E402

pytestmark = pytest.mark.blender


def _render(directory, *options):
    args = build_parser().parse_args(["render-blendswap", "--scenes", str(directory), "--annotations",
                                      str(directory / "annotations"), "--out", "unused", "--size", "64x48", *options])
    result = blendswap_unit(job_params(args, plan_scenes(args)), 0)
    samples = [Sample.from_decoded({k: (v if k == "__key__" else decode_member(k, v)) for k, v in r.items()}).pair(2)
               for r in result.records]
    return samples, result


@pytest.fixture(scope="module")
def glass_scene(tmp_path_factory):
    """A closed room, a glass pane across it, and a textured box behind the pane."""
    directory = tmp_path_factory.mktemp("glass")
    room = build(closed_room("glass"))
    add_lamp((0.5, 0.0, 2.3), 400.0)
    pane = add_box("pane", (0.02, 3.6, 2.4), (0.3, 0.0, 1.25),
                   principled("window", **{"Transmission Weight": 1.0, "Roughness": 0.0, "IOR": 1.45}))
    block = add_box("block", (0.8, 0.8, 1.2), (-1.2, 0.0, 0.6), bpy.data.materials["material004"])  # brick
    save(directory, "glass", Box((1.6, 0.0, 1.4), (1.0, 2.4, 0.6)), Box((-1.2, 0.0, 0.8), (0.6, 0.6, 0.8)))
    return directory, room, pane, block


@pytest.mark.slow
def test_depth_behind_glass_is_what_the_image_shows(glass_scene):
    directory, room, pane, block = glass_scene
    samples, result = _render(directory, "--n", "1", "--samples", "16", "--depth2", "--seed", "1")
    assert len(samples) == 1, result.counters
    sample = samples[0]
    assert "see-through" in sample.generator["scene_fixes"]
    with_pane = raycast.intersector(trimesh.util.concatenate([room, pane, block]))
    without = raycast.intersector(trimesh.util.concatenate([room, block]))
    pane_faces = np.arange(len(room.faces), len(room.faces) + len(pane.faces))
    camera = Camera(sample.views[0].pose[:, :3], sample.views[0].pose[:, 3], sample.views[0].K, 64, 48)
    seen = raycast.cast(with_pane, camera)
    behind = raycast.cast(without, camera)
    through = np.isin(seen.triangle, pane_faces)
    assert through.mean() > 0.8  # most of the view looks through the pane (its edges may show the room beside it)
    hit = through & np.isfinite(behind.depth)
    relative = np.abs(sample.views[0].depth[hit] - behind.depth[hit]) / behind.depth[hit]
    assert np.median(relative) < 1e-3  # the Z pass gives what lies behind the glass, not the glass
    error, tested = warp_errors(sample)
    assert tested > 0.3 and error < 0.06, (error, tested)
    wrong, _ = warp_errors(sample, motion_scale=1.5)
    assert wrong > 1.5 * error


@pytest.fixture(scope="module")
def dark_scene(tmp_path_factory):
    """A closed room lit by nothing but a dim emissive panel on one wall."""
    directory = tmp_path_factory.mktemp("dark")
    build(closed_room("dark", 4.0, 4.0, 2.5))
    bpy.context.scene.world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
    add_box("panel", (0.02, 1.0, 0.6), (-1.98, 0.0, 1.6), emission("panel", 2.0))
    add_box("block", (0.7, 0.7, 0.9), (-0.8, 0.6, 0.45), bpy.data.materials["material002"])  # plaster
    save(directory, "dark", Box((1.0, 0.0, 1.4), (1.2, 2.2, 0.5)), Box((-1.2, 0.0, 1.0), (1.0, 2.4, 1.2)))
    return directory


@pytest.mark.slow
def test_exposure_brings_a_dark_room_to_mid_grey(dark_scene):
    exposed, result = _render(dark_scene, "--n", "1", "--samples", "8", "--seed", "2")
    plain, _ = _render(dark_scene, "--n", "1", "--samples", "8", "--seed", "2", "--no-auto-exposure")
    assert len(exposed) == 1 and len(plain) == 1, result.counters
    exposure = exposed[0].generator["exposure"]
    assert exposure["from"] == "probes" and exposure["stops"] > 1.0
    median = float(np.median(linear_luminance(exposed[0].views[0].image)))
    assert 0.05 < median < 0.45, median  # the target is 0.18
    assert float(np.median(linear_luminance(plain[0].views[0].image))) < 0.5 * median
    assert plain[0].generator["exposure"]["from"] == "off"


def test_eevee_scene_is_prepared_for_cycles(tmp_path):
    from render.blend_file import open_scene
    from render.scene_fixes import prepare_for_cycles

    library = tmp_path / "props.blend"
    build(closed_room("props", 2.0, 2.0, 2.0))
    from render import blender_render

    with blender_render.silenced():
        bpy.ops.wm.save_as_mainfile(filepath=str(library), compress=False, check_existing=False)
    build(closed_room("eevee"))
    with bpy.data.libraries.load(str(library), link=True) as (source, target):
        target.objects = ["floor"]
    for obj in target.objects:
        bpy.context.scene.collection.objects.link(obj)
    scene = bpy.context.scene
    scene.render.engine = "BLENDER_EEVEE"
    scene.render.use_freestyle = True
    tree = scene.world.node_tree
    tree.links.new(tree.nodes.new("ShaderNodeVolumePrincipled").outputs["Volume"],
                   tree.get_output_node("CYCLES").inputs["Volume"])
    picture = tmp_path / "picture.png"
    picture.write_bytes(b"")
    image = bpy.data.images.new("picture", 4, 4)
    image.source, image.filepath = "FILE", str(picture)
    texture = bpy.data.materials["material000"].node_tree.nodes.new("ShaderNodeTexImage")
    texture.image = image
    culled = principled("outline")
    culled.use_backface_culling = True
    add_box("hull", (0.3, 0.3, 0.3), (0, 0, 1), culled)
    cutout = principled("leaf")
    leaf_texture = cutout.node_tree.nodes.new("ShaderNodeTexImage")
    cutout.node_tree.links.new(leaf_texture.outputs["Alpha"], cutout.node_tree.nodes["Principled BSDF"].inputs["Alpha"])
    add_box("leaf", (0.3, 0.3, 0.01), (1, 0, 1), cutout)
    fake = bpy.data.materials.new("fake glass")  # EEVEE-era glass: transparent except for shadow rays
    nodes, links = fake.node_tree.nodes, fake.node_tree.links
    mix, path = nodes.new("ShaderNodeMixShader"), nodes.new("ShaderNodeLightPath")
    links.new(path.outputs["Is Shadow Ray"], mix.inputs[0])
    links.new(nodes.new("ShaderNodeBsdfTransparent").outputs["BSDF"], mix.inputs[1])
    links.new(nodes.new("ShaderNodeBsdfDiffuse").outputs["BSDF"], mix.inputs[2])
    links.new(mix.outputs["Shader"], fake.node_tree.get_output_node("CYCLES").inputs["Surface"])
    add_box("pane", (0.01, 1.0, 1.0), (-1, 0, 1), fake)
    path = save(tmp_path, "eevee", Box((0, 0, 1.4), (1, 1, 0.5)), Box((0, 0, 1), (1, 1, 1)))
    library.unlink()
    picture.unlink()

    state = open_scene(path)
    fixes = prepare_for_cycles(state)
    summary = fixes.summary
    assert "made for EEVEE" in summary and "Freestyle lines off" in summary and "world volume" in summary
    assert not state.render.use_freestyle
    assert str(library) in fixes.missing and str(picture) in fixes.missing
    assert "fake glass" in fixes.see_through and "outline" in fixes.see_through and "leaf" not in fixes.see_through
    assert "material000" not in fixes.see_through


def test_a_shape_made_by_the_random_noise_texture_is_switched_off_and_loads_alike(tmp_path):
    """Blender's Noise texture draws new values at each evaluation: a room with a cushion displaced
    by it loads with the same triangles every time, the modifier off and named in the fixes."""
    from demon_data.blendswap.space import scene_meshes
    from demon_data.jobs.renderers import scene_file_renderer_for
    from render.render_settings import RenderSettings

    build(closed_room("cushioned"))
    add_box("cushion", (0.6, 0.6, 0.2), (0, 0, 0.5), principled("cloth"))
    cushion = bpy.data.objects["cushion"]
    cushion.modifiers.new("Subdivision", "SUBSURF").levels = 3
    displace = cushion.modifiers.new("Displace", "DISPLACE")
    displace.texture, displace.strength = bpy.data.textures.new("grain", "NOISE"), 0.05
    path = save(tmp_path, "cushioned", Box((1.0, 0.0, 1.4), (1, 1, 0.5)), Box((0, 0, 0.5), (1, 1, 1)))
    loads = []
    for _ in range(2):
        renderer = scene_file_renderer_for(RenderSettings(samples=1))
        opened = renderer.open(path)
        loads.append((scene_meshes(renderer, opened)[0], opened.changes))
    (first, changes), (second, _) = loads
    assert "random Noise texture off" in changes and "cushion: Displace" in changes, changes
    assert np.array_equal(first.vertices, second.vertices) and np.array_equal(first.faces, second.faces)
    assert len(first.faces) > 12 * 60  # the cushion is still there, subdivided
