"""The renderer interface: one settings module, one entry point, renderers that stand in for each other."""

import ast
import importlib.util
from pathlib import Path

import numpy as np
import pytest
import trimesh

from demon_data.cli import build_parser
from demon_data.geometry import np as geometry
from demon_data.jobs.raycasters import SynthRayCaster, TriangleRayCaster
from demon_data.cli import main
from demon_data.jobs.renderers import renderer_for, scene_file_renderer_for
from demon_data.scenes import Camera, Material, MeshObject, SceneDescription
from demon_data.scenes.backends import BACKENDS, scene_file_engines
from demon_data.scenes.renderer import SceneFileRenderer
from demon_data.synth.scene import SynthSceneOptions, sample_scene
from render.render_settings import ENGINES, PRESETS, RenderSettings

ROOT = Path(__file__).resolve().parents[1]
RENDER = ROOT / "render"
#: The renderer interface, beside the scene descriptions.
INTERFACE = ROOT / "demon_data" / "scenes" / "renderer.py"
#: Where the backends are registered (names, not imports).
REGISTRY = ROOT / "demon_data" / "scenes" / "backends.py"
#: What renders real .blend scenes: they ask for a renderer by its settings, as the Scenes11 job does.
SCENE_FILE_USERS = (ROOT / "demon_data" / "jobs" / "blendswap.py",
                    ROOT / "demon_data" / "blendswap" / "opened_scene.py")
#: What render/ may import from demon_data: scene descriptions, the geometry, the codecs (and
#: the one-line input error and the stage timer, which sit below everything).
ALLOWED = ("demon_data.scenes", "demon_data.geometry", "demon_data.codecs",
           "demon_data.errors", "demon_data.timing")


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names.add(node.module)
    return names


def test_render_imports_only_descriptions_geometry_and_codecs():
    for path in RENDER.glob("*.py"):
        for name in _imports(path):
            if name.startswith("demon_data"):
                assert name.startswith(ALLOWED), f"{path.name} imports {name}"


def test_the_settings_and_the_interface_import_no_blender():
    for path in (RENDER / "render_settings.py", INTERFACE):
        assert not {n for n in _imports(path) if n.split(".")[0] in ("bpy", "render")}


def test_the_registry_imports_no_renderer():
    assert not {n for n in _imports(REGISTRY) if n.split(".")[0] in ("bpy", "render") or "jobs" in n}


def test_blendswap_asks_for_a_renderer_by_its_settings_and_imports_no_blender_module():
    for path in SCENE_FILE_USERS:
        assert {n for n in _imports(path) if n.split(".")[0] == "render"} <= {"render.render_settings"}, path.name
        assert "BlenderRenderer" not in path.read_text() and "scene_file_renderer_for" in path.read_text()


def test_the_interface_is_outside_the_blender_package_and_jobs_ask_for_a_renderer_by_its_settings():
    assert not (RENDER / "renderer.py").exists()
    for path in (ROOT / "demon_data" / "jobs").glob("*.py"):
        if path.name != "renderers.py":
            assert "BlenderRenderer" not in path.read_text(), f"{path.name} names a backend"


def test_every_engine_has_a_backend_that_renders_with_the_settings():
    assert set(BACKENDS) == set(ENGINES)
    for engine in ENGINES:
        settings = RenderSettings(engine=engine, samples=3)
        renderer = renderer_for(settings)
        assert renderer.settings is settings and callable(renderer.build) and callable(renderer.render)


def test_every_scene_file_backend_has_the_scene_file_methods():
    assert "cycles" in scene_file_engines() and "workbench" not in scene_file_engines()
    for engine in scene_file_engines():
        settings = RenderSettings(engine=engine)
        renderer = scene_file_renderer_for(settings)
        assert isinstance(renderer, SceneFileRenderer) and renderer.settings is settings


