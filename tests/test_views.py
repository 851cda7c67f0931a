"""Sample format 2: N views at their own sizes, read as views and as pairs, old shards unchanged."""

import dataclasses

import numpy as np
import pytest

from demon_data.codecs import decode_json
from demon_data.errors import InputError
from demon_data.geometry import np as gn
from demon_data.inspection.validate import sample_problems
from demon_data.sample import Sample, View, pose_matrix
from demon_data.shards.reader import decode_member, iter_pair_samples, iter_samples
from demon_data.shards.writer import write_shard
from pair_samples import pair_sample


def _pose(rng):
    rotation = gn.angle_axis_to_matrix(rng.normal(size=3) * 0.2)
    return rotation, rng.normal(size=3)


def _view(rng, frame, size=(16, 12), depth=True, f=14.0):
    width, height = size
    r, t = _pose(rng)
    return View(image=rng.integers(0, 256, (height, width, 3), dtype=np.uint8),
                K=np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]]), frame=frame, R=r, t=t,
                depth=rng.uniform(0.5, 9, (height, width)).astype(np.float32) if depth else None,
                scores={"visible": 0.75})


def _three_views(rng, sizes=((16, 12), (20, 16), (16, 12)), keyview=2):
    views = [_view(rng, f"f.{i}", size, depth=i in (keyview, 3)) for i, size in enumerate(sizes, 1)]
    views[keyview - 1].normals = rng.normal(size=(*views[keyview - 1].image.shape[:2], 3)).astype(np.float32)
    views[keyview - 1].scores = {}
    return Sample(views=views, source="synth", scene="s/1", keyview=keyview, scores={"sky": 0.1},
                  generator={"seed": 3})


def _decoded(record):
    return {name: value if name.startswith("__") else decode_member(name, value) for name, value in record.items()}


def _pair(rng):
    r1, t1 = _pose(rng)
    r2, t2 = _pose(rng)
    r12, t12 = gn.relative_motion(r1, t1, r2, t2)
    return pair_sample(image1=rng.integers(0, 256, (12, 16, 3), dtype=np.uint8),
                       image2=rng.integers(0, 256, (12, 16, 3), dtype=np.uint8),
                       depth1=rng.uniform(1, 5, (12, 16)).astype(np.float32),
                       K=np.array([[14.0, 0, 8], [0, 14.0, 6], [0, 0, 1]]), R=r12, t=t12, source="tum", scene="a",
                       frames=("1.5", "2.5"), pose1=pose_matrix(r1, t1), pose2=pose_matrix(r2, t2),
                       depth2=rng.uniform(1, 5, (12, 16)).astype(np.float32), scores={"baseline": 0.2})


@pytest.mark.parametrize("codec", ["png", "webp"])
def test_three_views_at_their_own_sizes_round_trip_bit_exactly(codec):
    sample = _three_views(np.random.default_rng(0))
    record = sample.encode(codec)
    assert record["__key__"] == "synth-s_1-f_1-f_2-f_3" == sample.key
    assert sorted(name for name in record if not name.startswith("__")) == sorted(
        [f"image{i}.{codec}" for i in (1, 2, 3)] + ["depth2.exr", "depth3.exr", "normals2.exr", "meta.json"])
    meta = decode_json(record["meta.json"])
    assert meta["format"] == 2 and meta["keyview"] == 2 and [v["size"] for v in meta["views"]] == [[16, 12], [20, 16], [16, 12]]
    assert "K" not in meta and "scores" not in meta["views"][1] and meta["views"][0]["scores"] == {"visible": 0.75}
    assert sample_problems(_decoded(record)) == []
    back = Sample.from_decoded(_decoded(record))
    assert back.keyview == 2 and back.frames == ("f.1", "f.2", "f.3") and back.generator == {"seed": 3}
    for original, decoded in zip(sample.views, back.views, strict=True):
        for name in ("image", "K", "R", "t", "depth", "normals"):
            a, b = getattr(original, name), getattr(decoded, name)
            assert (a is None and b is None) or (np.array_equal(a, b) and a.dtype == b.dtype), name


