"""7-Scenes / 3DMatch and ScanNet readers on layouts the tests write: conventions, lost
tracking, rounded rotations, and the colour-to-depth registration of ScanNet."""

import os

import numpy as np
import pytest

from demon_data import geometry
from demon_data.geometry import np as gnp
from demon_data.pairs.engine import SequenceFilter
from demon_data.pairs.presets import settings_for
from demon_data.sources import scannet, sevenscenes
from demon_data.synth import video as synthetic

pytestmark = pytest.mark.usefixtures("one_torch_thread")
SIZE = (96, 72)


def _video(count=8, size=SIZE, K=None, step=0.03):
    K = geometry.demon_intrinsics(*size).numpy() if K is None else K
    R, t = synthetic.orbit_trajectory(count, step=step)
    images, depths = synthetic.render_video(K, R, t, size)
    return K, R, t, images, depths


def test_7scenes_round_trip_invalid_depth_and_bad_poses(tmp_path):
    K, R, t, images, depths = _video()
    depths[2][:10, :10] = 0.0  # written as 65535, read back as unknown
    seq_dir = sevenscenes.write_sequence(str(tmp_path), "chess/seq-01", images, depths, R, t, K=K)
    raw = __import__("cv2").imread(os.path.join(seq_dir, "frame-000002.depth.png"), -1)
    assert raw[0, 0] == 65535
    # Lost tracking (-inf), a garbage pose and a missing pose file.
    np.savetxt(os.path.join(seq_dir, "frame-000003.pose.txt"), np.full((4, 4), -np.inf))
    with open(os.path.join(seq_dir, "frame-000004.pose.txt"), "w") as handle:
        handle.write("not a pose\n")
    os.remove(os.path.join(seq_dir, "frame-000005.pose.txt"))
    # 7-8 significant digits, as 7-Scenes stores them: about 1e-4 off orthonormal.
    rounded = np.loadtxt(os.path.join(seq_dir, "frame-000006.pose.txt"))
    np.savetxt(os.path.join(seq_dir, "frame-000006.pose.txt"), rounded, fmt="%.4f")
    assert sevenscenes.list_sequences(str(tmp_path)) == ["chess/seq-01"]
    seq = sevenscenes.read_sequence(str(tmp_path), "chess/seq-01")
    np.testing.assert_allclose(seq.K, K)
    assert seq.size == SIZE and seq.usable == [0, 1, 2, 6, 7]
    assert [seq.frames[i].problem[0] for i in (3, 4, 5)] == ["lost tracking", "pose not finite", "no pose"]
    for i in (0, 1, 7):
        np.testing.assert_allclose(seq.frames[i].R, R[i], atol=1e-7)
        np.testing.assert_allclose(seq.frames[i].t, t[i], atol=1e-6)
    assert seq.frames[6].rotation_correction > 1e-6
    np.testing.assert_allclose(seq.frames[6].R, R[6], atol=2e-4)
    image, depth = seq.load(seq.frames[2])
    assert depth[0, 0] == 0 and np.abs(depth[20:, 20:] - depths[2][20:, 20:]).max() <= 5.1e-4
    assert np.array_equal(image, images[2])
    counters = SequenceFilter(seq, settings_for("paper", stride=1)).run().counters
    assert counters["frames skipped: lost tracking"] == 1 and counters["frames skipped: no pose"] == 1


def test_7scenes_default_intrinsics_and_3dmatch_scene_level_file(tmp_path):
    K, R, t, images, depths = _video(count=2)
    seq_dir = sevenscenes.write_sequence(str(tmp_path), "office/seq-02", images, depths, R, t, colour_ext="jpg")
    seq = sevenscenes.read_sequence(str(tmp_path), "office/seq-02")
    np.testing.assert_allclose(seq.K, [[585, 0, 320], [0, 585, 240], [0, 0, 1]])
    assert seq.frames[0].image_path.endswith("frame-000000.color.jpg")
    # 3DMatch keeps camera-intrinsics.txt in the scene folder (integer pixel centres).
    np.savetxt(os.path.join(os.path.dirname(seq_dir), "camera-intrinsics.txt"),
               [[500, 0, 319.5], [0, 501, 239.5], [0, 0, 1]])
    seq = sevenscenes.read_sequence(str(tmp_path), "office/seq-02")
    np.testing.assert_allclose(seq.K, [[500, 0, 320], [0, 501, 240], [0, 0, 1]])


def test_7scenes_depth_registered_to_a_calibrated_colour_camera(tmp_path):
    """Colour from a camera 3 cm beside the depth camera with another K: the registered depth
    matches a rendering from the colour camera, and frames carry the colour camera's poses."""
    K_depth = geometry.demon_intrinsics(*SIZE).numpy()
    K_colour = np.array([[60.0, 0, 47.0], [0, 61.0, 35.5], [0, 0, 1]])
    centre = np.array([0.03, -0.005, 0.0])  # colour centre in the depth camera's frame
    R, t = synthetic.orbit_trajectory(3, step=0.03)
    t_colour = t - centre
    _, depths = synthetic.render_video(K_depth, R, t, SIZE)
    colour, colour_depths = synthetic.render_video(K_colour, R, t_colour, SIZE)
    sevenscenes.write_sequence(str(tmp_path), "kitchen/seq-01", colour, depths, R, t, K=K_depth)
    seq = sevenscenes.read_sequence(str(tmp_path), "kitchen/seq-01", color_intrinsics="60,61,46.5,35",
                                    color_offset="0.03,-0.005,0")
    np.testing.assert_allclose(seq.K, K_colour)
    np.testing.assert_allclose(seq.frames[1].t, t_colour[1], atol=1e-6)
    image, depth = seq.load(seq.frames[1])
    assert np.array_equal(image, colour[1])
    measured = depth > 0
    assert measured.mean() > 0.4  # the colour camera sees wider than the depth camera
    close = np.abs(depth[measured] - colour_depths[1][measured]) < 0.02
    assert close.mean() > 0.9
    unregistered = sevenscenes.read_sequence(str(tmp_path), "kitchen/seq-01").load(seq.frames[1])[1]
    both = measured & (unregistered > 0)
    assert np.mean(np.abs(unregistered[both] - colour_depths[1][both]) < 0.02) < close.mean() - 0.05
    with pytest.raises(sevenscenes.InputError, match="--color-intrinsics"):
        sevenscenes.read_sequence(str(tmp_path), "kitchen/seq-01", color_intrinsics="60,61")


