"""Scene records (``--scene-views K`` on the video filters): written, read back, verified; their
measurements against independent computations and the pair filter; bad input; determinism,
resumption, and the inspection commands on a scene set."""

import copy
import json
import shutil

import numpy as np
import pytest

from conftest import run_cli
from demon_data.inspection.validate import sample_problems
from demon_data.shards.reader import iter_pair_samples, iter_samples, pair_dataset
from demon_data.sources import sun3d
from demon_data.synth import video as synthetic
from faults import SMALL, rerun_and_resume_give
from realdata import TUM_ROOT, first_frames, needs_real_tum

pytestmark = pytest.mark.usefixtures("one_torch_thread")

NAMES = ("room/take", "hall/take")
SCENE = ["--size", "64x48", "--scene-views", 6, *SMALL]


def _root(base, frames=24, step=0.02):
    for seed, name in enumerate(NAMES):
        K, images, depths, R, t = synthetic.video_with_faults(frames, (64, 48), step=step, seed=seed)
        sun3d.write_sequence(str(base / "sun3d"), name, images, depths, K, R, t)
    return base / "sun3d"


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """Two synthetic SUN3D videos of 24 frames and their scenes of at most 6 views."""
    base = tmp_path_factory.mktemp("scenes")
    root = _root(base)
    assert run_cli("filter-sun3d", "--root", root, "--out", base / "out", *SCENE) == 0
    return root, base / "out"


def _records(out):
    return list(pair_dataset(str(out)))


def test_a_scene_stores_each_frame_once_with_every_ordered_pair_measured(scenes):
    _, out = scenes
    samples = list(iter_samples(str(out)))
    assert len(samples) >= 2
    for sample in samples:
        count = len(sample.views)
        assert 2 <= count <= 6 and len(set(sample.frames)) == count
        assert all(view.depth is not None and view.time is not None for view in sample.views)
        record = sample.scene_record
        for name, matrix in record.matrices.items():
            assert matrix.shape == (count, count)
            assert np.isnan(np.diag(matrix)).all()
        off = ~np.eye(count, dtype=bool)
        for name in ("covisibility", "visibility", "baseline", "rotation"):
            assert np.isfinite(record.matrices[name][off]).all(), name
        assert [record.verdict[i][i] for i in range(count)] == [None] * count
        # thinned against every view: any two at least the baseline criterion or 5 degrees apart
        baseline, rotation = record.matrices["baseline"], record.matrices["rotation"]
        assert all(baseline[i, j] >= 0.05 or rotation[i, j] >= 5.0 for i in range(count) for j in range(i))


def test_scene_set_verifies_and_broken_matrices_are_named(scenes):
    _, out = scenes
    assert run_cli("verify", out) == 0
    record = _records(out)[0]
    assert sample_problems(record) == []
    broken = copy.deepcopy(record)
    measurements = broken["meta.json"]["measurements"]
    measurements["covisibility"][0][0] = 0.5
    measurements["covisibility"][0][1] = 1.5
    measurements["baseline"] = measurements["baseline"][:-1]
    del broken["depth2.exr"]
    problems = sample_problems(broken)
    assert "measurements covisibility[0][0] is not null (the diagonal)" in problems
    assert "measurements covisibility[0][1] is not a number in [0, 1]" in problems
    assert any(problem.startswith("measurements baseline is not") for problem in problems)
    missing = copy.deepcopy(record)
    del missing["depth2.exr"]
    assert "covisibility measured for views [2] without their depth" in sample_problems(missing)
    untrusted = copy.deepcopy(record)
    untrusted["meta.json"]["untrusted"] = [{"frame": record["meta.json"]["frames"][0], "reason": "x"}]
    assert any("untrusted frames are views too" in problem for problem in sample_problems(untrusted))


