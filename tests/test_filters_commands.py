"""filter-sun3d and filter-rgbd end to end on synthetic videos written in both layouts."""

import json
import os

import numpy as np
import pytest

from demon_data import cli, geometry
from demon_data.geometry import np as gnp
from demon_data.shards.reader import iter_pair_samples
from demon_data.sources import sun3d, tum
from demon_data.synth import video as synthetic

SIZE = (80, 60)
FRAMES = 40
COMMON = ["--workers", "0", "--quiet", "--size", "64x48", "--stride", "3", "--window", "20"]


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _render(seed, K=None):
    return synthetic.video_with_faults(FRAMES, SIZE, seed=seed, perturbed=12, wrong_depth=(6, 30),
                                       looking_away=30, K=K)


@pytest.fixture(scope="module")
def roots(tmp_path_factory):
    base = tmp_path_factory.mktemp("videos")
    for name, seed in (("office/take_1", 0), ("hotel/take_2", 1)):
        K, images, depths, R, t = _render(seed)
        sun3d.write_sequence(str(base / "sun3d"), name, images, depths, K, R, t)
    # A sequence the reconstruction never finished: no extrinsics.
    sun3d.write_sequence(str(base / "sun3d"), "lab/take_3", images[:5], depths[:5], K, R[:5], t[:5])
    for entry in os.listdir(base / "sun3d/lab/take_3/extrinsics"):
        os.remove(base / "sun3d/lab/take_3/extrinsics" / entry)
    K_fr3 = tum.camera_matrix("fr3", SIZE)
    for name, seed in (("rgbd_dataset_freiburg3_office", 2), ("rgbd_dataset_freiburg3_teddy", 3)):
        K, images, depths, R, t = _render(seed, K_fr3)
        tum.write_sequence(str(base / "tum"), name, images, depths, R, t)
    return base


def _run(capsys, *argv):
    status = cli.main(list(argv))
    out = capsys.readouterr()
    return status, out.out, out.err


