"""render-blendswap --scene-settings renders with the scene's own Cycles settings: what configures a
scene depends on the settings asked for and the file as loaded, never on what ran before on the
same Blender state (the exposure probes, an earlier configure, the annotation's light scales)."""

import dataclasses

import pytest

from demon_data.annotations.format import load_annotation
from demon_data.cli import main
from demon_data.hashing import sha256_of

bpy = pytest.importorskip("bpy")
pytestmark = pytest.mark.blender

#: The demo kitchen's own Cycles settings in these tests: cheap, and unlike every preset and the probes.
OWN = {"samples": 3, "use_adaptive_sampling": False, "use_denoising": True, "max_bounces": 5,
       "diffuse_bounces": 3, "glossy_bounces": 2}
SIZE = (32, 24)


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """The demo kitchen saved with the settings ``OWN``, its annotation naming the new file."""
    out = tmp_path_factory.mktemp("own-settings")
    assert main(["make-demo-scenes", "--out", str(out), "--rooms", "kitchen", "--quiet"]) == 0
    bpy.ops.wm.open_mainfile(filepath=str(out / "kitchen.blend"))
    for name, value in OWN.items():
        setattr(bpy.context.scene.cycles, name, value)
    bpy.ops.wm.save_as_mainfile(filepath=str(out / "kitchen.blend"), compress=False, check_existing=False)
    path = out / "annotations" / "kitchen.json"
    annotation = load_annotation(path)
    path.write_text(dataclasses.replace(annotation, sha256=sha256_of(out / "kitchen.blend")).dumps())
    return out


@pytest.fixture
def recorded(monkeypatch):
    """The Cycles settings and size of every ``render_views`` call, read from Blender as it renders."""
    from render import blender_render

    calls, render_views = [], blender_render.render_views

    def recording(scene, cameras, *args, **kwargs):
        cycles = scene.cycles
        calls.append({"size": (scene.render.resolution_x, scene.render.resolution_y),
                      **{name: getattr(cycles, name) for name in OWN}})
        return render_views(scene, cameras, *args, **kwargs)

    monkeypatch.setattr(blender_render, "render_views", recording)
    return calls


def _render(scenes, out, *options) -> int:
    return main(["render-blendswap", "--scenes", str(scenes), "--annotations", str(scenes / "annotations"),
                 "--out", str(out), "--n", "1", "--size", "x".join(map(str, SIZE)), "--workers", "0", "--quiet",
                 *options])


@pytest.mark.parametrize("exposure", ["--auto-exposure", "--no-auto-exposure"])
def test_scene_settings_render_with_the_scenes_own_sampling_bounces_and_denoising(scenes, tmp_path, recorded,
                                                                                   exposure):
    _render(scenes, tmp_path / "out", "--scene-settings", exposure)
    views = [call for call in recorded if call["size"] == SIZE]
    probes = [call for call in recorded if call["size"] != SIZE]
    assert views and all({k: v for k, v in call.items() if k != "size"} == OWN for call in views)
    assert bool(probes) == (exposure == "--auto-exposure")
    assert all(call["samples"] == 4 and not call["use_denoising"] for call in probes)


def test_asked_settings_render_after_the_probes(scenes, tmp_path, recorded):
    _render(scenes, tmp_path / "out", "--samples", "2", "--bounces", "1", "--no-denoise")
    views = [call for call in recorded if call["size"] == SIZE]
    assert views and all((call["samples"], call["use_denoising"], call["max_bounces"]) == (2, False, 1)
                         for call in views)


def _state(scene) -> dict:
    cycles = scene.cycles
    return {"cycles": {name: getattr(cycles, name) for name in (*OWN, "film_exposure", "transparent_max_bounces",
                                                                "seed")},
            "threads_mode": scene.render.threads_mode, "persistent": scene.render.use_persistent_data,
            "lights": sorted((light.name, light.energy) for light in bpy.data.lights)}


def test_configure_leaves_the_same_state_whatever_ran_before(scenes):
    """keep_scene_settings after a configure with other settings, and overrides applied twice, leave
    the state that one configure of the freshly opened scene leaves."""
    from demon_data.annotations.format import Overrides
    from render.blender import BlenderRenderer
    from render.render_settings import RenderSettings

    overrides = Overrides(exposure=0.5, light_scale=2.0, world_scale=0.5)
    renderer = BlenderRenderer(RenderSettings(samples=7, max_bounces=1, denoise=False))
    state = renderer.open(scenes / "kitchen.blend").state
    energies = sorted((light.name, light.energy) for light in bpy.data.lights)
    renderer.configure(state, *SIZE, overrides, keep_scene_settings=True)
    once = _state(state)
    assert {k: once["cycles"][k] for k in OWN} == OWN
    assert once["lights"] == [(name, energy * 2.0) for name, energy in energies]
    renderer.configure(state, *SIZE, overrides)
    renderer.configure(state, *SIZE, overrides, keep_scene_settings=True)
    assert _state(state) == once