def _project(depth, K1, R12, t12, K2, size2):
    """View 1's pixels with depth projected into view 2 by hand: pixel, depth there, valid."""
    height, width = depth.shape
    x, y = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    rays = np.linalg.inv(K1) @ np.stack([x.ravel(), y.ravel(), np.ones(x.size)])
    points = R12 @ (rays * depth.ravel()) + t12[:, None]
    pixels = K2 @ points
    u, v = pixels[0] / pixels[2], pixels[1] / pixels[2]
    inside = (points[2] > 0) & (u >= 0) & (u < size2[0]) & (v >= 0) & (v < size2[1])
    return u, v, points[2], inside & (depth.ravel() > 0)


def test_covisibility_agrees_with_warping_by_the_true_depth_and_motion(scenes):
    _, out = scenes
    sample = next(iter_samples(str(out)))
    matrix = sample.scene_record.matrices["covisibility"]
    for i, j in [(0, 1), (1, 0), (0, len(sample.views) - 1), (2, 1)]:
        first, second = sample.views[i], sample.views[j]
        R12 = second.R @ first.R.T
        t12 = second.t - R12 @ first.t
        u, v, z, inside = _project(first.depth.astype(np.float64), first.K, R12, t12, second.K, second.size)
        nearest = second.depth[np.clip(v.astype(int), 0, 47), np.clip(u.astype(int), 0, 63)]
        agree = inside & (z <= nearest / (1 - 0.02) + 1e-9)
        expected = agree.sum() / (first.depth > 0).sum()
        assert matrix[i, j] == pytest.approx(expected, abs=0.03), (i, j)


@pytest.mark.slow
def test_the_pair_filters_kept_pairs_have_the_scenes_scores(scenes, tmp_path):
    """The pair filter on the first video (18 of its kept pairs have both frames in one scene)."""
    root, out = scenes
    assert run_cli("filter-sun3d", "--root", root, "--out", tmp_path / "pairs", "--size", "64x48", "--stride", 1,
                   "--max-partners", 30, "--sequences", NAMES[0], *SMALL) == 0
    kept = {(pair.scene, pair.frames): pair.scores for pair in iter_pair_samples(str(tmp_path / "pairs"))}
    compared = 0
    for sample in iter_samples(str(out)):
        position = {frame: k for k, frame in enumerate(sample.frames)}
        record = sample.scene_record
        for (scene, (a, b)), scores in kept.items():
            if scene == sample.scene and a in position and b in position:
                i, j = position[a], position[b]
                assert record.verdict[i][j] == "kept"
                assert record.matrices["visibility"][i, j] == pytest.approx(scores["visibility"], abs=1e-6)
                assert record.matrices["baseline"][i, j] == pytest.approx(scores["baseline"], abs=1e-6)
                assert record.matrices["pose_correction"][i, j] == pytest.approx(scores["pose_correction"], abs=1e-6)
                compared += 1
    assert compared >= 5


def test_a_scene_reads_as_the_pairs_its_verdicts_keep(scenes):
    _, out = scenes
    sample = next(iter_samples(str(out)))
    pairs = sample.pairs()
    kept = [(i, j) for i, row in enumerate(sample.scene_record.verdict) for j, v in enumerate(row) if v == "kept"]
    assert [pair.frames for pair in pairs] == [(sample.frames[i], sample.frames[j]) for i, j in kept]
    first = pairs[0]
    i, j = kept[0]
    assert first.scores["covisibility"] == pytest.approx(sample.scene_record.matrices["covisibility"][i, j])
    assert first.key == f"sun3d-{sample.scene.replace('/', '_')}-{sample.frames[i]}-{sample.frames[j]}"
    encoded = first.encode()
    assert json.loads(encoded["meta.json"])["format"] == 1


