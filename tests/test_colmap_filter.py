"""COLMAP models and ``filter-colmap`` on a tiny reconstruction written by the test.

The scene is a textured plane; images and depth maps are ray-cast here with plain numpy
(independent of the project's geometry), the model is written in COLMAP's binary and text
formats, and depth maps as ``width&height&channels&`` plus column-major float32.
"""

from __future__ import annotations

import json
import os
import struct

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

from demon_data.cli import main
from demon_data.errors import InputError
from demon_data.shards.reader import iter_pair_samples
from demon_data.sources import colmap

W, H = 64, 48
K = np.array([[60.0, 0.0, 32.0], [0.0, 60.0, 24.0], [0.0, 0.0, 1.0]])
PLANE_Z = 6.0


def texture(X, Y):
    r = 0.5 + 0.25 * np.sin(2.1 * X) + 0.2 * np.cos(1.7 * Y + 0.5 * np.sin(3 * X))
    g = 0.5 + 0.3 * np.cos(1.3 * X - 0.9 * Y)
    b = 0.5 + 0.3 * np.sin(0.8 * X + 1.9 * Y)
    return np.clip(np.stack([r, g, b], -1), 0, 1)


def cameras():
    """World-to-camera (R, t): five cameras along x, one looking away from the plane."""
    poses = []
    for k in range(5):
        R = Rotation.from_euler("xy", [0.5 * k, -1.0 * k], degrees=True).as_matrix()
        centre = np.array([0.4 * k, 0.05 * k, 0.0])
        poses.append((R, -R @ centre))
    R = Rotation.from_euler("y", 180, degrees=True).as_matrix()
    poses.append((R, -R @ np.array([0.8, 0.0, 0.0])))
    return poses


def render(R, t, rng):
    """Image and camera-z depth (40 % of pixels dropped, as sparse MVS depth) of the plane."""
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    world_rays = rays @ R  # R^T applied to each ray
    centre = -R.T @ t
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (PLANE_Z - centre[2]) / world_rays[..., 2]
    hit = np.isfinite(lam) & (lam > 0)
    points = centre + np.where(hit, lam, 0)[..., None] * world_rays
    image = np.where(hit[..., None], texture(points[..., 0], points[..., 1]), 0.0)
    depth = np.where(hit, lam, 0.0).astype(np.float32)  # ray z = 1, so lambda is camera z
    depth[rng.random((H, W)) < 0.4] = 0.0
    return (image * 255).round().astype(np.uint8), depth


def quaternion(R):
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def write_depth_map(path, depth):
    with open(path, "wb") as f:
        f.write(f"{depth.shape[1]}&{depth.shape[0]}&1&".encode())
        f.write(depth.T.reshape(-1, order="F").astype("<f4").tobytes())


def observations(points, R, t):
    cam = points @ R.T + t
    pix = cam @ K.T
    xy = pix[:, :2] / pix[:, 2:]
    ok = (cam[:, 2] > 0) & (xy[:, 0] >= 0) & (xy[:, 0] < W) & (xy[:, 1] >= 0) & (xy[:, 1] < H)
    return [(float(xy[i, 0]), float(xy[i, 1]), i + 1) for i in np.flatnonzero(ok)]


def write_model_binary(folder, images, points, camera_model=1, params=None):
    params = [K[0, 0], K[1, 1], K[0, 2], K[1, 2]] if params is None else params
    with open(os.path.join(folder, "cameras.bin"), "wb") as f:
        f.write(struct.pack("<Q", 1) + struct.pack("<iiQQ", 1, camera_model, W, H))
        f.write(struct.pack(f"<{len(params)}d", *params))
    with open(os.path.join(folder, "images.bin"), "wb") as f:
        f.write(struct.pack("<Q", len(images)))
        for image_id, name, R, t, obs in images:
            f.write(struct.pack("<i4d3di", image_id, *quaternion(R), *t, 1) + name.encode() + b"\x00")
            f.write(struct.pack("<Q", len(obs)))
            for x, y, pid in obs:
                f.write(struct.pack("<ddq", x, y, pid))
    with open(os.path.join(folder, "points3D.bin"), "wb") as f:
        f.write(struct.pack("<Q", len(points)))
        for pid, xyz, track in points:
            f.write(struct.pack("<Q3d3Bd", pid, *xyz, 128, 128, 128, 0.5) + struct.pack("<Q", len(track)))
            for image_id, index in track:
                f.write(struct.pack("<ii", image_id, index))


