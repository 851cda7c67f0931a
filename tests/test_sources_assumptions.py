"""Judging only from what the recording says: a layout without timestamps gets no invented
frame rate (the angular-speed rule is not applied unless --frame-rate is given), and every
default a reader takes about its input is listed in the summary and the manifest."""

import json

import numpy as np
import pytest

from conftest import run_cli
from demon_data.pairs.engine import SequenceFilter
from demon_data.pairs.presets import settings_for
from demon_data.sources import assumptions, scannet, sevenscenes, tum
from demon_data.synth import video as synthetic
from faults import SMALL

pytestmark = pytest.mark.usefixtures("one_torch_thread")
SIZE = (96, 72)
ANGULAR_SPEED = "rejected: pose check cannot judge: angular speed"


@pytest.fixture(scope="module")
def video():
    K, images, depths, R, t = synthetic.video_with_faults(12, SIZE, step=0.03, seed=2)
    return K, images, depths, R, t


def test_7scenes_without_timestamps_has_no_frame_times_and_no_speed_rule(video, tmp_path):
    K, images, depths, R, t = video
    sevenscenes.write_sequence(str(tmp_path), "office/seq-01", images, depths, R, t, K=K)
    plain = sevenscenes.read_sequence(str(tmp_path), "office/seq-01")
    assert all(np.isnan(frame.timestamp) for frame in plain.frames)
    assert assumptions.NO_FRAME_TIMES in plain.assumptions
    settings = settings_for("paper", stride=1, window=4)
    counters = SequenceFilter(plain, settings).run().counters
    assert counters[ANGULAR_SPEED] == 0 and counters["candidates"] > 0
    # At 1000 frames per second the same turns are far beyond the 90 deg/s limit.
    fast = sevenscenes.read_sequence(str(tmp_path), "office/seq-01", frame_rate=1000.0)
    assert fast.frames[3].timestamp == pytest.approx(0.003)
    assert assumptions.NO_FRAME_TIMES not in fast.assumptions
    assert SequenceFilter(fast, settings).run().counters[ANGULAR_SPEED] > 0


def test_frame_rate_is_checked_and_the_layouts_say_what_they_define(video, tmp_path):
    K, images, depths, R, t = video
    sevenscenes.write_sequence(str(tmp_path), "office/seq-01", images[:2], depths[:2], R[:2], t[:2])
    with pytest.raises(sevenscenes.SequenceError, match="--frame-rate -1"):
        sevenscenes.read_sequence(str(tmp_path), "office/seq-01", frame_rate=-1.0)
    stated = sevenscenes.read_sequence(str(tmp_path), "office/seq-01").assumptions
    assert any(line.startswith("K: 7-Scenes' depth camera") for line in stated)  # no camera-intrinsics.txt
    assert "depth: 1000 units per metre (7-Scenes' millimetres; --depth-scale says otherwise)" in stated
    assert not any(line.startswith("depth:") for line in
                   sevenscenes.read_sequence(str(tmp_path), "office/seq-01", depth_scale=4000.0).assumptions)
    scannet.write_sequence(str(tmp_path / "scannet"), "scene0000_00", images[:2], depths[:2], R[:2], t[:2], K, K,
                           SIZE)
    scene = scannet.read_sequence(str(tmp_path / "scannet"), "scene0000_00")
    assert scene.frames[1].timestamp == pytest.approx(1 / 30)
    assert any("frame number / 30 s" in line for line in scene.assumptions)
    assert scannet.read_sequence(str(tmp_path / "scannet"), "scene0000_00",
                                 frame_rate=15.0).frames[1].timestamp == pytest.approx(1 / 15)
    tum.write_sequence(str(tmp_path / "tum"), "rgbd_dataset_freiburg3_x", images[:2], depths[:2], R[:2], t[:2])
    lines = tum.read_sequence(str(tmp_path / "tum"), "rgbd_dataset_freiburg3_x").assumptions
    assert "K: the fr3 calibration (the folder's name)" in lines


def test_the_summary_and_the_manifest_list_the_assumptions(video, tmp_path, capsys):
    K, images, depths, R, t = video
    sevenscenes.write_sequence(str(tmp_path / "root"), "office/seq-01", images, depths, R, t, K=K)
    out = tmp_path / "out"
    assert run_cli("filter-7scenes", "--root", tmp_path / "root", "--out", out, "--size", "64x48", "--stride", 2,
                   *SMALL) == 0
    printed = capsys.readouterr().out
    assert "assumed (what the input does not say" in printed
    assert f"  {assumptions.NO_FRAME_TIMES} [1 sequence]" in printed
    assert "poses: camera-to-world (7-Scenes layout" in printed
    counters = json.loads((out / "manifest.json").read_text())["counters"]
    assert counters[f"{assumptions.COUNTER}{assumptions.NO_FRAME_TIMES}"] == 1
    assert run_cli("filter-7scenes", "--root", tmp_path / "root", "--out", tmp_path / "rated", "--size", "64x48",
                   "--stride", 2, "--frame-rate", 30, *SMALL) == 0
    assert assumptions.NO_FRAME_TIMES not in capsys.readouterr().out
