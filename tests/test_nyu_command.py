"""``select-nyu`` end to end on a labeled file and raw scene folders written by the tests."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest
import scipy.io
from test_nyu_select import nyu_files, write_labeled  # noqa: F401  (fixture)

from demon_data.cli import main
from demon_data.geometry import np as gnp
from demon_data.shards.reader import iter_pair_samples
from demon_data.sources import nyu


def _select(files, out, *extra):
    return main(["select-nyu", "--labeled", files["labeled"], "--raw", files["raw"], "--out", str(out),
                 "--workers", "0", "--quiet", *extra])


def test_pairs_pick_the_expected_frames(nyu_files, tmp_path, capsys):
    f = nyu_files
    out = tmp_path / "out"
    assert _select(f, out, "--size", "native") == 0
    assert main(["verify", str(out), "--quiet"]) == 0
    samples = list(iter_pair_samples(str(out)))
    assert len(samples) == 2
    first, second = samples
    stems = [os.path.splitext(n)[0] for n in f["names"]]
    assert first.frames == (stems[1], stems[5]) and second.frames == (stems[5], stems[6])
    assert first.scores["offset"] == 4 and second.scores["offset"] == 1
    assert first.scores["difference"] > nyu.DEFAULT_THRESHOLD
    assert first.extra["raw_files"] == [f"bedroom_0001a/{f['names'][1]}", f"bedroom_0001a/{f['names'][5]}"]
    assert first.extra["labeled_index"] == 1 and first.extra["depth"] == "rawDepths"
    assert not first.motion_known and first.motion().R is None and first.motion().t is None and first.metric_scale
    assert first.scene == "bedroom_0001" and "." not in first.key
    np.testing.assert_array_equal(first.views[0].image, f["images"][0])
    np.testing.assert_array_equal(first.views[0].depth, f["raw_depths"][0])
    np.testing.assert_allclose(first.views[0].K, nyu.rgb_intrinsics())
    # Image 2 is the chosen raw frame, undistorted with the RGB calibration.
    raw = nyu.read_raw_rgb(os.path.join(f["raw"], "bedroom_0001a", f["names"][5]))
    np.testing.assert_array_equal(first.views[1].image, nyu.undistort(raw))
    assert not np.array_equal(first.views[1].image, raw)
    manifest = json.loads((out / "manifest.json").read_text())
    counters = manifest["counters"]
    assert counters["pairs"] == 2 and counters["offset 004"] == 1 and counters["offset 001"] == 1
    assert counters["raw frames skipped: unreadable"] == 1
    assert counters["raw frames skipped: near_duplicate"] == 1 and counters["raw frames skipped: similar"] == 1
    assert "median" in capsys.readouterr().out


def test_resampled_pairs_and_split_file(nyu_files, tmp_path):
    split = tmp_path / "splits.mat"
    scipy.io.savemat(str(split), {"testNdxs": np.array([[2]]), "trainNdxs": np.array([[1]])})
    out = tmp_path / "out"
    assert _select(nyu_files, out, "--split", str(split), "--depth", "inpainted") == 0
    (sample,) = list(iter_pair_samples(str(out)))
    assert sample.extra["labeled_index"] == 2 and sample.extra["depth"] == "depths"
    assert sample.views[0].image.shape == (192, 256, 3) and sample.views[1].image.shape == (192, 256, 3)
    np.testing.assert_allclose(sample.views[0].K, gnp.demon_intrinsics(256, 192))
    assert sample.generator["size"] == [256, 192] and sample.generator["threshold"] == nyu.DEFAULT_THRESHOLD
    # In-painted depth is dense; resampling only picks stored values (nearest neighbour).
    stored = set(nyu_files["depths"][1].ravel().tolist())
    assert set(sample.views[0].depth.ravel().tolist()) - {0.0} <= stored


def test_no_usable_labeled_frame_is_an_error_naming_the_raw_root(nyu_files, tmp_path, capsys):
    shutil.rmtree(os.path.join(nyu_files["raw"], "bedroom_0001a"))
    os.makedirs(os.path.join(nyu_files["raw"], "kitchen_0003"))
    out = tmp_path / "out"
    assert _select(nyu_files, out, "--size", "native") == 2
    stdout, stderr = capsys.readouterr()
    first = os.path.join(nyu_files["raw"], "bedroom_0001a") + ": raw scene folder missing (labeled frame 1)"
    assert stderr.strip().splitlines()[-1] == (
        f"demon-data: error: {nyu_files['raw']}: nothing usable (all 2 labeled frames skipped); "
        f"most common: 2 labeled frames: raw scene folder missing (first: {first})")
    assert f"skipped 2 labeled frames: raw scene folder missing (first: {first})" in stdout
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["counters"]["labeled frames skipped: raw scene folder missing"] == 2
    assert manifest["skip_examples"]["labeled frames skipped: raw scene folder missing"][0] == first
    # A task of a job array sees only its share: nothing usable there is no error.
    assert _select(nyu_files, tmp_path / "task", "--size", "native", "--task-index", "1", "--num-tasks", "2") == 0


def test_bad_inputs_stop_with_one_line(nyu_files, tmp_path, capsys):
    assert main(["select-nyu", "--labeled", nyu_files["labeled"], "--raw", str(tmp_path / "nowhere"),
                 "--out", str(tmp_path / "o")]) == 2
    assert "nowhere" in capsys.readouterr().err
    broken = tmp_path / "broken.mat"
    f = nyu_files
    write_labeled(str(broken), f["images"], f["depths"], f["raw_depths"], f["rel"], ["a", "b"],
                  omit=("rawRgbFilenames",))
    assert main(["select-nyu", "--labeled", str(broken), "--raw", f["raw"], "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "broken.mat" in err and "rawRgbFilenames" in err
    # Nothing to pair is an error, not an empty output.
    empty = tmp_path / "empty.mat"
    write_labeled(str(empty), np.zeros((0, *f["images"][0].shape), np.uint8), f["depths"][:0], f["raw_depths"][:0],
                  [], [])
    assert main(["select-nyu", "--labeled", str(empty), "--raw", f["raw"], "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.strip() == f"demon-data: error: {empty}: the labeled file holds no frames"
    split = tmp_path / "splits.mat"
    scipy.io.savemat(str(split), {"testNdxs": np.zeros((0, 1))})
    assert _select(f, tmp_path / "o", "--split", str(split)) == 2
    assert capsys.readouterr().err.strip() == f"demon-data: error: {split}: 'testNdxs' lists no frames"


@pytest.mark.parametrize("threshold, offset", [(1.0, 3), (30.0, None)])
def test_threshold_moves_the_choice(nyu_files, tmp_path, threshold, offset):
    out = tmp_path / "out"
    assert _select(nyu_files, out, "--size", "native", "--threshold", str(threshold), "--max-offset", "5") == 0
    counters = json.loads((out / "manifest.json").read_text())["counters"]
    if offset is None:  # frames all rejected by the threshold: no pairs, and no error
        assert counters["rejected: no frame over the threshold within 5"] == 2
        assert "pairs" not in counters and not any("skipped" in key for key in counters)
    else:
        samples = [s for s in iter_pair_samples(str(out)) if s.extra["labeled_index"] == 1]
        assert samples[0].scores["offset"] == offset  # the 0.5 px move already passes


def test_unreadable_reference_frame_is_counted(nyu_files, tmp_path):
    path = os.path.join(nyu_files["raw"], "bedroom_0001a", nyu_files["names"][1])
    with open(path, "wb") as f:
        f.write(b"P6\n640 480\n255\n")
    out = tmp_path / "out"
    assert _select(nyu_files, out, "--size", "native") == 0
    counters = json.loads((out / "manifest.json").read_text())["counters"]
    assert counters["labeled frames skipped: raw frame unreadable"] == 1 and counters["pairs"] == 1