def write_model_text(folder, images, points):
    with open(os.path.join(folder, "cameras.txt"), "w") as f:
        f.write("# Camera list with one line of data per camera:\n")
        f.write(f"1 PINHOLE {W} {H} {K[0, 0]!r} {K[1, 1]!r} {K[0, 2]!r} {K[1, 2]!r}\n")
    with open(os.path.join(folder, "images.txt"), "w") as f:
        f.write("# Image list with two lines of data per image:\n")
        for image_id, name, R, t, obs in images:
            q = quaternion(R)
            f.write(" ".join(repr(float(v)) for v in (*q, *t)).join([f"{image_id} ", f" 1 {name}\n"]))
            f.write(" ".join(f"{x!r} {y!r} {pid}" for x, y, pid in obs) + "\n")
    with open(os.path.join(folder, "points3D.txt"), "w") as f:
        f.write("# 3D point list with one line of data per point:\n")
        for pid, xyz, track in points:
            f.write(f"{pid} {xyz[0]!r} {xyz[1]!r} {xyz[2]!r} 128 128 128 0.5 "
                    + " ".join(f"{i} {j}" for i, j in track) + "\n")


def write_reconstruction(root, text=False, poses=None):
    """``root/plane-scene/dense/{images, sparse, stereo/depth_maps}`` of the cameras ``poses``
    (``IMG_0000.JPG``, ...; default :func:`cameras`) and ``IMG_extra.JPG`` at the third camera's
    pose, without a depth map."""
    rng = np.random.default_rng(5)
    dense = root / "plane-scene" / "dense"
    for sub in ("images", "sparse", "stereo/depth_maps"):
        (dense / sub).mkdir(parents=True, exist_ok=True)
    poses = cameras() if poses is None else poses
    count, poses = len(poses), poses + [poses[2]]
    points_xyz = np.c_[rng.uniform(-1, 3, 60), rng.uniform(-1.5, 1.5, 60), np.full(60, PLANE_Z)]
    images, tracks, truth = [], {i + 1: [] for i in range(60)}, {}
    for k, (R, t) in enumerate(poses):
        name = f"IMG_{k:04d}.JPG" if k < count else "IMG_extra.JPG"
        image, depth = render(R, t, rng)
        Image.fromarray(image).save(dense / "images" / name, quality=100, subsampling=0)
        if k < count:
            write_depth_map(dense / "stereo" / "depth_maps" / f"{name}.geometric.bin", depth)
        obs = observations(points_xyz, R, t)
        for index, (_, _, pid) in enumerate(obs):
            tracks[pid].append((k + 1, index))
        images.append((k + 1, name, R, t, obs))
        truth[name] = (R, t, np.asarray(Image.open(dense / "images" / name).convert("RGB")), depth)
    points = [(pid, points_xyz[pid - 1], track) for pid, track in tracks.items()]
    (write_model_text if text else write_model_binary)(str(dense / "sparse"), images, points)
    return dense, truth, images, points


def _filter(dense, out, *extra):
    return main(["filter-colmap", "--model", str(dense / "sparse"), "--images", str(dense / "images"),
                 "--depth", str(dense / "stereo" / "depth_maps"), "--out", str(out), "--workers", "0",
                 "--quiet", *extra])


