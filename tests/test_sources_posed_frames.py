"""filter-frames reads any posed RGB-D recording the options describe: every layout written by
posed_frames.write_sequence and nerfstudio.write_transforms reads back the synthetic video's
poses, K, depth and images; defaults are listed as assumptions; a layout it cannot read is
one line naming the file."""

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from conftest import run_cli
from demon_data import geometry
from demon_data.pairs.engine import SequenceFilter
from demon_data.pairs.presets import settings_for
from demon_data.shards.reader import iter_pair_samples, iter_samples
from demon_data.sources import assumptions, nerfstudio, posed_frames
from demon_data.sources.frames import SequenceError
from demon_data.synth import video as synthetic
from faults import SMALL
from pair_samples import pair_fields

pytestmark = pytest.mark.usefixtures("one_torch_thread")
SIZE = (96, 72)
FILTER = ["--size", "64x48", "--stride", 2, "--window", 6, *SMALL]


@pytest.fixture(scope="module")
def video():
    K = geometry.demon_intrinsics(*SIZE).numpy()
    K[0, 2] += 1.25  # off-centre, so that a wrong pixel-centre shift shows
    R, t = synthetic.orbit_trajectory(10, step=0.03)
    images, depths = synthetic.render_video(K, R, t, SIZE)
    depths[3][:8, :8] = 0.0  # unknown depth stays unknown in every encoding
    return K, R, t, images, depths


def check_against_truth(sequence, video, depth_tolerance):
    K, R, t, images, depths = video
    np.testing.assert_allclose(sequence.K, K, atol=1e-9)
    assert sequence.size == SIZE and sequence.usable == list(range(len(images)))
    for k, frame in enumerate(sequence.frames):
        np.testing.assert_allclose(frame.R, R[k], atol=1e-8)
        np.testing.assert_allclose(frame.t, t[k], atol=1e-7)
    for k in (0, 3):
        image, depth = sequence.load(sequence.frames[k])
        assert np.array_equal(image, images[k])
        assert depth.dtype == np.float32 and np.abs(depth - depths[k]).max() <= depth_tolerance
    assert np.all(sequence.load(sequence.frames[3])[1][:8, :8] == 0)


LAYOUTS = [  # names, poses, direction, intrinsics, pixel centre, depth format, depth scale
    ("folders", "rows", "camera-to-world", "file", "integer", "png", None),
    ("patterns", "files", "world-to-camera", "numbers", "half", "exr", None),
    ("unmatched", "tum", "camera-to-world", "file", "integer", "npy", None),
    ("folders", "files", "camera-to-world", "numbers", "integer", "png", 5000.0),
    ("patterns", "rows", "world-to-camera", "file", "half", "npy", 1000.0),
    ("folders", "tum", "world-to-camera", "numbers", "integer", "exr", None),
]


@pytest.mark.parametrize("names,poses,direction,intrinsics,centre,depth_format,scale", LAYOUTS)
def test_every_layout_reads_back_the_ground_truth(video, tmp_path, names, poses, direction, intrinsics, centre,
                                                  depth_format, scale):
    K, R, t, images, depths = video
    options = posed_frames.write_sequence(str(tmp_path), "take", images, depths, R, t, K, names=names, poses=poses,
                                          direction=direction, intrinsics=intrinsics, pixel_centre=centre,
                                          depth_format=depth_format, depth_scale=scale)
    sequence = posed_frames.read_sequence(str(tmp_path), "take", **options)
    tolerance = 0.51 / (scale or 1000.0) if depth_format == "png" else 1e-6 * 10
    check_against_truth(sequence, video, tolerance)
    assert sequence.source == "frames" and sequence.name == "take"
    if names != "unmatched":
        assert [frame.name for frame in sequence.frames] == [f"{k:06d}" for k in range(len(images))]
    stated = "\n".join(sequence.assumptions)
    assert ("K's pixel centres: integer (OpenCV)" in stated) == ("pixel_centre" not in options)
    assert ("depth:" in stated) == ("depth_scale" not in options)
    assert ("poses: camera-to-world (TUM's pose lines" in stated) == (poses == "tum" and direction == "camera-to-world")
    assert (assumptions.NO_FRAME_TIMES in sequence.assumptions) == (poses != "tum")