def test_a_camera_that_swings_back_stores_no_view_twice(tmp_path):
    """A video that goes out and comes back along its path: the way back revisits the views the
    scene already holds, so the scene keeps the way out's views only."""
    K, images, depths, R, t = synthetic.video_with_faults(12, (64, 48), step=0.03)
    back = list(range(11, -1, -1))
    root = tmp_path / "sun3d"
    sun3d.write_sequence(str(root), "room/out", images, depths, K, R, t)
    sun3d.write_sequence(str(root), "room/swing", [*images, *(images[k] for k in back)],
                         [*depths, *(depths[k] for k in back)], K, [*R, *(R[k] for k in back)],
                         [*t, *(t[k] for k in back)])
    assert run_cli("filter-sun3d", "--root", root, "--out", tmp_path / "out", "--size", "64x48",
                   "--scene-views", 32, *SMALL) == 0
    views = {sample.scene: sample.frames for sample in iter_samples(str(tmp_path / "out"))}
    assert len(views["room/out"]) >= 4
    assert views["room/swing"] == views["room/out"]  # the frames of the way back are all left out


def test_untrusted_frames_are_named_with_their_reason(tmp_path):
    root = _root(tmp_path)
    frames = sorted((root / NAMES[0] / "depthTSDF").iterdir())
    for frame in frames[2:6]:  # the first frames far enough from frame 0 to be kept
        frame.write_bytes(b"not a png")
    assert run_cli("filter-sun3d", "--root", root, "--out", tmp_path / "out", *SCENE, "--sequences", NAMES[0]) == 0
    untrusted = [entry for record in _records(tmp_path / "out") for entry in record["meta.json"]["untrusted"]]
    assert untrusted and all(entry["reason"].startswith("frame data") for entry in untrusted)
    assert {entry["frame"] for entry in untrusted} <= {path.stem for path in frames[2:6]}


def test_bad_scene_options_and_a_too_short_recording_are_one_line(tmp_path, capsys):
    root = _root(tmp_path, frames=3, step=0.001)
    for bad in ("1", "33", "x"):
        with pytest.raises(SystemExit) as stop:
            run_cli("filter-sun3d", "--root", root, "--out", tmp_path / "o", "--scene-views", bad)
        assert stop.value.code == 2
        assert "--scene-views" in capsys.readouterr().err
    assert run_cli("filter-sun3d", "--root", root, "--out", tmp_path / "o", "--scene-views", 4, "--views", 3) == 2
    assert "--scene-views 4" in capsys.readouterr().err
    assert run_cli("filter-sun3d", "--root", root, "--out", tmp_path / "o", "--scene-min-rotation", 10) == 2
    assert "--scene-min-rotation 10" in capsys.readouterr().err
    assert run_cli("filter-sun3d", "--root", root, "--out", tmp_path / "short", *SCENE) == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert "too short for one scene" in error and str(root) in error
    assert run_cli("filter-sun3d", "--root", root, "--out", tmp_path / "strict", *SCENE, "--strict") == 2
    assert "too short for one scene" in capsys.readouterr().err


@pytest.mark.slow
def test_scene_runs_are_byte_identical_and_resume_after_a_kill(scenes, tmp_path):
    root, out = scenes
    rerun_and_resume_give(out, ["filter-sun3d", "--root", str(root), *map(str, SCENE)], tmp_path)


@pytest.mark.slow
def test_inspection_commands_read_a_scene_set(scenes, tmp_path, capsys):
    root, out = scenes
    assert run_cli("stats", out, "--out", tmp_path / "stats.json", "--quiet") == 0
    summary = json.loads((tmp_path / "stats.json").read_text())
    kept = sum(row.count("kept") for r in _records(out) for row in r["meta.json"]["measurements"]["verdict"])
    assert summary["pairs"] == kept and summary["samples"] == len(_records(out))
    assert run_cli("preview", out, "--out", tmp_path / "sheet.png", "--n", 1) == 0
    assert run_cli("card", out, "--out", tmp_path / "card" / "DATASET.md", "--quiet") == 0
    assert run_cli("index", out, "--out", tmp_path / "scenes.jsonl", "--quiet") == 0
    lines = [json.loads(line) for line in (tmp_path / "scenes.jsonl").read_text().splitlines()]
    assert all(line["scene_views"] == 6 for line in lines)
    copied = tmp_path / "copy"
    shutil.copytree(root, copied)
    assert run_cli("rebuild", tmp_path / "scenes.jsonl", "--root", copied, "--out", tmp_path / "rebuilt", *SMALL) == 0
    assert "samples equal to the index" in capsys.readouterr().out
    rebuilt = {r["__key__"]: r["meta.json"] for r in _records(tmp_path / "rebuilt")}
    assert rebuilt == {r["__key__"]: r["meta.json"] for r in _records(out)}
    assert run_cli("check-splits", out, out, "--quiet") == 1  # the same scenes in both: a leak, named


