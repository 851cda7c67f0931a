"""A render-blendswap or annotate run that cannot make what was asked says so: the scene named with
its main rejection and what to change, and exit status 2 where nothing was made (tiny renders of
the demo kitchen)."""

import json
import shutil

import pytest

from demon_data.blendswap.demo import rooms
from demon_data.blendswap.shortfall import hint
from demon_data.cli import main
from demon_data.scenes.camera_sampler import Rejections

pytest.importorskip("bpy")
pytestmark = pytest.mark.blender
KITCHEN = next(room for room in rooms() if room.name == "kitchen")
SMALL = ("--size", "64x48", "--samples", "1", "--no-denoise", "--no-auto-exposure", "--workers", "0", "--quiet")


def run_cli(*argv) -> int:
    return main([str(arg) for arg in argv])


@pytest.fixture(scope="module")
def kitchen(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    assert run_cli("make-demo-scenes", "--out", out, "--rooms", "kitchen", "--quiet") == 0
    return out


def _scenes(source, tmp_path, **annotations):
    """A copy of the kitchen whose annotations are the kitchen's with each of ``annotations``'
    volumes (``name: (camera box, look-at box)``, None: the kitchen's own) under its name."""
    target = tmp_path / "scenes"
    shutil.copytree(source, target)
    notes = json.loads((target / "annotations" / "kitchen.json").read_text())
    (target / "annotations" / "kitchen.json").unlink()
    for name, boxes in annotations.items():
        volumes = {} if boxes is None else {"camera_volumes": [boxes[0]], "look_at_volumes": [boxes[1]]}
        (target / "annotations" / f"{name}.json").write_text(json.dumps(dict(notes, name=name, **volumes)))
    return target


def _render(scenes, out, pairs):
    return run_cli("render-blendswap", "--scenes", scenes, "--annotations", scenes / "annotations", "--n", pairs,
                   "--pairs-per-unit", "1", "--out", out, *SMALL)


def _box(room_point, size):
    return {"center": list(KITCHEN.to_world(room_point)), "size": list(size)}


#: The look-at volume is the camera volume: every camera stands nearer its target than the sampler allows.
ON_TARGET = (_box((0.0, -0.5, 1.5), (0.3, 0.3, 0.3)), _box((0.0, -0.5, 1.5), (0.3, 0.3, 0.3)))
#: A camera volume inside the fridge, a closed box.
IN_THE_FRIDGE = (_box((-1.85, 1.6, 0.95), (0.3, 0.3, 0.5)), _box((0.3, -0.5, 0.75), (1.0, 1.0, 0.5)))


def _main_rejection_with_hint(line: str) -> bool:
    """``line`` names a main rejection and that reason's hint."""
    reason = line.split("main rejection: ", 1)[1].split(",", 1)[0]
    return line.endswith(hint(reason))


def test_a_scene_short_of_its_pairs_is_named_with_its_main_rejection(kitchen, tmp_path, capsys):
    scenes = _scenes(kitchen, tmp_path, kitchen=None, on_target=ON_TARGET)
    assert _render(scenes, tmp_path / "out", 4) == 0  # the kitchen made its pairs: the run made something
    printed = capsys.readouterr().out
    (line,) = [line for line in printed.splitlines() if "fewer pairs than asked" in line]
    assert line.startswith("  fewer pairs than asked: scene on_target: 0 of 2 pairs written; main rejection: ")
    assert _main_rejection_with_hint(line)
    assert "by scene" not in printed  # the counters by scene stay in the manifest
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert any(key.startswith('by scene: "on_target": rejected: ') for key in manifest["counters"])


def test_a_run_that_makes_nothing_exits_2_with_one_line(kitchen, tmp_path, capsys):
    scenes = _scenes(kitchen, tmp_path, on_target=ON_TARGET)
    assert _render(scenes, tmp_path / "out", 2) == 2
    printed, err = capsys.readouterr()
    (line,) = err.strip().splitlines()  # one line, no traceback
    assert line.startswith(f"demon-data: error: {scenes / 'annotations'}: nothing made: scene on_target: 0 of 2 pairs "
                           "written; main rejection: ")
    assert _main_rejection_with_hint(line)
    assert "fewer pairs than asked: scene on_target: 0 of 2" in printed


def test_a_camera_volume_inside_a_closed_box_makes_nothing_and_says_so(kitchen, tmp_path, capsys):
    scenes = _scenes(kitchen, tmp_path, fridge=IN_THE_FRIDGE)
    assert _render(scenes, tmp_path / "out", 2) == 2
    printed, err = capsys.readouterr()
    (line,) = err.strip().splitlines()
    assert line.startswith("demon-data: error: ") and "fridge" in line
    (short,) = [line for line in printed.splitlines() if "fewer pairs than asked" in line]
    assert "scene fridge: 0 of 2 pairs written; main rejection: " in short and _main_rejection_with_hint(short)


def test_a_resumed_complete_run_exits_0(kitchen, tmp_path, capsys):
    scenes = _scenes(kitchen, tmp_path, kitchen=None)
    assert _render(scenes, tmp_path / "out", 2) == 0
    capsys.readouterr()
    assert _render(scenes, tmp_path / "out", 2) == 0  # nothing new written: all was made before
    printed = capsys.readouterr().out
    assert "0 new shards (1 already complete)" in printed and "fewer pairs than asked" not in printed


@pytest.mark.slow
def test_annotate_writes_the_annotation_and_says_when_its_preview_samples_nothing(kitchen, tmp_path, capsys,
                                                                                  monkeypatch):
    from demon_data.blendswap import opened_scene

    def nothing(scene, annotation, count, seed=0):  # what the sampler says of a scene it rejects every view of
        sampler = opened_scene.preview_sampler(scene, annotation)
        sampler.rejections = Rejections(too_close=380, pair_given_up=8, mostly_sky=12)
        return [], sampler

    monkeypatch.setattr(opened_scene, "sample_preview_pairs", nothing)
    out = tmp_path / "notes" / "kitchen.json"
    assert run_cli("annotate", kitchen / "kitchen.blend", "--out", out, "--preview-pairs", "3", "--samples", "1") == 2
    printed, err = capsys.readouterr()
    assert out.is_file() and out.with_suffix(".png").is_file()  # written all the same: the user adjusts it
    assert "0 of 3 preview pairs sampled (rejections: mostly_sky 12, pair_given_up 8, too_close 380)" in printed
    (line,) = err.strip().splitlines()
    assert line == (f"demon-data: error: {out}: written, but 0 of 3 preview pairs sampled; main rejection: too close, "
                    f"380 of 400 rejections (95%): {hint('too close')}")


def test_check_annotations_names_the_main_rejection_of_an_annotation_that_samples_nothing(kitchen, tmp_path, capsys):
    scenes = _scenes(kitchen, tmp_path, on_target=ON_TARGET)
    assert run_cli("check-annotations", scenes / "annotations", "--scenes", scenes, "--no-previews", "--quiet") == 1
    (line,) = [line for line in capsys.readouterr().out.splitlines() if line.startswith("PROBLEM")]
    assert "on_target.json: no camera pair passes the checks (rejections: " in line and _main_rejection_with_hint(line)