def _check_against_renderer(out_dir):
    """Independent check of each stored pair: re-render the room from the stored pose and K."""
    samples = list(iter_pair_samples(str(out_dir)))
    assert samples
    K = geometry.demon_intrinsics(64, 48).numpy()
    for sample in samples[:: max(1, len(samples) // 6)]:
        np.testing.assert_allclose(sample.views[0].K, K, atol=1e-9)
        key, source = sample.views
        _, depth = synthetic.render_room(key.K, key.R, key.t, (64, 48))
        relative = np.abs(sample.views[0].depth - depth) / depth
        assert np.median(relative) < 0.01 and np.mean(relative < 0.03) > 0.85
        # The stored motion warps image 2 onto image 1 (the pair is photo-consistent).
        error = gnp.photo_consistency_error(
            sample.views[0].image.transpose(2, 0, 1) / 255.0, sample.views[1].image.transpose(2, 0, 1) / 255.0,
            sample.views[0].depth.astype(np.float64), sample.views[0].K, sample.motion().R, sample.motion().t)
        assert error < 0.06
        assert sample.metric_scale and sample.motion_known and sample.views[1].depth is None
        assert sample.scores["baseline"] >= 0.05
        R12, t12 = gnp.relative_motion(key.pose[:, :3], key.pose[:, 3], source.pose[:, :3], source.pose[:, 3])
        np.testing.assert_allclose(sample.motion().R, R12, atol=1e-9)
    return samples


@pytest.mark.slow
def test_filter_sun3d_train(roots, tmp_path, capsys):
    out = tmp_path / "sun3d"
    status, stdout, _ = _run(capsys, "filter-sun3d", "--root", str(roots / "sun3d"), "--out", str(out), *COMMON)
    assert status == 0
    assert "rejections:" in stdout and "sequences skipped: no extrinsics" in stdout
    manifest = json.loads((out / "manifest.json").read_text())
    counters = manifest["counters"]
    assert counters["sequences"] == 3 and counters["sequences skipped: no extrinsics"] == 1
    assert counters["rejected: baseline"] > 0 and counters["rejected: visibility"] > 0
    assert counters["frames decoded"] <= 2 * FRAMES
    samples = _check_against_renderer(out)
    assert {s.scene for s in samples} == {"office/take_1", "hotel/take_2"}
    for s in samples:
        assert 12 not in [int(f[:7]) - 1 for f in s.frames]  # the perturbed frame (1-based ids)
    assert cli.main(["verify", str(out), "--quiet"]) == 0
    first = (out / "sun3d-train-000000.tar").read_bytes()
    # A rerun resumes (nothing to do); a fresh run writes the same bytes.
    status, stdout, _ = _run(capsys, "filter-sun3d", "--root", str(roots / "sun3d"), "--out", str(out), *COMMON)
    assert status == 0 and "3 already complete" in stdout
    again = tmp_path / "again"
    _run(capsys, "filter-sun3d", "--root", str(roots / "sun3d"), "--out", str(again), *COMMON)
    assert (again / "sun3d-train-000000.tar").read_bytes() == first


def test_filter_sun3d_test_split_and_strict(roots, tmp_path, capsys):
    split = tmp_path / "test_scenes.txt"
    split.write_text("# test scenes\nhotel\n")
    out = tmp_path / "test"
    status, _, _ = _run(capsys, "filter-sun3d", "--root", str(roots / "sun3d"), "--out", str(out),
                        "--split", "test", "--split-file", str(split), "--test-pairs", "4", *COMMON)
    assert status == 0
    samples = list(iter_pair_samples(str(out)))
    assert len(samples) == 4 and {s.scene for s in samples} == {"hotel/take_2"}
    frames = sorted(int(s.frames[0][:7]) for s in samples)
    assert min(np.diff(frames)) >= 3  # spread over the video, not clustered
    status, _, stderr = _run(capsys, "filter-sun3d", "--root", str(roots / "sun3d"), "--out",
                             str(tmp_path / "strict"), "--strict", *COMMON)
    assert status == 2 and "extrinsics" in stderr and len(stderr.strip().splitlines()) == 1


def test_unreadable_depth_is_counted_or_fatal(roots, tmp_path, capsys):
    root = tmp_path / "broken"
    K, images, depths, R, t = _render(4)
    sun3d.write_sequence(str(root), "office/take_9", images, depths, K, R, t)
    victim = sorted(os.listdir(root / "office/take_9/depthTSDF"))[9]
    (root / "office/take_9/depthTSDF" / victim).write_bytes(b"\x89PNG broken")
    status, stdout, _ = _run(capsys, "filter-sun3d", "--root", str(root), "--out", str(tmp_path / "a"), *COMMON)
    assert status == 0 and "frames skipped: depth unreadable" in stdout
    for sample in iter_pair_samples(str(tmp_path / "a")):
        assert victim[:-4] not in sample.frames
    status, _, stderr = _run(capsys, "filter-sun3d", "--root", str(root), "--out", str(tmp_path / "b"),
                             "--strict", *COMMON)
    assert status == 2 and victim in stderr and len(stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_filter_rgbd_train_and_default_test_sequences(roots, tmp_path, capsys):
    out = tmp_path / "rgbd"
    status, stdout, _ = _run(capsys, "filter-rgbd", "--root", str(roots / "tum"), "--out", str(out),
                             "--sequences", "fr3_office,rgbd_dataset_freiburg3_teddy", *COMMON)
    assert status == 0 and "rejections:" in stdout
    samples = _check_against_renderer(out)
    assert {s.scene for s in samples} == {"fr3_office"}  # fr3_teddy is one of the paper's test sequences
    assert all(s.source == "tum" and "." not in s.key for s in samples)
    assert cli.main(["verify", str(out), "--quiet"]) == 0
    status, _, _ = _run(capsys, "filter-rgbd", "--root", str(roots / "tum"), "--out", str(tmp_path / "t"),
                        "--split", "test", "--test-pairs", "3", *COMMON)
    assert status == 0
    assert {s.scene for s in iter_pair_samples(str(tmp_path / "t"))} == {"fr3_teddy"}


def test_released_code_preset_writes_groups(roots, tmp_path, capsys):
    out = tmp_path / "released"
    status, stdout, _ = _run(capsys, "filter-sun3d", "--root", str(roots / "sun3d"), "--out", str(out),
                             "--workers", "0", "--quiet", "--size", "native", "--preset", "released-code",
                             "--sharpness-window", "3")
    assert status == 0 and "rejected: depth consistency" in stdout
    samples = list(iter_pair_samples(str(out)))
    assert samples and all(s.views[1].depth is not None and s.views[0].image.shape == (60, 80, 3) for s in samples)
    assert {s.scores["tested"] for s in samples} >= {"reference-partner", "partner-reference"}
    assert cli.main(["verify", str(out), "--quiet"]) == 0


def _small_sun3d(root, names, seed=10):
    """Short 64x48 SUN3D-layout videos under ``root``; returns their folders."""
    for offset, name in enumerate(names):
        K, images, depths, R, t = synthetic.video_with_faults(12, (64, 48), seed=seed + offset)
        sun3d.write_sequence(str(root), name, images, depths, K, R, t)
    return [root / name for name in names]


def _drop_extrinsics(take):
    for entry in os.listdir(take / "extrinsics"):
        os.remove(take / "extrinsics" / entry)


SMALL_RUN = ["--workers", "0", "--quiet", "--size", "64x48", "--stride", "3", "--window", "8"]


def test_skips_name_their_first_files_in_summary_and_manifest(tmp_path, capsys):
    root = tmp_path / "root"
    good, no_poses, bad_depth = _small_sun3d(root, ("a/take", "b/take", "c/take"))
    _drop_extrinsics(no_poses)
    broken = sorted(os.listdir(bad_depth / "depthTSDF"))[2:8]
    for name in broken:
        (bad_depth / "depthTSDF" / name).write_bytes(b"\x89PNG broken")
    out = tmp_path / "one"
    status, stdout, _ = _run(capsys, "filter-sun3d", "--root", str(root), "--out", str(out), *SMALL_RUN)
    assert status == 0
    line = next(line for line in stdout.splitlines() if line.startswith("skipped 1 sequence: no extrinsics"))
    assert f"(first: {no_poses.resolve() / 'extrinsics'}" in line
    depth_line = next(line for line in stdout.splitlines()
                      if line.startswith("skipped ") and "depth unreadable" in line)
    assert str(bad_depth.resolve() / "depthTSDF") in depth_line
    manifest = json.loads((out / "manifest.json").read_text())
    examples = manifest["skip_examples"]
    assert examples["sequences skipped: no extrinsics"][0].startswith(str(no_poses.resolve() / "extrinsics"))
    depth_examples = examples["frames skipped: depth unreadable"]
    count = manifest["counters"]["frames skipped: depth unreadable"]
    assert len(depth_examples) == min(count, 3) >= 2 and len(set(depth_examples)) == len(depth_examples)
    assert all(os.path.basename(m.split(":")[0]) in broken for m in depth_examples)
    # Resumed and job-array runs keep the same examples: a rerun, three tasks merged.
    status, stdout_again, _ = _run(capsys, "filter-sun3d", "--root", str(root), "--out", str(out), *SMALL_RUN)
    assert status == 0 and "3 already complete" in stdout_again and line in stdout_again
    array = tmp_path / "array"
    for task in range(3):
        assert _run(capsys, "filter-sun3d", "--root", str(root), "--out", str(array), *SMALL_RUN,
                    "--task-index", str(task), "--num-tasks", "3")[0] == 0
    assert _run(capsys, "merge", str(array))[0] == 0
    assert json.loads((array / "manifest.json").read_text())["skip_examples"] == examples


def test_nothing_usable_is_an_error_but_nothing_kept_is_not(tmp_path, capsys):
    root = tmp_path / "root"
    takes = _small_sun3d(root, ("a/take", "b/take"))
    for take in takes:
        _drop_extrinsics(take)
    status, stdout, stderr = _run(capsys, "filter-sun3d", "--root", str(root), "--out", str(tmp_path / "o"), *SMALL_RUN)
    lines = stderr.strip().splitlines()
    assert status == 2 and len(lines) == 1 and lines[0].startswith(f"demon-data: error: {root}: nothing usable")
    assert "no extrinsics" in lines[0] and str(takes[0].resolve() / "extrinsics") in lines[0]
    assert "skipped 2 sequences: no extrinsics" in stdout  # the summary still comes first
    # A task of a job array that got only bad sequences is no error: the others may have data.
    status, _, _ = _run(capsys, "filter-sun3d", "--root", str(root), "--out", str(tmp_path / "t"), *SMALL_RUN,
                        "--task-index", "0", "--num-tasks", "2")
    assert status == 0
    # Usable frames whose candidates all fail a criterion: a run that keeps nothing, and says why.
    _small_sun3d(tmp_path / "good", ("a/take",))
    status, stdout, stderr = _run(capsys, "filter-sun3d", "--root", str(tmp_path / "good"), "--out",
                                  str(tmp_path / "none"), *SMALL_RUN, "--min-baseline", "100")
    assert status == 0 and not stderr.strip(), stderr
    assert "rejected: baseline" in stdout and manifest_counter(tmp_path / "none", "pairs kept") == 0


def manifest_counter(out, name):
    return json.loads((out / "manifest.json").read_text())["counters"].get(name, 0)


def test_a_tum_folder_of_unknown_camera_is_named_by_its_path(tmp_path, capsys):
    K, images, depths, R, t = synthetic.video_with_faults(12, (64, 48), seed=3, K=tum.camera_matrix("fr3", (64, 48)))
    tum.write_sequence(str(tmp_path / "tum"), "rgbd_dataset_freiburg3_office", images, depths, R, t)
    os.rename(tmp_path / "tum" / "rgbd_dataset_freiburg3_office", tmp_path / "tum" / "my_office")
    status, _, stderr = _run(capsys, "filter-rgbd", "--root", str(tmp_path / "tum"), "--out", str(tmp_path / "o"),
                             *SMALL_RUN)
    assert status == 2 and "unknown camera" in stderr and str((tmp_path / "tum" / "my_office").resolve()) in stderr
