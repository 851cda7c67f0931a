"""``export-dust3r`` read back the way DUSt3R's ScanNet++ loader reads its folder, with a reader
written here from the layout alone: ``np.load`` of ``all_metadata.npz``, ``cv2.imread`` of each
JPEG and 16-bit PNG, depth divided by 1000, K used with pixel centres at integers."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import cv2
import numpy as np
import pytest

from conftest import run_cli
from realdata import TUM_ROOT, first_frames, needs_real_tum
from warping import warp_errors
from demon_data.geometry import np as geometry
from demon_data.sample import Sample, sanitize_key
from demon_data.shards.reader import iter_samples
from demon_data.shards.writer import write_shard
from demon_data.sources import sun3d
from demon_data.synth import video as synthetic


def _synth(out, *extra):
    assert run_cli("synth", "--n", 6, "--size", "64x48", "--workers", 0, "--quiet", "--out", out, *extra) == 0
    return out


def _export(shards, root, *extra):
    return run_cli("export-dust3r", shards, "--out", root, "--quiet", *extra)


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("dust3r")
    return {"pairs": _synth(tmp / "pairs", "--depth-all"),
            "views3": _synth(tmp / "views3", "--depth-all", "--views", "3"), "tmp": tmp}


def read_layout(root):
    """Every image of an export as the loader sees it, and its pairs: ``(views, pairs)``, each
    view a dict with the scene, basename, float32 K and camera-to-world pose, RGB image and
    depth in metres."""
    with np.load(root / "all_metadata.npz") as data:
        scenes, sceneids, images = data["scenes"], data["sceneids"], data["images"]
        intrinsics = data["intrinsics"].astype(np.float32)
        trajectories = data["trajectories"].astype(np.float32)
        pairs = data["pairs"]
    views = []
    for index, basename in enumerate(images):
        folder = root / scenes[sceneids[index]]
        bgr = cv2.imread(str(folder / "images" / f"{basename}.jpg"), cv2.IMREAD_COLOR)
        depth = cv2.imread(str(folder / "depth" / f"{basename}.png"), cv2.IMREAD_UNCHANGED)
        assert depth.dtype == np.uint16
        views.append({"scene": str(scenes[sceneids[index]]), "name": str(basename), "K": intrinsics[index],
                      "pose": trajectories[index], "image": cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
                      "depth": depth.astype(np.float32) / 1000})
    return views, pairs


def _index(views, sample, view):
    scene = sanitize_key(f"{sample.source}-{sample.scene}")
    (found,) = [i for i, v in enumerate(views) if v["scene"] == scene and v["name"] == sanitize_key(view.frame)]
    return found


def _expected_pairs(samples, views):
    return [(_index(views, s, s.key_view), _index(views, s, s.views[n - 1])) for s in samples for n in s.source_numbers]


def _check_views(samples, views):
    """Each frame's K (pixel centres moved to integers), camera-to-world pose and depth."""
    for sample in samples:
        for view in sample.views:
            read = views[_index(views, sample, view)]
            K = np.array(view.K, np.float64)
            K[:2, 2] -= 0.5
            np.testing.assert_array_equal(read["K"], K.astype(np.float32))
            world_to_camera = np.vstack([np.hstack([view.R, view.t.reshape(3, 1)]), [0, 0, 0, 1]])
            np.testing.assert_allclose(read["pose"], np.linalg.inv(world_to_camera).astype(np.float32), atol=1e-6)
            storable = np.isfinite(view.depth) & (view.depth >= 0.0005) & (view.depth <= 65.535)
            assert np.all(read["depth"][~storable] == 0)
            assert np.abs(read["depth"][storable] - view.depth[storable]).max() <= 0.0005 + 1e-6
            assert np.abs(read["image"].astype(int) - view.image).mean() < 8  # JPEG at quality 95, 64 x 48


def _measured(samples):
    """Each pair's visibility as ``pair_scores`` measures it, occlusion-tested with the source view's depth."""
    return [geometry.visible_fraction(s.key_view.depth, s.key_view.K, *s.motion(n), s.views[n - 1].depth.shape,
                                      depth2=s.views[n - 1].depth) for s in samples for n in s.source_numbers]