def test_an_n_view_sample_reads_as_the_key_view_with_each_source():
    rng = np.random.default_rng(1)
    sample = _three_views(rng, sizes=((16, 12),) * 3)
    for view in sample.views:
        view.K = sample.views[0].K
    pairs = sample.pairs()
    assert [p.frames for p in pairs] == [("f.2", "f.1"), ("f.2", "f.3")]
    assert [p.key for p in pairs] == ["synth-s_1-f_2-f_1", "synth-s_1-f_2-f_3"]
    key = sample.key_view
    for pair, number in zip(pairs, (1, 3)):
        source = sample.views[number - 1]
        r12, t12 = gn.relative_motion(key.R, key.t, source.R, source.t)
        motion = pair.motion()
        assert np.allclose(motion.R, r12, atol=1e-12) and np.allclose(motion.t, t12, atol=1e-12)
        # the motion maps key-camera points to source-camera points
        point = rng.normal(size=3)
        assert np.allclose(motion.R @ (key.R @ point + key.t) + motion.t, source.R @ point + source.t)
        assert pair.views[0].image is key.image and pair.views[1].image is source.image
        assert pair.views[0].depth is key.depth
        assert pair.scores == {"sky": 0.1, "visible": 0.75}
    assert pairs[0].views[1].depth is None and pairs[1].views[1].depth is sample.views[2].depth


def test_views_of_another_size_or_k_are_no_pair():
    sample = _three_views(np.random.default_rng(2))
    with pytest.raises(ValueError, match="views 2 and 1 differ in size or K"):
        sample.pairs()


def test_a_format_1_sample_reads_as_two_views_and_back_as_itself():
    pair = _pair(np.random.default_rng(3))
    record = _decoded(pair.encode())
    views = Sample.from_decoded(record)
    assert views.keyview == 1 and views.frames == ("1.5", "2.5") and views.key == pair.key
    assert np.array_equal(views.views[1].R, pair.views[1].pose[:, :3])
    assert np.array_equal(views.views[0].t, pair.views[0].pose[:, 3])
    assert views.views[1].depth is not None and views.views[1].scores == {"baseline": 0.2}
    again = views.pairs()[0]
    assert again.key == pair.key and again.scores == pair.scores
    assert np.allclose(again.motion().R, pair.motion().R, atol=1e-12)
    assert np.allclose(again.motion().t, pair.motion().t, atol=1e-12)


def test_a_format_1_pair_without_poses_puts_view_1_at_the_origin():
    pair = _pair(np.random.default_rng(4))
    pair = dataclasses.replace(pair, world_poses=False)
    views = Sample.from_decoded(_decoded(pair.encode()))
    assert np.array_equal(views.views[0].R, np.eye(3)) and np.array_equal(views.views[0].t, np.zeros(3))
    assert np.array_equal(views.views[1].R, pair.motion().R)
    assert np.array_equal(views.views[1].t, pair.motion().t)


def test_two_views_in_format_2_keep_every_format_1_field():
    pair = _pair(np.random.default_rng(5))
    record = _decoded(pair.encode(format=2))
    meta = record["meta.json"]
    assert meta["format"] == 2 and len(meta["views"]) == 2
    format_1 = {key: value for key, value in meta.items() if key not in ("views", "keyview")}
    as_pair = Sample.from_decoded({**record, "meta.json": format_1})  # what a format-1 reader does
    assert as_pair.key == pair.key and as_pair.frames == pair.frames
    assert np.allclose(as_pair.motion().R, pair.motion().R, atol=1e-12)
    assert np.allclose(as_pair.motion().t, pair.motion().t, atol=1e-12)
    assert np.array_equal(as_pair.views[1].pose, pair.views[1].pose)
    assert np.array_equal(as_pair.views[1].depth, pair.views[1].depth)
    assert sample_problems(record) == []


def test_reading_a_mixed_shard_as_views_and_as_pairs(tmp_path):
    rng = np.random.default_rng(6)
    pair = _pair(rng)
    sample = _three_views(rng, sizes=((16, 12),) * 3, keyview=1)
    for view in sample.views:
        view.K = sample.views[0].K
    shard = tmp_path / "x-train-000000.tar"
    write_shard(shard, [pair.encode(), sample.encode()])
    assert [len(s.views) for s in iter_samples(str(shard))] == [2, 3]
    assert [p.key for p in iter_pair_samples(str(shard))] == [pair.key, "synth-s_1-f_1-f_2", "synth-s_1-f_1-f_3"]
    with pytest.raises(ValueError, match="3-view sample is not a pair"):
        Sample.from_decoded(_decoded(sample.encode())).encode(format=1)