def test_binary_and_text_models_read_the_same(tmp_path):
    dense_b, truth, images, _ = write_reconstruction(tmp_path / "b")
    dense_t, _, _, _ = write_reconstruction(tmp_path / "t", text=True)
    binary, text = colmap.read_model(str(dense_b / "sparse")), colmap.read_model(str(dense_t / "sparse"))
    assert binary.cameras[1].model == text.cameras[1].model == "PINHOLE"
    np.testing.assert_array_equal(binary.cameras[1].K("x"), K)
    for image_id, name, R, t, obs in images:
        for model in (binary, text):
            entry = model.images[image_id]
            assert entry.name == name
            R_read, t_read = colmap.image_pose(entry)
            np.testing.assert_allclose(R_read, R, atol=1e-12)
            np.testing.assert_allclose(t_read, t, atol=1e-12)
            assert entry.point3D_ids.tolist() == [pid for _, _, pid in obs]
    assert binary.points.keys() == text.points.keys()
    depth = colmap.read_depth_map(str(dense_b / "stereo" / "depth_maps" / "IMG_0001.JPG.geometric.bin"))
    np.testing.assert_array_equal(depth, truth["IMG_0001.JPG"][3])
    assert colmap.median_point_depth(binary) == pytest.approx(PLANE_Z, rel=0.05)


@pytest.mark.parametrize("text", [False, True])
def test_filter_keeps_overlapping_pairs_with_exact_ground_truth(tmp_path, text):
    dense, truth, _, _ = write_reconstruction(tmp_path, text=text)
    out = tmp_path / "out"
    assert _filter(dense, out, "--size", "native", "--max-partners", "10") == 0
    assert main(["verify", str(out), "--quiet"]) == 0
    samples = list(iter_pair_samples(str(out)))
    pairs = sorted(s.frames for s in samples)
    expected = sorted((f"IMG_{i:04d}.JPG", f"IMG_{j:04d}.JPG") for i in range(5) for j in range(i + 1, 5))
    assert pairs == expected
    for s in samples:
        R1, t1, image1, depth1 = truth[s.frames[0]]
        R2, t2, _, _ = truth[s.frames[1]]
        R12 = R2 @ R1.T
        np.testing.assert_allclose(s.motion().R, R12, atol=1e-9)
        np.testing.assert_allclose(s.motion().t, t2 - R12 @ t1, atol=1e-9)
        np.testing.assert_array_equal(s.views[0].depth, depth1)
        assert s.views[1].depth is None  # stored only where a filter checked it (not in the paper preset)
        np.testing.assert_array_equal(s.views[0].image, image1)
        np.testing.assert_array_equal(s.views[0].K, K)
        assert s.metric_scale is False and s.motion_known and s.scene == "plane-scene"
        assert s.scores["visibility"] >= 0.5 and s.scores["baseline"] >= 0.02 * PLANE_Z * 0.9
    counters = json.loads((out / "manifest.json").read_text())["counters"]
    assert counters["frames skipped: depth missing"] == 1
    assert counters["pairs kept"] == 10 and counters["samples"] == 10
    assert sum(v for k, v in counters.items() if k.startswith("rejected: ")) > 0


def test_resampled_pairs_use_demon_intrinsics(tmp_path):
    from demon_data.geometry import np as gnp

    dense, _, _, _ = write_reconstruction(tmp_path)
    out = tmp_path / "out"
    assert _filter(dense, out, "--size", "32x24", "--max-partners", "2", "--split", "test") == 0
    samples = list(iter_pair_samples(str(out)))
    assert samples and all(s.views[0].image.shape == (24, 32, 3) for s in samples)
    np.testing.assert_allclose(samples[0].views[0].K, gnp.demon_intrinsics(32, 24))
    assert samples[0].generator["size"] == [32, 24]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["shards"][0]["file"].startswith("mvs-test-")


def test_distorted_cameras_and_broken_files_are_input_errors(tmp_path, capsys):
    dense, _, images, points = write_reconstruction(tmp_path)
    # A fisheye model: not one this reader undistorts.
    write_model_binary(str(dense / "sparse"), images, points, camera_model=5, params=[60, 60, 32, 24, 0.1, 0, 0, 0])
    assert _filter(dense, tmp_path / "o") == 2
    assert "image_undistorter" in capsys.readouterr().err
    path = dense / "sparse" / "images.bin"
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(InputError, match="images.bin: truncated"):
        colmap.read_model(str(dense / "sparse"))
    bad = dense / "stereo" / "depth_maps" / "IMG_0000.JPG.geometric.bin"
    bad.write_bytes(b"garbage")
    with pytest.raises(InputError, match="IMG_0000.JPG.geometric.bin"):
        colmap.read_depth_map(str(bad))
    assert main(["filter-colmap", "--model", str(tmp_path / "none"), "--images", ".", "--depth", ".",
                 "--out", str(tmp_path / "o")]) == 2