@pytest.mark.parametrize("name", ["pairs", "views3"])
def test_export_reads_back_as_the_samples(sets, name):
    root = sets["tmp"] / f"{name}-root"
    assert _export(sets[name], root) == 0
    samples = list(iter_samples(sets[name]))
    views, pairs = read_layout(root)
    assert len(views) == sum(len(s.views) for s in samples)  # synth frames are not shared
    _check_views(samples, views)
    assert [tuple(row) for row in pairs[:, :2].astype(int)] == _expected_pairs(samples, views)
    np.testing.assert_allclose(pairs[:, 2], _measured(samples), atol=1e-12)
    assert not list(root.parent.glob(f"{root.name}.*"))


def _scored(samples):
    """The samples with a stored ``visible`` score per source view, one with view 2 as the key view."""
    scored = []
    for number, sample in enumerate(samples):
        views = [dataclasses.replace(view, scores={"visible": round(0.1 + 0.05 * number + 0.01 * i, 6)})
                 for i, view in enumerate(sample.views)]
        scored.append(dataclasses.replace(sample, views=views, keyview=2 if number == 0 else 1))
    return scored


def test_shared_frames_are_written_once_with_the_stored_scores(sets):
    samples = _scored(list(iter_samples(sets["views3"])))
    pairs_shard = sets["tmp"] / "shared-train-000000.tar"
    write_shard(pairs_shard, [pair.encode() for sample in samples for pair in sample.pairs()])
    views_shard = sets["tmp"] / "scored-train-000000.tar"
    write_shard(views_shard, [sample.encode() for sample in samples])
    for shard in (pairs_shard, views_shard):
        root = sets["tmp"] / f"{shard.stem}-root"
        assert _export(shard, root) == 0
        views, pairs = read_layout(root)
        assert len(views) == 3 * len(samples) == len(list(root.glob("*/images/*.jpg")))
        _check_views(samples, views)
        assert [tuple(row) for row in pairs[:, :2].astype(int)] == _expected_pairs(samples, views)
        stored = [s.views[n - 1].scores["visible"] for s in samples for n in s.source_numbers]
        assert pairs[:, 2].tolist() == stored


def test_covisibility_measured_replaces_the_stored_scores(sets):
    samples = _scored(list(iter_samples(sets["views3"])))
    shard = sets["tmp"] / "remeasured-train-000000.tar"
    write_shard(shard, [sample.encode() for sample in samples])
    root = sets["tmp"] / "remeasured-root"
    assert _export(shard, root, "--covisibility", "measured") == 0
    np.testing.assert_allclose(read_layout(root)[1][:, 2], _measured(samples), atol=1e-12)


def _reproject(views, first, second):
    """Where each pixel ``(u, v)`` of view ``first`` lands in view ``second`` through the
    exported depth, K and poses, as DUSt3R computes it (pixel ``u`` at ``x = u``): ``x``, ``y``
    and the point's depth ``z`` in view ``second``, each ``[H, W]``."""
    a, b = views[first], views[second]
    height, width = a["depth"].shape
    u, v = np.meshgrid(np.arange(width), np.arange(height))
    rays = np.linalg.inv(a["K"].astype(np.float64)) @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    world = a["pose"][:3, :3].astype(np.float64) @ (rays * a["depth"].ravel()) + a["pose"][:3, 3:]
    to_second = np.linalg.inv(b["pose"].astype(np.float64))
    camera = to_second[:3, :3] @ world + to_second[:3, 3:]
    pixels = b["K"].astype(np.float64) @ camera
    x, y = (pixels[:2] / pixels[2]).reshape(2, height, width)
    return x, y, camera[2].reshape(height, width)


def _colour_errors(views, first, second):
    """Mean RGB difference (of 255) of view ``first``'s pixels and view ``second``'s colour
    where they land, over the pixels whose depth there agrees with view ``second``'s; and the
    share of those pixels."""
    a, b = views[first], views[second]
    x, y, z = (array.astype(np.float32) for array in _reproject(views, first, second))
    height, width = z.shape
    seen = cv2.remap(b["depth"], x, y, cv2.INTER_NEAREST, borderValue=0)
    inside = (x >= 0) & (x <= width - 1) & (y >= 0) & (y <= height - 1)
    mask = (a["depth"] > 0) & inside & (seen > 0) & (np.abs(seen - z) < 0.01 * z)
    warped = cv2.remap(b["image"].astype(np.float32), x, y, cv2.INTER_LINEAR)
    return np.abs(warped - a["image"]).mean(-1)[mask], mask.mean()


