"""SUN3D and TUM RGB-D readers: conventions, association and bad input."""

import os

import cv2
import numpy as np
import pytest

from demon_data import geometry
from demon_data.geometry import np as gnp
from demon_data.sources import sun3d, tum
from demon_data.synth import video as synthetic
from demon_data.sources.frames import FrameError, SequenceError

SIZE = (64, 48)


def _video(count=6, step=0.03):
    K = geometry.demon_intrinsics(*SIZE).numpy()
    R, t = synthetic.orbit_trajectory(count, step=step)
    images, depths = synthetic.render_video(K, R, t, SIZE)
    return K, R, t, images, depths


def _quaternion_to_matrix(q):
    """Hamilton unit quaternion (x, y, z, w) to a rotation matrix, written out by hand."""
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


# -- SUN3D ------------------------------------------------------------------------------------

def test_sun3d_depth_bit_rotation():
    # 1234 mm is stored as (1234 << 3) | (1234 >> 13) = 9872.
    np.testing.assert_allclose(sun3d.decode_depth(np.array([[9872, 0]], np.uint16)), [[1.234, 0.0]], rtol=1e-7)
    depth = np.array([[0.0, 0.5, 2.345, 8.191, 9.0, np.inf]], np.float32)
    back = sun3d.decode_depth(sun3d.encode_depth(depth))
    np.testing.assert_allclose(back, [[0.0, 0.5, 2.345, 8.191, 0.0, 0.0]], atol=1e-6)


def test_sun3d_round_trip_and_pixel_convention(tmp_path):
    K, R, t, images, depths = _video()
    sun3d.write_sequence(str(tmp_path), "loc/seq", images, depths, K, R, t)
    file_K = np.loadtxt(tmp_path / "loc/seq/intrinsics.txt")
    assert file_K[0, 2] == pytest.approx(K[0, 2] + 0.5)
    seq = sun3d.read_sequence(str(tmp_path), "loc/seq")
    np.testing.assert_allclose(seq.K, K)
    assert seq.size == SIZE and len(seq.frames) == 6 and seq.usable == list(range(6))
    for frame, Ri, ti in zip(seq.frames, R, t):
        np.testing.assert_allclose(frame.R, Ri, atol=1e-9)
        np.testing.assert_allclose(frame.t, ti, atol=1e-9)
    image, depth = seq.load(seq.frames[2])
    np.testing.assert_allclose(depth, depths[2], atol=6e-4)
    assert np.abs(image.astype(int) - images[2]).mean() < 3
    # The toolbox back-projects MATLAB pixel u (1-based) as (u - cx) z / fx; ours at col + 0.5.
    points = gnp.backproject(depth.astype(np.float64), seq.K)
    u = np.arange(1, SIZE[0] + 1)[None, :]
    toolbox_x = (u - file_K[0, 2]) * depth / file_K[0, 0]
    np.testing.assert_allclose(points[..., 0], toolbox_x, atol=1e-5)


def test_sun3d_newest_extrinsics_and_nearest_depth(tmp_path):
    K, R, t, images, depths = _video()
    seq_dir = sun3d.write_sequence(str(tmp_path), "a/b", images, depths, K, R, t)
    # An older extrinsics file with other poses must be ignored.
    older = np.tile(np.hstack([np.eye(3), np.ones((3, 1))]), (6, 1))
    np.savetxt(os.path.join(seq_dir, "extrinsics", "20130101000000.txt"), older)
    # Move every depth file's timestamp by 10 ms and drop frame 3's depth entirely.
    depth_dir = os.path.join(seq_dir, "depthTSDF")
    for name in sorted(os.listdir(depth_dir)):
        frame_id, stamp = sun3d.parse_name(name)
        new = f"{frame_id:07d}-{stamp + 10000:012d}.png"
        os.rename(os.path.join(depth_dir, name), os.path.join(depth_dir, new))
    os.remove(os.path.join(depth_dir, sorted(os.listdir(depth_dir))[3]))
    seq = sun3d.read_sequence(str(tmp_path), "a/b", max_depth_dt=0.03)
    np.testing.assert_allclose(seq.frames[1].t, t[1], atol=1e-9)
    names = [os.path.basename(f.depth_path)[:7] for f in seq.frames]
    # Frame 4 (0-based 3) lost its depth: image 3 is 23 ms from depth 3 and 43 ms from 4.
    assert names == ["0000001", "0000002", "0000003", "0000003", "0000005", "0000006"]
    strict = sun3d.read_sequence(str(tmp_path), "a/b", max_depth_dt=0.02)
    assert strict.frames[3].problem[0] == "no depth within dt"
    assert strict.usable == [0, 1, 2, 4, 5]