def test_a_reconstruction_without_usable_images_is_an_error_but_one_that_keeps_nothing_is_not(tmp_path, capsys):
    dense, _, _, _ = write_reconstruction(tmp_path)
    depth_maps = dense / "stereo" / "depth_maps"
    # Candidates all rejected by a criterion: a run that keeps nothing, and says why.
    assert _filter(dense, tmp_path / "far", "--size", "native", "--min-baseline", "100") == 0
    stdout = capsys.readouterr().out
    assert "rejected: baseline" in stdout
    assert json.loads((tmp_path / "far" / "manifest.json").read_text())["counters"]["pairs kept"] == 0
    # No image has a depth map: one error line naming the model, the reason and the first image.
    for path in depth_maps.iterdir():
        path.unlink()
    status = _filter(dense, tmp_path / "none", "--size", "native")
    stdout, stderr = capsys.readouterr()
    lines = stderr.strip().splitlines()
    assert status == 2 and len(lines) == 1, stderr
    assert lines[0] == (f"demon-data: error: {dense / 'sparse'}: nothing usable (all 7 frames skipped); most common: "
                        f"7 frames: depth missing (first: {depth_maps / 'IMG_0000.JPG.geometric.bin'}: depth map missing)")
    assert "skipped 7 frames: depth missing" in stdout  # the summary still comes first


# -- --views N: source views by the MVS view-selection score ----------------------------------

def _mvs_score(points, centre_a, centre_b):
    """MVSNet's score written out here: per point the angle from atan2(|a x b|, a . b)."""
    a, b = centre_a - points, centre_b - points
    theta = np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), (a * b).sum(-1)))
    return sum(np.exp(-(th - 5.0) ** 2 / (2 * (1.0 if th <= 5.0 else 10.0) ** 2)) for th in theta)


def test_view_selection_score_is_the_piecewise_gaussian_of_triangulation_angles():
    from demon_data.pairs.view_selection import angle_weight, ranked_sources, view_scores

    assert angle_weight(np.array([5.0]))[0] == 1.0
    np.testing.assert_allclose(angle_weight(np.array([4.0, 15.0, 25.0])), np.exp([-0.5, -0.5, -2.0]))
    rng = np.random.default_rng(0)
    points = {pid: xyz for pid, xyz in enumerate(rng.uniform(-1, 1, (30, 3)) + [0, 0, 6], 1)}
    centres = np.array([[0.0, 0, 0], [0.3, 0, 0], [1.2, 0, 0], [0.0, 0.05, 0]])
    observed = [np.arange(1, 31), np.arange(1, 21), np.arange(11, 31), np.array([31, -1])]  # 31: not a point
    score, shared = view_scores(centres, observed, points)
    np.testing.assert_allclose(score[0, 1], _mvs_score(np.array([points[p] for p in range(1, 21)]), *centres[:2]))
    np.testing.assert_allclose(score, score.T)
    assert shared[0, 1] == 20 and shared[1, 2] == 10 and shared[0, 3] == 0
    assert ranked_sources(score, shared, 0) == sorted([1, 2], key=lambda j: -score[0, j])
    assert 3 not in ranked_sources(score, shared, 0)  # shares no point