def test_the_exported_depth_and_poses_warp_view_1_onto_view_2(sets):
    root = sets["tmp"] / "warp-root"
    assert _export(sets["views3"], root, "--jpeg-quality", "100") == 0
    views, pairs = read_layout(root)
    for first, second, _ in pairs.astype(int):
        errors, share = _colour_errors(views, first, second)
        assert share > 0.2 and np.median(errors) < 6


def test_pixels_land_where_the_samples_flow_moves_them(sets):
    """The pixel-centre shift of K, to a small fraction of a pixel (without it, a median 0.04 px off)."""
    root = sets["tmp"] / "flow-root"
    assert _export(sets["views3"], root) == 0
    views, _ = read_layout(root)
    for sample in iter_samples(sets["views3"]):
        key = sample.key_view
        for number in sample.source_numbers:
            x, y, _ = _reproject(views, _index(views, sample, key), _index(views, sample, sample.views[number - 1]))
            flow = geometry.depth_to_flow(key.depth, key.K, *sample.motion(number))
            height, width = key.depth.shape
            u, v = np.meshgrid(np.arange(width), np.arange(height))
            ours = np.stack([u + 0.5 + flow[0], v + 0.5 + flow[1]])  # our pixel centres are at +0.5
            landed = np.stack([x + 0.5, y + 0.5])
            valid = (views[_index(views, sample, key)]["depth"] > 0) & np.isfinite(flow).all(0)
            off = np.abs(landed - ours)[:, valid]
            assert np.median(off) < 0.003 and off.max() < 0.02  # depth rounded to millimetres


def _error(capsys, *argv):
    capsys.readouterr()
    assert run_cli(*argv) == 2
    return capsys.readouterr().err.strip()


def test_a_set_without_every_views_depth_names_the_option(sets, capsys):
    shards = _synth(sets["tmp"] / "key-depth-only")
    root = sets["tmp"] / "key-depth-only-root"
    message = _error(capsys, "export-dust3r", shards, "--out", root, "--quiet")
    assert "key-depth-only/synth-train-000000.tar [" in message and "--depth-all" in message
    assert len(message.splitlines()) == 1
    assert not list(root.parent.glob(f"{root.name}*"))


def _unposed_shard(sets):
    """A shard of a good pair, then a pair of unknown motion."""
    good, *_ = iter_samples(sets["pairs"])
    unposed = Sample(views=[dataclasses.replace(view, R=None, t=None) for view in good.views], source="nyu",
                     scene="x", motion_known=False)
    shard = sets["tmp"] / "unposed-train-000000.tar"
    write_shard(shard, [good.encode(), unposed.encode()])  # the first sample's files are written, then removed
    return shard


def test_unknown_motion_names_the_shard_and_nothing_is_written(sets, capsys):
    shard = _unposed_shard(sets)
    root = sets["tmp"] / "unposed-root"
    message = _error(capsys, "export-dust3r", shard, "--out", root, "--quiet")
    assert message.startswith(f"demon-data: error: {shard} [nyu-x-") and "motion_known false" in message
    assert not list(root.parent.glob(f"{root.name}*"))


def test_shards_without_samples_write_nothing(sets, capsys):
    shard = sets["tmp"] / "empty-train-000000.tar"
    write_shard(shard, [])
    root = sets["tmp"] / "empty-root"
    message = _error(capsys, "export-dust3r", shard, "--out", root, "--quiet")
    assert message == f"demon-data: error: {shard}: no samples to export"
    assert not list(root.parent.glob(f"{root.name}*"))


def test_another_folder_is_never_replaced_and_an_export_is(sets, capsys):
    root = sets["tmp"] / "occupied"
    root.mkdir()
    (root / "notes.txt").write_text("mine")
    message = _error(capsys, "export-dust3r", sets["pairs"], "--out", root, "--quiet")
    assert str(root) in message and "--out" in message and (root / "notes.txt").exists()
    again = sets["tmp"] / "again-root"
    assert _export(sets["views3"], again) == 0 and _export(sets["pairs"], again) == 0
    assert len(read_layout(again)[1]) == 6
    assert "motion_known false" in _error(capsys, "export-dust3r", _unposed_shard(sets), "--out", again, "--quiet")
    assert len(read_layout(again)[1]) == 6 and not list(again.parent.glob(f"{again.name}.*"))