def test_sun3d_bad_input(tmp_path):
    K, R, t, images, depths = _video()
    seq_dir = sun3d.write_sequence(str(tmp_path), "x/y", images, depths, K, R, t)
    ext = os.path.join(seq_dir, "extrinsics", "20140101000000.txt")
    rows = np.loadtxt(ext)
    rows[3 * 2, 0] = np.nan  # frame 2: NaN
    rows[3 * 4: 3 * 4 + 3, :3] *= 1.1  # frame 4: scaled, not a rotation
    np.savetxt(ext, rows)
    seq = sun3d.read_sequence(str(tmp_path), "x/y")
    assert seq.frames[2].problem[0] == "pose not finite"
    assert seq.frames[4].problem[0] == "pose rotation not orthonormal"
    assert ext in seq.frames[4].problem[1]
    depth_file = seq.frames[1].depth_path
    with open(depth_file, "wb") as handle:
        handle.write(b"not a png")
    with pytest.raises(FrameError, match=os.path.basename(depth_file)):
        seq.load(seq.frames[1])
    jpeg = seq.frames[3].image_path  # OpenCV alone would decode the first half silently
    with open(jpeg, "rb") as handle:
        data = handle.read()
    with open(jpeg, "wb") as handle:
        handle.write(data[: len(data) // 2])
    with pytest.raises(FrameError, match=os.path.basename(jpeg)) as error:
        seq.load(seq.frames[3])
    assert error.value.reason == "image unreadable"
    np.savetxt(ext, rows[:-3])
    with pytest.raises(SequenceError, match="5 poses for 6 images") as error:
        sun3d.read_sequence(str(tmp_path), "x/y")
    assert error.value.reason == "fewer poses than images"
    os.remove(ext)
    with pytest.raises(SequenceError) as error:
        sun3d.read_sequence(str(tmp_path), "x/y")
    assert error.value.reason == "no extrinsics" and "extrinsics" in str(error.value)


# -- TUM --------------------------------------------------------------------------------------

def test_tum_names_and_calibrations():
    assert tum.short_name("rgbd_dataset_freiburg2_360_hemisphere") == "fr2_360_hemisphere"
    assert tum.camera_of("rgbd_dataset_freiburg3_teddy") == "fr3"
    with pytest.raises(SequenceError):
        tum.camera_of("my_video")
    K = tum.to_pixel_centres(tum.intrinsics("fr1")[0])
    assert (K[0, 2], K[1, 2]) == pytest.approx((318.643040 + 0.5, 255.313989 + 0.5))


def test_tum_round_trip_quaternions_and_association(tmp_path):
    K, R, t, images, depths = _video()
    name = "rgbd_dataset_freiburg3_synthetic"
    tum.write_sequence(str(tmp_path), name, images, depths, R, t)
    seq = tum.read_sequence(str(tmp_path), name)
    assert seq.name == "fr3_synthetic" and seq.usable == list(range(6))
    np.testing.assert_allclose(seq.K, tum.camera_matrix("fr3", SIZE))
    gt = np.loadtxt(tmp_path / name / "groundtruth.txt")
    for i, frame in enumerate(seq.frames):
        np.testing.assert_allclose(frame.R, R[i], atol=1e-7)
        np.testing.assert_allclose(frame.t, t[i], atol=1e-7)
        # Independent check of the quaternion convention: camera-to-world rotation = R^T.
        np.testing.assert_allclose(_quaternion_to_matrix(gt[2 * i, 4:8]), R[i].T, atol=1e-7)
    _, depth = seq.load(seq.frames[4])
    np.testing.assert_allclose(depth, depths[4], atol=1.01e-4)  # 5000 per metre


def test_tum_pose_interpolation_and_missing_ground_truth(tmp_path):
    seq_dir = tmp_path / "rgbd_dataset_freiburg3_line"
    (seq_dir / "rgb").mkdir(parents=True)
    (seq_dir / "depth").mkdir()
    image = np.zeros((48, 64, 3), np.uint8)
    cv2.imwrite(str(seq_dir / "rgb/a.png"), image)
    cv2.imwrite(str(seq_dir / "rgb/b.png"), image)
    cv2.imwrite(str(seq_dir / "depth/a.png"), np.full((48, 64), 5000, np.uint16))
    (seq_dir / "rgb.txt").write_text("# rgb\n10.004 rgb/a.png\n10.500 rgb/b.png\n")
    (seq_dir / "depth.txt").write_text("10.010 depth/a.png\n10.490 depth/a.png\n")
    # Camera moving along +x at 1 m/s, turning about +z at 1 rad/s, sampled at 100 Hz to 10.1 s.
    lines = []
    for time in np.arange(10.0, 10.1, 0.01):
        angle = time - 10.0
        q = (0.0, 0.0, np.sin(angle / 2), np.cos(angle / 2))
        lines.append(f"{time:.4f} {angle:.6f} 0 0 " + " ".join(f"{v:.9f}" for v in q))
    (seq_dir / "groundtruth.txt").write_text("\n".join(lines) + "\n")
    seq = tum.read_sequence(str(tmp_path), seq_dir.name)
    frame = seq.frames[0]
    centre = gnp.camera_center(frame.R, frame.t)
    np.testing.assert_allclose(centre, [0.004, 0, 0], atol=1e-9)
    expected = gnp.angle_axis_to_matrix(np.array([0.0, 0.0, 0.004])).T  # world-to-camera
    np.testing.assert_allclose(frame.R, expected, atol=1e-9)
    assert seq.frames[1].problem[0] == "no pose within dt"


def test_tum_undistortion_maps_image_and_depth(tmp_path):
    """A depth map whose value encodes the source column lands where OpenCV's model says."""
    width, height = 640, 480
    K_cv, distortion = tum.intrinsics("fr1")
    seq_dir = tmp_path / "rgbd_dataset_freiburg1_coords"
    (seq_dir / "rgb").mkdir(parents=True)
    (seq_dir / "depth").mkdir()
    cv2.imwrite(str(seq_dir / "rgb/a.png"), np.zeros((height, width, 3), np.uint8))
    columns = np.tile(np.arange(width, dtype=np.uint16) * 50 + 50, (height, 1))
    cv2.imwrite(str(seq_dir / "depth/a.png"), columns)
    (seq_dir / "rgb.txt").write_text("1.0 rgb/a.png\n")
    (seq_dir / "depth.txt").write_text("1.0 depth/a.png\n")
    (seq_dir / "groundtruth.txt").write_text("0.995 0 0 0 0 0 0 1\n1.005 0 0 0 0 0 0 1\n")
    seq = tum.read_sequence(str(tmp_path), seq_dir.name)
    _, depth = seq.load(seq.frames[0])
    source_column = depth * tum.DEPTH_SCALE / 50 - 1
    # Undistorted pixel centre (x+0.5, y+0.5) in our K is the ray K^-1 p; OpenCV distorts it.
    ys, xs = np.mgrid[100:400:37, 100:560:41]
    pix = np.stack([xs + 0.5, ys + 0.5, np.ones_like(xs)], -1).reshape(-1, 3).astype(np.float64)
    rays = pix @ np.linalg.inv(seq.K).T
    projected, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K_cv, distortion)
    np.testing.assert_allclose(source_column[ys, xs].ravel(), projected[:, 0, 0], atol=0.75)
    assert np.abs(source_column[ys, xs].ravel() - xs.ravel()).max() > 3  # distortion is real


def test_tum_bad_input(tmp_path):
    K, R, t, images, depths = _video(count=3)
    name = "rgbd_dataset_freiburg3_bad"
    seq_dir = tum.write_sequence(str(tmp_path), name, images, depths, R, t)
    os.remove(os.path.join(seq_dir, "groundtruth.txt"))
    with pytest.raises(SequenceError, match="groundtruth.txt"):
        tum.read_sequence(str(tmp_path), name)
    with open(os.path.join(seq_dir, "groundtruth.txt"), "w") as handle:
        handle.write("5.0 0 0 0 0 0 0 1\n5.01 0 0 0 0 0 0 1\n")
    with pytest.raises(SequenceError, match="no image has both") as error:
        tum.read_sequence(str(tmp_path), name)
    assert error.value.reason == "timestamps do not associate"


# -- real-data tolerances ---------------------------------------------------------------------

def _rounded_rotation_error(R, rng, size=2e-4):
    """World-to-camera rotations with entries off by up to ``size`` (as rounded exports are)."""
    return R + rng.uniform(-size, size, R.shape)


def test_nearly_orthonormal_rotations_are_projected_and_reported(tmp_path):
    K, R, t, images, depths = _video()
    rng = np.random.default_rng(3)
    noisy = _rounded_rotation_error(R, rng)
    noisy[4] = R[4] * 1.05  # 10 % off orthonormal: not a rounded rotation
    sun3d.write_sequence(str(tmp_path), "loc/rounded", images, depths, K, noisy, t)
    seq = sun3d.read_sequence(str(tmp_path), "loc/rounded")
    assert seq.usable == [0, 1, 2, 3, 5]
    assert seq.frames[4].problem[0] == "pose rotation not orthonormal"
    for i in seq.usable:
        frame = seq.frames[i]
        np.testing.assert_allclose(frame.R @ frame.R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(frame.R) == pytest.approx(1.0)
        # The nearest rotation of R + noise is back within the noise of R, the centre kept.
        np.testing.assert_allclose(frame.R, R[i], atol=4e-4)
        np.testing.assert_allclose(gnp.camera_center(frame.R, frame.t),
                                   gnp.camera_center(R[i], t[i]), atol=1e-3)
        assert 1e-5 < frame.rotation_correction < 4e-4
    from demon_data.pairs.engine import SequenceFilter
    from demon_data.pairs.presets import settings_for

    counters = SequenceFilter(seq, settings_for("paper")).run().counters
    assert counters["frames with rotation projected onto SO(3)"] == 5
    assert counters["largest rotation correction"] == pytest.approx(
        max(seq.frames[i].rotation_correction for i in seq.usable))
    assert counters["frames skipped: pose rotation not orthonormal"] == 1


def test_largest_correction_is_merged_by_maximum():
    from demon_data.shards.manifest import sum_counters

    merged = sum_counters([{"frames": 3, "largest rotation correction": 2e-4},
                           {"frames": 4, "largest rotation correction": 5e-5}])
    assert merged == {"frames": 7, "largest rotation correction": 2e-4}


def _tum_folder(tmp_path, name, image_times, gt_times, positions=None):
    """A TUM sequence of grey images whose ground-truth camera moves along +x at 1 m/s."""
    seq_dir = tmp_path / name
    (seq_dir / "rgb").mkdir(parents=True)
    (seq_dir / "depth").mkdir()
    cv2.imwrite(str(seq_dir / "rgb/a.png"), np.zeros((48, 64, 3), np.uint8))
    cv2.imwrite(str(seq_dir / "depth/a.png"), np.full((48, 64), 5000, np.uint16))
    (seq_dir / "rgb.txt").write_text("".join(f"{s:.6f} rgb/a.png\n" for s in image_times))
    (seq_dir / "depth.txt").write_text("".join(f"{s:.6f} depth/a.png\n" for s in image_times))
    xs = gt_times - gt_times[0] if positions is None else positions
    (seq_dir / "groundtruth.txt").write_text(
        "# timestamp tx ty tz qx qy qz qw\n" + "".join(f"{s:.6f} {x:.6f} 0 0 0 0 0 1\n" for s, x in zip(gt_times, xs)))
    return seq_dir


def _centre_x(frame):
    return gnp.camera_center(frame.R, frame.t)[0]


def test_tum_frame_rate_ground_truth_equal_and_offset_timestamps(tmp_path):
    images = 100.0 + np.arange(10) / 30.0
    # One pose per image at the image times (ICL-NUIM, ETH3D style).
    equal = _tum_folder(tmp_path, "rgbd_dataset_freiburg3_equal", images, images)
    seq = tum.read_sequence(str(tmp_path), equal.name)
    assert seq.usable == list(range(10))
    np.testing.assert_allclose([_centre_x(f) for f in seq.frames], images - images[0], atol=1e-6)
    # Ground truth 4 ms after each image: interpolated across the 33 ms frame interval.
    offset = _tum_folder(tmp_path, "rgbd_dataset_freiburg3_offset", images, images + 0.004)
    seq = tum.read_sequence(str(tmp_path), offset.name)
    assert seq.usable == list(range(10))
    np.testing.assert_allclose([_centre_x(f) for f in seq.frames[1:]], images[1:] - images[0] - 0.004,
                               atol=1e-6)
    # Image 0 precedes the first sample by 4 ms: it takes that nearest sample (within 0.01 s) ...
    assert _centre_x(seq.frames[0]) == pytest.approx(0.0, abs=1e-9)
    # ... or has no pose when --max-pose-dt is tighter.
    seq = tum.read_sequence(str(tmp_path), offset.name, max_pose_dt=0.003)
    assert seq.usable == list(range(1, 10)) and seq.frames[0].problem[0] == "no pose within dt"
    # With a gap limit below the frame interval, every image takes its nearest sample.
    seq = tum.read_sequence(str(tmp_path), offset.name, max_pose_dt=0.005, max_pose_gap=0.02)
    np.testing.assert_allclose([_centre_x(f) for f in seq.frames], images - images[0], atol=1e-6)
    with pytest.raises(SequenceError, match="no image has both"):
        tum.read_sequence(str(tmp_path), offset.name, max_pose_dt=0.001, max_pose_gap=0.02)


def test_tum_motion_capture_starting_late_and_with_a_gap(tmp_path):
    images = 50.0 + np.arange(30) / 30.0
    gt = np.arange(50.5, 51.0, 0.01)  # 100 Hz, the first half second has none
    gt = gt[(gt < 50.7) | (gt > 50.8)]  # and a 0.11 s gap
    folder = _tum_folder(tmp_path, "rgbd_dataset_freiburg3_late", images, gt, positions=gt - 50.0)
    seq = tum.read_sequence(str(tmp_path), folder.name)
    posed = [i for i in range(30) if seq.frames[i].usable]
    inside_gap = [i for i in range(30) if 50.7 + 0.01 < images[i] < 50.8 - 0.01]
    assert inside_gap and not set(inside_gap) & set(posed)
    assert all(images[i] >= 50.5 - 0.01 for i in posed) and len(posed) >= 8
    for i in posed:
        assert _centre_x(seq.frames[i]) == pytest.approx(images[i] - 50.0, abs=1e-6)
    reasons = {f.problem[0] for f in seq.frames if f.problem}
    assert reasons == {"no pose within dt"}