def test_views_are_the_best_scoring_partners_that_pass_every_criterion(tmp_path, capsys):
    from demon_data.shards.reader import iter_samples

    dense, truth, images, points = write_reconstruction(tmp_path)
    out = tmp_path / "views"
    assert _filter(dense, out, "--size", "native", "--views", "3", "--depth-all") == 0
    assert "source views written" in capsys.readouterr().out
    assert main(["verify", str(out), "--quiet"]) == 0
    xyz = {pid: p for pid, p, _ in points}
    seen = {name: {pid for _, _, pid in obs} for _, name, _, _, obs in images}
    centres = {name: -R.T @ t for _, name, R, t, _ in images}
    plane = [f"IMG_{i:04d}.JPG" for i in range(5)]  # the cameras that see the plane and have depth
    samples = list(iter_samples(str(out)))
    assert sorted(s.frames[0] for s in samples) == plane
    for sample in samples:
        key = sample.frames[0]
        expected = sorted((n for n in plane if n != key),
                          key=lambda n: -_mvs_score(np.array([xyz[p] for p in sorted(seen[key] & seen[n])]),
                                                    centres[key], centres[n]))[:2]
        assert list(sample.frames[1:]) == expected  # best score first
        for view in sample.views:
            R, t, image, depth = truth[view.frame]
            np.testing.assert_array_equal(view.depth, depth)  # --depth-all: every view's depth map
            np.testing.assert_allclose(view.R, R, atol=1e-9)
            np.testing.assert_allclose(view.t, t, atol=1e-9)
            np.testing.assert_array_equal(view.image, image)
            np.testing.assert_array_equal(view.K, K)
        for view in sample.views[1:]:
            assert view.scores["shared_points"] == len(seen[key] & seen[view.frame])
            assert view.scores["visibility"] >= 0.5
        assert sample.views[1].scores["view_score"] >= sample.views[2].scores["view_score"]
    counters = json.loads((out / "manifest.json").read_text())["counters"]
    # The camera looking away shares no point with the 5 others: 5 candidates of its own, 1 of each of theirs.
    assert counters["rejected: shared points"] == 5 + 5
    assert counters["source views written"] == 2 * len(samples)
    assert _filter(dense, tmp_path / "x", "--views", "3", "--max-partners", "4") == 2


def _distort(image, depth, camera_matrix, coefficients):
    """What a camera with OpenCV ``coefficients`` records of the pinhole ``image``/``depth``:
    each distorted pixel samples the pinhole image where cv2.undistortPoints sends it."""
    import cv2

    K_cv = camera_matrix - np.array([[0, 0, 0.5], [0, 0, 0.5], [0, 0, 0]])
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    pixels = np.stack([u, v], -1).reshape(-1, 1, 2)
    ideal = cv2.undistortPoints(pixels, K_cv, np.asarray(coefficients, np.float64), P=K_cv).reshape(H, W, 2)
    maps = ideal[..., 0].astype(np.float32), ideal[..., 1].astype(np.float32)
    return (cv2.remap(image, *maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT),
            cv2.remap(depth, *maps, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT))


@pytest.mark.parametrize("model_id,params,coefficients", [
    (3, [60.0, 32.0, 24.0, -0.3, 0.05], [-0.3, 0.05, 0, 0]),  # RADIAL
    (4, [60.0, 60.0, 32.0, 24.0, -0.25, 0.03, 0.004, -0.003], [-0.25, 0.03, 0.004, -0.003]),  # OPENCV
])
def test_distorted_cameras_are_undistorted_to_their_pinhole_k(tmp_path, model_id, params, coefficients):
    dense, truth, images, points = write_reconstruction(tmp_path)
    for name, (_, _, image, depth) in truth.items():
        distorted, distorted_depth = _distort(image, depth, K, coefficients)
        Image.fromarray(distorted).save(dense / "images" / name, quality=100, subsampling=0)
        if (dense / "stereo" / "depth_maps" / f"{name}.geometric.bin").exists():
            write_depth_map(dense / "stereo" / "depth_maps" / f"{name}.geometric.bin", distorted_depth)
    write_model_binary(str(dense / "sparse"), images, points, camera_model=model_id, params=params)
    out = tmp_path / "out"
    assert _filter(dense, out, "--size", "native", "--max-partners", "10") == 0
    samples = list(iter_pair_samples(str(out)))
    assert samples
    inner = (slice(8, H - 8), slice(8, W - 8))  # away from the border the distortion leaves empty
    for sample in samples:
        np.testing.assert_array_equal(sample.views[0].K, K)
        _, _, image, depth = truth[sample.frames[0]]
        error = np.abs(sample.views[0].image[inner].astype(float) - image[inner].astype(float)).mean()
        assert error < 0.8, error  # grey levels (two bilinear resamplings; the distorted image: about 3)
        both = (sample.views[0].depth[inner] > 0) & (depth[inner] > 0)
        assert np.median(np.abs(sample.views[0].depth[inner][both] / depth[inner][both] - 1)) < 0.01