def test_an_engine_that_renders_no_scene_file_says_so_in_one_line(tmp_path, capsys):
    assert main(["render-blendswap", "--scenes", str(tmp_path), "--annotations", str(tmp_path),
                 "--engine", "workbench", "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == ("demon-data: error: the workbench engine does not render .blend scenes; "
                                       f"choose {' or '.join(scene_file_engines())}\n")
    assert not (tmp_path / "out").exists()


def _render_options(*argv):
    parser = build_parser()
    args = parser.parse_args([*argv, "--out", "/nonexistent"])
    return {name: getattr(args, name) for name in ("samples", "max_bounces", "denoise")}


def test_an_unknown_engine_is_refused_naming_every_engine_there_is():
    with pytest.raises(ValueError) as refused:
        RenderSettings(engine="eevee")
    assert str(refused.value) == f"unknown engine 'eevee'; choose one of {', '.join(ENGINES)}"
    assert all(engine in str(refused.value) for engine in ENGINES)


def test_each_renderer_states_its_defaults_and_the_flags_follow():
    scenes11 = _render_options("render-scenes11", "--n", "1")
    blendswap = _render_options("render-blendswap", "--scenes", ".", "--annotations", ".")
    assert scenes11 == {"samples": 12, "max_bounces": 2, "denoise": False}
    assert blendswap == {"samples": 8, "max_bounces": 3, "denoise": True}
    for name, values in (("scenes11", scenes11), ("blendswap", blendswap)):
        defaults = PRESETS[name].defaults
        assert values == {"samples": defaults.samples, "max_bounces": defaults.max_bounces, "denoise": defaults.denoise}


def test_bounces_caps_the_diffuse_and_glossy_bounces_at_the_presets():
    preset = PRESETS["blendswap"]
    few, many = preset.settings(max_bounces=1), preset.settings(max_bounces=6)
    assert (few.max_bounces, few.diffuse_bounces, few.glossy_bounces) == (1, 1, 1)
    assert (many.max_bounces, many.diffuse_bounces, many.glossy_bounces) == (6, 2, 2)


def _box_scene():
    ground = MeshObject("ground", np.array([[-20.0, -20, 0], [20, -20, 0], [20, 20, 0], [-20, 20, 0]]),
                        np.array([[0, 1, 2], [0, 2, 3]]))
    box = trimesh.creation.box((1.0, 1.2, 0.9))
    pose = np.eye(4)
    pose[:3, 3] = (0.2, -0.1, 0.45)
    objects = [ground, MeshObject("box", np.asarray(box.vertices), np.asarray(box.faces), pose)]
    return SceneDescription("interface", objects, [Material("plain", (0.6, 0.6, 0.6), (0.6, 0.6, 0.6))])


def _camera(width=32, height=24):
    r, t = geometry.look_at(np.array([3.0, -2.5, 1.8]), np.array([0.2, 0.0, 0.4]))
    return Camera(r, t, geometry.demon_intrinsics(width, height), width, height)


def test_the_synth_ray_caster_renders_the_ground_plane_in_closed_form():
    """An empty synth scene through the interface: every pixel below the horizon is the ground z = 0."""
    scene = sample_scene(np.random.default_rng(0), SynthSceneOptions(min_objects=0, max_objects=0))
    renderer = SynthRayCaster(supersample=1)
    camera = _camera()
    (view,) = renderer.render(renderer.build(scene), [camera])
    (no_depth,) = renderer.render(scene, [camera], depth=False)
    assert view.image.shape == (24, 32, 3) and view.image.dtype == np.uint8 and view.depth.dtype == np.float32
    assert no_depth.depth is None and np.array_equal(no_depth.image, view.image)
    rays = geometry.backproject(np.ones((24, 32)), camera.K) @ camera.R  # world directions, unit camera z
    centre = -camera.R.T @ camera.t
    below = rays[..., 2] < 0
    assert below.mean() > 0.5 and np.isinf(view.depth[~below]).all()
    np.testing.assert_allclose(view.depth[below], (-centre[2] / rays[..., 2])[below], rtol=1e-5)


@pytest.mark.blender
@pytest.mark.skipif(importlib.util.find_spec("bpy") is None, reason="needs bpy")
def test_blender_and_the_triangle_ray_caster_stand_in_for_each_other():
    description, cameras = _box_scene(), [_camera()]
    depths = {}
    for name, renderer in (("blender", renderer_for(PRESETS["scenes11"].settings(samples=1))),
                           ("raycast", TriangleRayCaster())):
        state = renderer.build(description, 32, 24)
        depths[name] = renderer.render(state, cameras)[0].depth
    inside = np.isfinite(depths["raycast"])
    assert inside.mean() > 0.5 and np.array_equal(inside, np.isfinite(depths["blender"]))
    assert np.median(np.abs(depths["blender"][inside] / depths["raycast"][inside] - 1)) < 1e-3