def test_a_rerun_removes_what_a_killed_run_left(sets):
    ended = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    root = sets["tmp"] / "killed-root"
    leftover = root.parent / f"{root.name}.{int(ended.stdout)}-0123abcd.part"
    (leftover / "synth-000000" / "images").mkdir(parents=True)
    assert _export(sets["pairs"], root) == 0
    assert not leftover.exists() and (root / "all_metadata.npz").is_file()


@pytest.mark.slow
@needs_real_tum
def test_a_real_recordings_pairs_share_their_frames_and_warp(tmp_path):
    """TUM fr1/rpy's kept pairs: frames shared by several pairs written once, the stored
    visibility as each pair's covisibility, and view 2's colours warped onto view 1 through the
    export as through the samples themselves (``tests/warping.py``; a fast-turning recording's
    errors, up to 40 of 255, are the recording's)."""
    shards = tmp_path / "tum"
    assert run_cli("filter-rgbd", "--root", TUM_ROOT, "--out", shards, "--depth-all", "--workers", 0, "--quiet") == 0
    root = tmp_path / "tum-root"
    assert _export(shards, root) == 0
    samples = list(iter_samples(shards))
    views, pairs = read_layout(root)
    assert len(views) == len({(s.scene, view.frame) for s in samples for view in s.views}) < 2 * len(samples)
    _check_views(samples, views)
    assert [tuple(row) for row in pairs[:, :2].astype(int)] == _expected_pairs(samples, views)
    assert pairs[:, 2].tolist() == [pair.scores["visibility"] for sample in samples for pair in sample.pairs()]
    for sample, (first, second, _) in zip(samples, pairs.astype(int)):
        errors, share = _colour_errors(views, first, second)
        error_of_sample, share_of_sample = warp_errors(sample)
        assert abs(np.median(errors) - 255 * error_of_sample) < 1.5 and abs(share - share_of_sample) < 0.02


def test_sets_naming_other_frames_alike_name_the_frame(sets, capsys):
    root = sets["tmp"] / "mixed-root"
    message = _error(capsys, "export-dust3r", sets["pairs"], sets["views3"], "--out", root, "--quiet")
    assert "frame 2 of scene synth-000000 differs" in message and "separate ROOTs" in message
    assert not list(root.parent.glob(f"{root.name}*"))


def test_a_pair_without_world_poses_is_a_scene_of_its_own(sets):
    pair, *_ = iter_samples(sets["pairs"])
    motion = pair.motion()
    relative = dataclasses.replace(pair, world_poses=False, views=[
        dataclasses.replace(pair.views[0], R=np.eye(3), t=np.zeros(3)),
        dataclasses.replace(pair.views[1], R=motion.R, t=motion.t)])
    shard = sets["tmp"] / "relative-train-000000.tar"
    write_shard(shard, [relative.encode()])
    (read,) = iter_samples(shard)
    assert not read.world_poses
    root = sets["tmp"] / "relative-root"
    assert _export(shard, root) == 0
    views, pairs = read_layout(root)
    assert [view["scene"] for view in views] == [read.key, read.key]
    np.testing.assert_allclose(views[0]["pose"], np.eye(4), atol=1e-7)


@pytest.fixture(scope="module")
def scene_set(tmp_path_factory, one_torch_thread):
    """A synthetic SUN3D video of 24 frames as scenes of at most 6 views."""
    base = tmp_path_factory.mktemp("dust3r-scenes")
    K, images, depths, R, t = synthetic.video_with_faults(24, (64, 48), step=0.02, seed=0)
    sun3d.write_sequence(str(base / "sun3d"), "room/take", images, depths, K, R, t)
    assert run_cli("filter-sun3d", "--root", base / "sun3d", "--out", base / "scenes", "--size", "64x48",
                   "--scene-views", 6, "--min-visibility", 0.7, "--workers", 0, "--quiet") == 0
    return base


def _scene_rows(samples, views):
    """Per admitted pair of each scene: its two image indices and its stored covisibility."""
    rows = []
    for sample in samples:
        for i, j, scores in sample.scene_record.admitted():
            rows.append((_index(views, sample, sample.views[i]), _index(views, sample, sample.views[j]),
                         scores["covisibility"]))
    return rows