def test_pairs_of_unequal_views_name_the_shard_and_key(tmp_path):
    shard = tmp_path / "x-train-000000.tar"
    write_shard(shard, [_three_views(np.random.default_rng(7)).encode()])
    with pytest.raises(InputError, match=r"x-train-000000.tar \[synth-s_1-f_1-f_2-f_3\]: views 2 and 1 differ"):
        list(iter_pair_samples(str(shard)))


def test_validation_names_what_is_wrong_with_each_view():
    rng = np.random.default_rng(8)
    record = _decoded(_three_views(rng).encode())
    meta = record["meta.json"]
    meta["views"][0]["size"] = [12, 16]
    meta["views"][2]["R"] = (2 * np.eye(3)).tolist()
    meta["views"][1]["K"][2] = [0, 1, 1]
    record["image4.png"] = record["image1.png"]
    record["depth3.exr"] = record["depth3.exr"][:5]
    problems = sample_problems(record)
    assert "image1 is 16x12, view 1's size says [12, 16]" in problems
    assert "view 3 R is not a rotation (not orthonormal with det +1)" in problems
    assert "view 2 K must have positive focal lengths and last row 0 0 1" in problems
    assert "members of views beyond the 3 listed: [4]" in problems
    assert "depth3 has shape (5, 16), image3 has (12, 16)" in problems
    del record["depth2.exr"]
    assert "missing depth2.exr of the key view" in sample_problems(record)
    meta["keyview"] = 4
    assert sample_problems(record) == ["keyview 4 is not a view number 1..3 (1 for 2 views)"]


def test_an_unknown_motion_has_no_pose_in_any_view():
    rng = np.random.default_rng(9)
    sample = _three_views(rng)
    with pytest.raises(ValueError, match="pose exactly when motion_known"):
        Sample(views=sample.views, source="x", scene="y", keyview=2, motion_known=False)
    record = _decoded(sample.encode())
    record["meta.json"]["motion_known"] = False
    assert "motion_known is false but view 1 R or view 1 t is not null" in sample_problems(record)


def _same_camera(sample):
    for view in sample.views:
        view.K = sample.views[0].K
    return sample


@pytest.mark.slow
def test_verify_stats_preview_and_export_h5_read_n_view_shards(tmp_path, capsys):
    import json

    import h5py
    from PIL import Image

    from conftest import run_cli

    rng = np.random.default_rng(10)
    samples = [_same_camera(_three_views(rng, sizes=((16, 12),) * 3, keyview=k)) for k in (1, 3)]
    samples[1].scene = "s/2"
    shard = tmp_path / "x-train-000000.tar"
    write_shard(shard, [s.encode("webp") for s in samples] + [_pair(rng).encode()])
    assert run_cli("verify", shard, "--quiet") == 0
    assert "OK: 3 samples in 1 shard, 0 problems" in capsys.readouterr().out
    assert run_cli("stats", shard, "--out", tmp_path / "stats.json", "--quiet") == 0
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["samples"] == 3 and stats["pairs"] == 5 and sorted(stats["per_source_view"]) == ["1", "2", "3"]
    view2 = [samples[0].pair(2), samples[1].pair(2), list(iter_pair_samples(str(shard)))[-1]]
    expected = np.mean([np.degrees(gn.rotation_angle(p.motion().R)) for p in view2])
    assert stats["per_source_view"]["2"]["rotation_deg"]["mean"] == pytest.approx(expected)
    assert stats["per_source_view"]["2"]["rotation_deg"]["count"] == 3
    assert "per source view" in capsys.readouterr().out
    assert run_cli("preview", shard, "--out", tmp_path / "sheet.png", "--n", 2) == 0
    assert Image.open(tmp_path / "sheet.png").size[1] == 4 * 12 + 3 * 4  # 2 samples, 2 source views each
    assert run_cli("export-h5", shard, "--out", tmp_path / "x.h5", "--quiet") == 0
    with h5py.File(tmp_path / "x.h5") as h5:
        assert sorted(h5) == sorted(p.key for p in iter_pair_samples(str(shard)))


def test_verify_names_the_bad_view_of_an_n_view_sample(tmp_path, capsys):
    from conftest import run_cli

    sample = _three_views(np.random.default_rng(11))
    sample.views[2].depth = sample.views[2].depth[:4]
    shard = tmp_path / "x-train-000000.tar"
    write_shard(shard, [sample.encode()])
    assert run_cli("verify", shard, "--quiet") == 1
    assert f"[{sample.key}]: depth3 has shape (4, 16), image3 has (12, 16)" in capsys.readouterr().err
