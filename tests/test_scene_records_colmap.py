"""Scene records of ``filter-colmap --scene-views K``: a reconstruction's images grouped by
covisibility into scenes, written, read back, verified; their measurements against warping by
the true depth and against the pair filter; thinning, untrusted images, bad input,
determinism and resumption.

The reconstruction is test_colmap_filter's textured plane: eight cameras along x, 0.3 apart,
one more 1 cm from the fourth (a near-duplicate), one looking away from the plane, and an
image without a depth map at the third camera's pose.
"""

import json
import shutil

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import run_cli
from demon_data.shards.reader import iter_pair_samples, iter_samples
from faults import SMALL, kill_at_point, same_output
from test_colmap_filter import write_reconstruction
from test_scene_records import _project

pytestmark = pytest.mark.usefixtures("one_torch_thread")

NEAR_DUPLICATE, AWAY = "IMG_0004.JPG", "IMG_0009.JPG"


def _poses():
    """Eight cameras along x, a near-duplicate of the fourth inserted after it, one looking away."""
    poses = []
    for k in range(8):
        R = Rotation.from_euler("xy", [0.3 * k, -0.8 * k], degrees=True).as_matrix()
        poses.append((R, -R @ np.array([0.3 * k, 0.04 * k, 0.0])))
    R3, t3 = poses[3]
    poses.insert(4, (R3, -R3 @ (-R3.T @ t3 + [0.01, 0.0, 0.0])))
    away = Rotation.from_euler("y", 180, degrees=True).as_matrix()
    return [*poses, (away, -away @ np.array([0.8, 0.0, 0.0]))]


def _argv(dense, *extra):
    return ["filter-colmap", "--model", dense / "sparse", "--images", dense / "images", "--depth",
            dense / "stereo" / "depth_maps", *extra, *SMALL]


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """The reconstruction, its truth by image name, and its scenes of at most 5 views at native size."""
    base = tmp_path_factory.mktemp("colmap-scenes")
    dense, truth, _, _ = write_reconstruction(base, poses=_poses())
    assert run_cli(*_argv(dense, "--size", "native", "--scene-views", 5), "--out", base / "out") == 0
    return dense, truth, base / "out"


def test_scenes_are_grown_by_covisibility_and_thinned(model):
    _, truth, out = model
    samples = list(iter_samples(str(out)))
    # Every camera sees the same 3-D points, so growth takes them in name order; the
    # near-duplicate of IMG_0003 is left out, the last two cameras make the second scene.
    assert [sample.frames for sample in samples] == [
        ("IMG_0000.JPG", "IMG_0001.JPG", "IMG_0002.JPG", "IMG_0003.JPG", "IMG_0005.JPG"),
        ("IMG_0006.JPG", "IMG_0007.JPG", "IMG_0008.JPG")]
    for sample in samples:
        assert sample.metric_scale is False and sample.scene == "plane-scene"
        record = sample.scene_record
        count = len(sample.views)
        off = ~np.eye(count, dtype=bool)
        for name in ("covisibility", "visibility", "baseline", "rotation"):
            assert np.isfinite(record.matrices[name][off]).all(), name
        assert np.isnan(record.matrices["pose_correction"]).all()  # filter-colmap runs no pose check
        assert (record.matrices["baseline"][off] >= 0.02 * 6.0 * 0.9).all()  # no near-duplicates
        for view in sample.views:
            R, t, image, depth = truth[view.frame]
            assert view.time is None
            np.testing.assert_array_equal(view.depth, depth)
            np.testing.assert_array_equal(view.image, image)
            np.testing.assert_allclose(view.R, R, atol=1e-9)
            np.testing.assert_allclose(view.t, t, atol=1e-9)
    # The image without depth at IMG_0002's pose is listed by the scene holding IMG_0002; the
    # camera looking away has no valid depth and shares no point with any scene.
    assert samples[0].scene_record.untrusted == [{"frame": "IMG_extra.JPG", "reason": "depth missing"}]
    assert samples[1].scene_record.untrusted == []
    counters = json.loads((out / "manifest.json").read_text())["counters"]
    assert counters["scene images left out: near-duplicate of a view"] == 1
    assert counters["scene images left out: untrusted, in no scene"] == 1
    assert counters["scenes"] == 2 and counters["scene views"] == 8 and counters["scene pairs measured"] == 26


def test_a_colmap_scene_set_verifies_and_reads_as_its_kept_pairs(model):
    _, _, out = model
    assert run_cli("verify", out, "--quiet") == 0
    samples = list(iter_samples(str(out)))
    pairs = list(iter_pair_samples(str(out)))
    kept = sum(row.count("kept") for sample in samples for row in sample.scene_record.verdict)
    assert kept and len(pairs) == kept