def test_frame_times_come_from_the_pose_lines_or_the_given_rate(video, tmp_path):
    K, R, t, images, depths = video
    times = 100.0 + np.arange(len(images)) * 0.2
    options = posed_frames.write_sequence(str(tmp_path), "tum", images, depths, R, t, K, poses="tum", times=times)
    sequence = posed_frames.read_sequence(str(tmp_path), "tum", **options, frame_rate=50.0)
    assert [frame.timestamp for frame in sequence.frames] == pytest.approx(times)  # the recording's own times win
    options = posed_frames.write_sequence(str(tmp_path), "rows", images, depths, R, t, K)
    rated = posed_frames.read_sequence(str(tmp_path), "rows", **options, frame_rate=1000.0)
    assert rated.frames[4].timestamp == pytest.approx(0.004)
    unknown = posed_frames.read_sequence(str(tmp_path), "rows", **options)
    assert all(np.isnan(frame.timestamp) for frame in unknown.frames)
    speed = "rejected: pose check cannot judge: angular speed"
    settings = settings_for("paper", stride=1, window=4)
    assert SequenceFilter(unknown, settings).run().counters[speed] == 0
    assert SequenceFilter(rated, settings).run().counters[speed] > 0


def test_names_pair_frames_and_missing_ones_are_counted(video, tmp_path):
    K, R, t, images, depths = video
    options = posed_frames.write_sequence(str(tmp_path), "take", images, depths, R, t, K, poses="files")
    os.remove(tmp_path / "take" / "depth" / "000004.png")
    os.remove(tmp_path / "take" / "pose" / "000006.txt")
    sequence = posed_frames.read_sequence(str(tmp_path), "take", **options)
    assert sequence.usable == [0, 1, 2, 3, 5, 7, 8, 9]
    assert sequence.frames[4].problem[0] == "no depth" and "000004" in sequence.frames[4].problem[1]
    assert sequence.frames[6].problem[0] == "no pose"


def test_nerfstudio_transforms_json(video, tmp_path):
    K, R, t, images, depths = video
    nerfstudio.write_transforms(str(tmp_path), "phone", images, depths, R, t, K)
    sequence = posed_frames.read_sequence(str(tmp_path), "phone", transforms="transforms.json")
    check_against_truth(sequence, video, 0.51 / 1000)
    assert [frame.name for frame in sequence.frames] == [f"frame_{k + 1:05d}" for k in range(len(images))]
    stated = "\n".join(sequence.assumptions)
    assert "OpenGL camera axes" in stated and "half-integer (nerfstudio's)" in stated
    assert "depth: 1000 units per metre (nerfstudio's default depth_unit_scale_factor 0.001" in stated
    # Per-frame intrinsics and the file's own depth unit (0.25 mm).
    nerfstudio.write_transforms(str(tmp_path), "tablet", images, depths, R, t, K, unit_factor=0.00025, per_frame=True)
    sequence = posed_frames.read_sequence(str(tmp_path), "tablet", transforms="transforms.json", frame_rate=30.0)
    check_against_truth(sequence, video, 0.51 * 0.00025)
    assert not any(line.startswith("depth:") for line in sequence.assumptions)
    assert sequence.frames[3].timestamp == pytest.approx(0.1)