def test_scenes_export_each_view_once_and_their_admitted_pairs_by_covisibility(scene_set):
    shards, root = scene_set / "scenes", scene_set / "scenes-root"
    assert _export(shards, root) == 0
    samples = list(iter_samples(shards))
    assert len(samples) >= 2 and all(s.scene_record is not None for s in samples)
    views, pairs = read_layout(root)
    assert len(views) == sum(len(s.views) for s in samples) == len(list(root.glob("*/images/*.jpg")))
    _check_views(samples, views)
    rows = _scene_rows(samples, views)
    assert 0 < len(rows) < sum(len(s.views) * (len(s.views) - 1) for s in samples)  # the verdicts reject some
    assert [tuple(row) for row in pairs[:, :2].astype(int)] == [row[:2] for row in rows]
    assert pairs[:, 2].tolist() == [row[2] for row in rows]
    visibility = [s.scene_record.matrices["visibility"][i, j] for s in samples for i, j, _ in s.scene_record.admitted()]
    assert not np.allclose(pairs[:, 2], visibility)  # the third column is not the pair filter's visibility


def test_a_scenes_covisibility_measured_on_the_export_agrees_with_the_stored(scene_set):
    root = scene_set / "scenes-measured-root"
    assert _export(scene_set / "scenes", root, "--covisibility", "measured") == 0
    samples = list(iter_samples(scene_set / "scenes"))
    views, pairs = read_layout(root)
    rows = _scene_rows(samples, views)
    assert [tuple(row) for row in pairs[:, :2].astype(int)] == [row[:2] for row in rows]
    np.testing.assert_allclose(pairs[:, 2], [row[2] for row in rows], atol=2e-6)  # stored with 6 digits


def test_a_scenes_exported_pairs_warp(scene_set):
    root = scene_set / "scenes-warp-root"
    assert _export(scene_set / "scenes", root, "--jpeg-quality", "100") == 0
    views, pairs = read_layout(root)
    for first, second, _ in pairs.astype(int):
        errors, share = _colour_errors(views, first, second)
        assert share > 0.2 and np.median(errors) < 6


@pytest.mark.slow
@needs_real_tum
def test_the_real_recordings_scenes_export_with_their_covisibility(tmp_path):
    """TUM fr1/rpy's first 130 frames as scenes of 8 views (their 32 thinned frames in 4 scenes,
    which hold all 14 pairs the whole recording's scenes admit; 32-view scenes are
    tests/test_scene_records.py's): 32 images, one per view, and the admitted pairs with the
    stored covisibility, which the export's own measuring gives again."""
    shards = tmp_path / "tum-scenes"
    recording = first_frames(TUM_ROOT, 130, tmp_path / "first-frames")
    assert run_cli("filter-rgbd", "--root", recording, "--out", shards, "--scene-views", 8, "--workers", 0,
                   "--quiet") == 0
    samples = list(iter_samples(shards))
    root, measured = tmp_path / "tum-root", tmp_path / "tum-measured-root"
    assert _export(shards, root) == 0 and _export(shards, measured, "--covisibility", "measured") == 0
    views, pairs = read_layout(root)
    assert len(views) == sum(len(s.views) for s in samples) == 32
    rows = _scene_rows(samples, views)
    assert [tuple(row) for row in pairs[:, :2].astype(int)] == [row[:2] for row in rows]
    assert pairs[:, 2].tolist() == [row[2] for row in rows]
    np.testing.assert_allclose(read_layout(measured)[1][:, 2], pairs[:, 2], atol=2e-6)


def test_a_recordings_scenes_and_pairs_export_together_sharing_their_frames(scene_set):
    pairs = scene_set / "pairs"
    assert run_cli("filter-sun3d", "--root", scene_set / "sun3d", "--out", pairs, "--size", "64x48", "--depth-all",
                   "--workers", 0, "--quiet") == 0
    root = scene_set / "together-root"
    assert run_cli("export-dust3r", pairs, scene_set / "scenes", "--out", root, "--quiet") == 0
    samples = list(iter_samples(pairs)) + list(iter_samples(scene_set / "scenes"))
    frames = {view.frame for sample in samples for view in sample.views}
    views, rows = read_layout(root)
    assert len(views) == len(frames) < sum(len(s.views) for s in samples)  # frames of both sets written once
    assert len(rows) == sum(len(s.pairs()) for s in samples)