@pytest.mark.slow
@needs_real_tum
def test_scenes_of_the_real_recording_keep_the_pair_filters_pairs(tmp_path):
    """Its first 130 frames: 4 scenes of 8 views, the last ending at frame 128 and holding both
    frames of the two pairs kept within 10 frames (116-125 and 119-128) that one scene holds."""
    root = first_frames(TUM_ROOT, 130, tmp_path / "first-frames")
    sequence = ["--root", root, "--size", "128x96", *SMALL]  # the filter measures the source frames at any size
    assert run_cli("filter-rgbd", *sequence, "--out", tmp_path / "scenes", "--scene-views", 8) == 0
    assert run_cli("verify", tmp_path / "scenes") == 0
    assert run_cli("filter-rgbd", *sequence, "--out", tmp_path / "pairs", "--stride", 1, "--window", 10,
                   "--max-partners", 10) == 0
    kept = {pair.frames: pair.scores for pair in iter_pair_samples(str(tmp_path / "pairs"))}
    compared = 0
    for sample in iter_samples(str(tmp_path / "scenes")):
        assert all(view.time is not None for view in sample.views)
        position = {frame: k for k, frame in enumerate(sample.frames)}
        for (a, b), scores in kept.items():
            if a in position and b in position:
                i, j = position[a], position[b]
                assert sample.scene_record.verdict[i][j] == "kept"
                assert sample.scene_record.matrices["visibility"][i, j] == pytest.approx(scores["visibility"], abs=1e-6)
                compared += 1
    assert compared >= 2  # the pairs within 10 frames that both are views of one scene


@pytest.mark.slow
@needs_real_tum
def test_a_32_view_scene_of_the_real_recording(tmp_path):
    """Its first 100 frames, thinned to 3 degrees: a scene of 32 views (stored at 128 x 96: the
    views' size is not what K changes)."""
    out = tmp_path / "tum"
    root = first_frames(TUM_ROOT, 100, tmp_path / "first-frames")
    assert run_cli("filter-rgbd", "--root", root, "--out", out, "--scene-views", 32, "--scene-min-rotation", 3,
                   "--size", "128x96", *SMALL) == 0
    assert run_cli("verify", out) == 0
    samples = list(iter_samples(str(out)))
    assert len(samples[0].views) == 32 and all(view.size == (128, 96) for view in samples[0].views)
    record = samples[0].scene_record
    assert np.isfinite(record.matrices["pose_correction"]).sum() > 0
    assert sum(row.count("kept") for row in record.verdict) > 0


def test_the_decision_record_holds_every_ordered_pair_of_every_scene(scenes, tmp_path):
    root, out = scenes
    record = tmp_path / "decisions.jsonl"
    assert run_cli("filter-sun3d", "--root", root, "--out", tmp_path / "out", *SCENE, "--decisions", record) == 0
    lines = [json.loads(line) for line in record.read_text().splitlines()]
    verdicts = [v for r in _records(out) for row in r["meta.json"]["measurements"]["verdict"] for v in row if v]
    assert len(lines) == len(verdicts)
    assert sum(line["decision"] == "kept" for line in lines) == verdicts.count("kept")