def test_nerfstudio_depth_smaller_than_the_images(tmp_path):
    """A phone's LiDAR depth at half the colour size: colour is resampled into the depth map's
    pixels and K scaled with it."""
    big = (192, 144)
    K_big = geometry.demon_intrinsics(*big).numpy()
    K_small = np.diag([0.5, 0.5, 1.0]) @ K_big
    R, t = synthetic.orbit_trajectory(3, step=0.03)
    images, _ = synthetic.render_video(K_big, R, t, big)
    small_images, depths = synthetic.render_video(K_small, R, t, SIZE)
    nerfstudio.write_transforms(str(tmp_path), "lidar", images, depths, R, t, K_big, depth_format="exr")
    sequence = posed_frames.read_sequence(str(tmp_path), "lidar", transforms="transforms.json")
    np.testing.assert_allclose(sequence.K, K_small)
    assert sequence.size == SIZE
    image, depth = sequence.load(sequence.frames[1])
    np.testing.assert_allclose(depth, depths[1], atol=1e-6)
    assert np.abs(image.astype(float) - small_images[1]).mean() < 6.0
    assert any(line.startswith("colour: resampled from 192x144") for line in sequence.assumptions)


def one_line_error(capsys, *argv) -> str:
    """The error of a run into a new output folder (a failed run leaves its manifest)."""
    one_line_error.runs = getattr(one_line_error, "runs", 0) + 1
    out = Path(tempfile.gettempdir()) / f"filter-frames-error-{os.getpid()}-{one_line_error.runs}"
    status = run_cli("filter-frames", *argv, "--out", out, *FILTER)
    shutil.rmtree(out, ignore_errors=True)
    assert status == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("demon-data: error: ") and "Traceback" not in lines[0]
    return lines[0]


def test_a_layout_it_cannot_read_is_one_line_naming_the_file(video, tmp_path, capsys):
    K, R, t, images, depths = video
    root = tmp_path / "take"
    options = posed_frames.write_sequence(str(tmp_path), "take", images, depths, R, t, K)
    common = ["--root", root, "--poses", "poses.txt", "--intrinsics", "K.txt"]
    line = one_line_error(capsys, *common)
    assert "poses.txt: 4x4 poses may map camera to world or world to camera" in line and "--pose-direction" in line
    common += ["--pose-direction", options["pose_direction"]]
    (root / "short.txt").write_text("\n".join((root / "poses.txt").read_text().splitlines()[:-1]))
    assert "short.txt: 9 poses for 10 colour frames" in one_line_error(
        capsys, *common, "--poses", "short.txt")
    (root / "bad.txt").write_text("1 2 3 4 5\n")
    assert "bad.txt:1: 5 numbers; expected a pose per row" in one_line_error(capsys, *common, "--poses", "bad.txt")
    (root / "K4.txt").write_text("1 0 2\n0 1 2\n")
    assert "K4.txt: expected a 3x3 K (9 numbers), found 6" in one_line_error(capsys, *common, "--intrinsics",
                                                                              "K4.txt")
    assert "nowhere: no such folder" in one_line_error(capsys, *common, "--depth", "nowhere")
    os.rename(root / "depth", root / "d")
    os.makedirs(root / "depth")
    for k, name in enumerate(sorted(os.listdir(root / "d"))):
        os.rename(root / "d" / name, root / "depth" / f"x{k}.png")
    assert "no depth file shares a name with a colour frame ('x0' against '000000'" in one_line_error(capsys,
                                                                                                         *common)
    assert run_cli("filter-frames", *common, "--match", "order", "--out", tmp_path / "out", *FILTER) == 0
    nerfstudio.write_transforms(str(tmp_path), "phone", images, depths, R, t, K)
    data = json.loads((tmp_path / "phone" / "transforms.json").read_text())
    del data["frames"][2]["depth_file_path"]
    (tmp_path / "phone" / "transforms.json").write_text(json.dumps(data))
    line = one_line_error(capsys, "--root", tmp_path / "phone", "--transforms", "transforms.json")
    assert "transforms.json: frame 2 has no depth_file_path" in line
    nerfstudio.write_transforms(str(tmp_path), "fisheye", images, depths, R, t, K)
    data = json.loads((tmp_path / "fisheye" / "transforms.json").read_text())
    (tmp_path / "fisheye" / "transforms.json").write_text(json.dumps({**data, "camera_model": "OPENCV_FISHEYE"}))
    with pytest.raises(SequenceError, match="camera_model 'OPENCV_FISHEYE'"):
        posed_frames.read_sequence(str(tmp_path), "fisheye", transforms="transforms.json")