def test_covisibility_agrees_with_warping_by_the_true_depth(model):
    """On a plane nothing occludes: covisibility is the share of view i's depth landing in view j."""
    _, _, out = model
    sample = next(iter_samples(str(out)))
    matrix = sample.scene_record.matrices["covisibility"]
    for i, j in [(0, 1), (1, 0), (0, 4), (4, 0), (2, 3)]:
        first, second = sample.views[i], sample.views[j]
        R12 = second.R @ first.R.T
        t12 = second.t - R12 @ first.t
        *_, inside = _project(first.depth.astype(np.float64), first.K, R12, t12, second.K, second.size)
        assert matrix[i, j] == pytest.approx(inside.sum() / (first.depth > 0).sum(), abs=1e-3), (i, j)
    assert matrix[0, 4] < matrix[0, 1]  # the farther camera sees less of view 1


def test_the_pair_filters_pairs_have_the_scenes_scores_and_verdicts(model, tmp_path):
    dense, _, out = model
    assert run_cli(*_argv(dense, "--size", "native", "--max-partners", 10), "--out", tmp_path / "pairs") == 0
    kept = {pair.frames: pair.scores for pair in iter_pair_samples(str(tmp_path / "pairs"))}
    compared = 0
    for sample in iter_samples(str(out)):
        position = {frame: k for k, frame in enumerate(sample.frames)}
        record = sample.scene_record
        for (a, b), scores in kept.items():
            if a in position and b in position:
                i, j = position[a], position[b]
                assert record.verdict[i][j] == "kept"
                for name in ("visibility", "baseline", "rotation"):
                    assert record.matrices[name][i, j] == pytest.approx(scores[name], abs=1e-6), name
                compared += 1
    assert compared >= 10


def test_bad_scene_options_and_a_model_too_small_for_one_scene_are_one_line(tmp_path, capsys):
    dense, _, _, _ = write_reconstruction(tmp_path / "plane")
    for bad in ("1", "33", "x"):
        with pytest.raises(SystemExit) as stop:
            run_cli(*_argv(dense, "--scene-views", bad), "--out", tmp_path / "o")
        assert stop.value.code == 2 and "--scene-views" in capsys.readouterr().err
    assert run_cli(*_argv(dense, "--scene-views", 4, "--views", 3), "--out", tmp_path / "o") == 2
    assert "--scene-views 4" in capsys.readouterr().err
    R = np.eye(3)
    same = write_reconstruction(tmp_path / "same", poses=[(R, np.zeros(3))] * 3)[0]  # every image a near-duplicate
    assert run_cli(*_argv(same, "--scene-views", 4), "--out", tmp_path / "short") == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "too short for one scene" in error[0] and str(same / "sparse") in error[0]
    maps = same / "stereo" / "depth_maps"
    shutil.copy(maps / "IMG_0000.JPG.geometric.bin", maps / "IMG_extra.JPG.geometric.bin")  # --strict stops at none
    assert run_cli(*_argv(same, "--scene-views", 4, "--strict"), "--out", tmp_path / "strict") == 2
    assert "too short for one scene" in capsys.readouterr().err


@pytest.mark.slow
def test_colmap_scene_runs_are_byte_identical_and_resume_after_a_kill(model, tmp_path):
    dense, _, out = model
    argv = [str(arg) for arg in _argv(dense, "--size", "native", "--scene-views", 5)]
    assert run_cli(*argv, "--out", tmp_path / "again") == 0
    assert same_output(out, tmp_path / "again")
    killed = tmp_path / "killed"
    assert kill_at_point([*argv, "--out", str(killed)], "mid-shard", 1) != 0  # after the first scene's record
    assert not list(killed.glob("*.tar"))
    assert run_cli(*argv, "--out", killed) == 0
    assert same_output(out, killed)


def test_the_decision_record_holds_every_ordered_pair_of_every_colmap_scene(model, tmp_path):
    dense, _, out = model
    record = tmp_path / "decisions.jsonl"
    assert run_cli(*_argv(dense, "--size", "native", "--scene-views", 5, "--decisions", record),
                   "--out", tmp_path / "out") == 0
    lines = [json.loads(line) for line in record.read_text().splitlines()]
    verdicts = [v for sample in iter_samples(str(out)) for row in sample.scene_record.verdict for v in row if v]
    assert len(lines) == len(verdicts) == 26
    assert sum(line["decision"] == "kept" for line in lines) == verdicts.count("kept")


def test_the_view_sampler_draws_admitted_views_from_colmap_scenes(model):
    from demon_data.view_limits import ViewLimits
    from demon_data.view_sampler import ViewSampler, read_scenes

    _, _, out = model
    sampler = ViewSampler(read_scenes([str(out)]), ViewLimits(), (2, 4))
    items = sampler.items(seed=0)
    for _ in range(6):
        _, _, item = next(items)
        scene = next(s for s in iter_samples(str(out)) if item.frames[0] in s.frames)
        position = {frame: k for k, frame in enumerate(scene.frames)}
        assert all(scene.scene_record.verdict[position[item.frames[0]]][position[frame]] == "kept"
                   for frame in item.frames[1:])
