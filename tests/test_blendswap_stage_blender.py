"""annotate on a stage set saved as a .blend: the scene's own cameras, the active one first,
decide where it is meant to be seen from (a tiny preview render)."""

import numpy as np
import pytest

pytest.importorskip("bpy")

import bpy  # noqa: E402

from blender_scenes import add_camera, add_lamp, principled  # noqa: E402
from demon_data.annotations.format import load_annotation  # noqa: E402
from demon_data.cli import main  # noqa: E402
from render import blender_render, blender_state  # noqa: E402
from stage_sets import INSIDE, LENGTH, WIDTH, look_from, stage_set  # noqa: E402

pytestmark = pytest.mark.blender


def test_annotate_proposes_the_set_seen_from_the_active_camera(tmp_path, capsys):
    blender_state.reset()
    mesh = stage_set(("x-", "x+", "y+"), False, landscape=True)
    data = bpy.data.meshes.new("set")
    data.from_pydata(mesh.vertices.tolist(), [], mesh.faces.tolist())
    data.materials.append(principled("grey", **{"Base Color": (0.5, 0.5, 0.5, 1.0)}))
    bpy.context.scene.collection.objects.link(bpy.data.objects.new("set", data))
    add_lamp((0.0, 0.0, 2.2), 300.0)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 640, 480
    add_camera(look_from("A sky view", (0, -5, 1.7), (0, -9, 30)))  # first by name, not active: no set
    add_camera(look_from("Front", (0, -5, 1.7), INSIDE), active=True)
    path = tmp_path / "set.blend"
    with blender_render.silenced():
        bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=False, check_existing=False)
    out = tmp_path / "set.json"
    capsys.readouterr()
    assert main(["annotate", str(path), "--out", str(out), "--preview-pairs", "1", "--samples", "1"]) == 0
    printed = capsys.readouterr().out
    assert "stage set seen from camera Front" in printed and "cameras (active first): Front, A sky view" in printed
    corners = np.concatenate([box.corners() for box in load_annotation(out).camera_volumes])
    assert np.all(np.abs(corners[:, 0]) <= LENGTH / 2 + 1e-3) and np.all(corners[:, 1] <= WIDTH / 2 + 1e-3)
    assert corners[:, 1].min() >= -5.0 - 1e-3  # in front of the open side, no farther than the artist's camera