@pytest.fixture(scope="module")
def recordings(video, tmp_path_factory):
    """Two recordings under one root, in the per-frame layout with TUM pose lines."""
    K, R, t, images, depths = video
    root = tmp_path_factory.mktemp("recordings")
    for name in ("kitchen", "hall"):
        options = posed_frames.write_sequence(str(root), name, images, depths, R, t, K, names="patterns",
                                              poses="tum")
    return root, options


def reader_flags(options: dict) -> list:
    return [item for key, value in options.items() for item in (f"--{key.replace('_', '-')}", value)]


def test_filter_frames_writes_pairs_and_lists_its_assumptions(recordings, tmp_path, capsys):
    root, options = recordings
    out = tmp_path / "out"
    assert run_cli("filter-frames", "--root", root / "kitchen", "--out", out, *reader_flags(options), *FILTER) == 0
    printed = capsys.readouterr().out
    assert "assumed (what the input does not say" in printed
    assert "poses: camera-to-world (TUM's pose lines; --pose-direction says otherwise) [1 sequence]" in printed
    assert "depth: 1000 units per metre (the default for 16-bit PNG; --depth-scale says otherwise)" in printed
    samples = list(iter_pair_samples(str(out)))
    assert samples and all(sample.source == "frames" and sample.scene == "kitchen" for sample in samples)
    assert sorted(path.name for path in out.glob("*.tar")) == ["frames-train-000000.tar"]
    counters = json.loads((out / "manifest.json").read_text())["counters"]
    assert any(key.startswith(assumptions.COUNTER + "poses: camera-to-world") for key in counters)


def test_filter_frames_views_split_index_rebuild_and_card(recordings, tmp_path, capsys):
    root, options = recordings
    flags = ["--root", root, "--sequences", "kitchen,hall", *reader_flags(options), *FILTER]
    assert run_cli("filter-frames", *flags, "--views", 3, "--out", tmp_path / "views") == 0
    assert all(len(sample.views) == 3 for sample in iter_samples(str(tmp_path / "views")))
    split = tmp_path / "test.txt"
    split.write_text("hall\n")
    assert run_cli("filter-frames", *flags, "--split", "test", "--split-file", split, "--test-pairs", 4,
                   "--out", tmp_path / "test") == 0
    assert {sample.scene for sample in iter_pair_samples(str(tmp_path / "test"))} == {"hall"}
    assert run_cli("filter-frames", *flags, "--split-file", split, "--out", tmp_path / "train") == 0
    assert {sample.scene for sample in iter_pair_samples(str(tmp_path / "train"))} == {"kitchen"}
    assert run_cli("index", tmp_path / "train", "--out", tmp_path / "pairs.jsonl", "--quiet") == 0
    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    assert run_cli("rebuild", tmp_path / "pairs.jsonl", "--root", copy, "--out", tmp_path / "again", *SMALL) == 0
    first = {sample.key: sample for sample in iter_pair_samples(str(tmp_path / "train"))}
    again = {sample.key: sample for sample in iter_pair_samples(str(tmp_path / "again"))}
    assert sorted(first) == sorted(again)
    for key, sample in first.items():
        for name in ("image1", "image2", "depth1", "K", "R", "t"):
            np.testing.assert_array_equal(pair_fields(sample)[name], pair_fields(again[key])[name])
    assert run_cli("card", tmp_path / "train", "--out", tmp_path / "card" / "DATASET.md", "--quiet") == 0
    card = (tmp_path / "card" / "DATASET.md").read_text()
    assert "your posed RGB-D recordings" in card