def test_scannet_colour_resampled_into_the_depth_camera_and_lost_tracking(tmp_path):
    depth_size, color_size = (64, 48), (130, 97)  # ScanNet's 640 x 480 and 1296 x 968, shrunk
    K_depth = np.array([[57.7, 0, 32.0], [0, 57.7, 24.0], [0, 0, 1]])
    K_color = np.array([[117.0, 0, 65.3], [0, 117.0, 48.6], [0, 0, 1]])
    R, t = synthetic.orbit_trajectory(6, step=0.04)
    colour, _ = synthetic.render_video(K_color, R, t, color_size)
    expected, depths = synthetic.render_video(K_depth, R, t, depth_size)
    scannet.write_sequence(str(tmp_path), "scene0000_00", colour, depths, R, t, K_depth, K_color,
                           color_size, lost=(2,))
    assert scannet.list_sequences(str(tmp_path)) == ["scene0000_00"]
    seq = scannet.read_sequence(str(tmp_path), "scene0000_00")
    np.testing.assert_allclose(seq.K, K_depth)
    assert seq.size == depth_size and seq.usable == [0, 1, 3, 4, 5]
    assert seq.frames[2].problem[0] == "lost tracking"
    image, depth = seq.load(seq.frames[4])
    assert image.shape == (48, 64, 3)
    np.testing.assert_allclose(depth, depths[4], atol=5.1e-4)
    # The resampled colour matches a rendering made with the depth camera's K directly.
    inner = (slice(3, -3), slice(3, -3))
    assert np.abs(image[inner].astype(int) - expected[4][inner]).mean() < 6
    shifted = np.roll(expected[4], 2, axis=1)
    assert np.abs(image[inner].astype(int) - shifted[inner]).mean() > \
        1.5 * np.abs(image[inner].astype(int) - expected[4][inner]).mean()
    counters = SequenceFilter(seq, settings_for("paper", stride=1)).run().counters
    assert counters["frames skipped: lost tracking"] == 1


def test_scannet_missing_intrinsics_names_the_file(tmp_path):
    os.makedirs(tmp_path / "scene0001_00" / "color")
    os.makedirs(tmp_path / "scene0001_00" / "pose")
    (tmp_path / "scene0001_00" / "color" / "0.jpg").write_bytes(b"")
    with pytest.raises(scannet.SequenceError, match="intrinsic_color.txt") as error:
        scannet.read_sequence(str(tmp_path), "scene0001_00")
    assert error.value.reason == "no intrinsics"


def test_reader_poses_agree_with_the_depth(tmp_path):
    """Independent of the filters: frame 0's depth reprojected with the read poses lands on the
    same surface as frame 3's depth, for both layouts."""
    K, R, t, images, depths = _video(count=4)
    sevenscenes.write_sequence(str(tmp_path), "a/seq-01", images, depths, R, t, K=K)
    seq = sevenscenes.read_sequence(str(tmp_path), "a/seq-01")
    (_, d0), (_, d3) = seq.load(seq.frames[0]), seq.load(seq.frames[3])
    f0, f3 = seq.frames[0], seq.frames[3]
    points = gnp.backproject(d0.astype(np.float64), seq.K).reshape(-1, 3)
    world = (points - f0.t) @ f0.R  # R^T (X - t)
    cam3 = world @ f3.R.T + f3.t
    pixels = cam3 @ seq.K.T
    x, y = pixels[:, 0] / pixels[:, 2], pixels[:, 1] / pixels[:, 2]
    inside = (x >= 0) & (x < SIZE[0]) & (y >= 0) & (y < SIZE[1]) & (cam3[:, 2] > 0)
    assert inside.mean() > 0.5
    measured = d3[y[inside].astype(int), x[inside].astype(int)]
    ratio = cam3[inside, 2] / measured
    assert np.mean(np.abs(ratio - 1) < 0.02) > 0.9


@pytest.mark.parametrize("layout", ["7scenes", "scannet"])
def test_filter_commands_write_verified_pairs(layout, tmp_path, capsys):
    from demon_data import cli
    from demon_data.shards.reader import iter_pair_samples

    K, R, t, images, depths = _video(count=24, size=(128, 96), step=0.02)
    root = tmp_path / "root"
    if layout == "7scenes":
        sevenscenes.write_sequence(str(root), "heads/seq-01", images, depths, R, t, K=K)
    else:
        scannet.write_sequence(str(root), "scene0002_00", images, depths, R, t, K, K, (128, 96), lost=(5,))
    out = tmp_path / "out"
    assert cli.main([f"filter-{layout}", "--root", str(root), "--out", str(out), "--workers", "0", "--quiet",
                     "--size", "64x48", "--stride", "4"]) == 0
    table = capsys.readouterr().out
    assert (layout == "scannet") == ("frames skipped: lost tracking" in table)
    samples = list(iter_pair_samples(str(out)))
    assert samples and all(s.source == layout for s in samples)
    assert cli.main(["verify", str(out), "--quiet"]) == 0
