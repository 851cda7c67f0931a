"""``import-h5`` and ``export-h5`` end to end on files written by the tests' own h5 writer."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from test_h5_format import make_view, ray_length, relative, write_demon_file

from demon_data.cli import main
from demon_data.jobs import h5_import as import_h5
from demon_data.shards.reader import iter_pair_samples
from pair_samples import pair_fields


@pytest.fixture
def files(tmp_path):
    rng = np.random.default_rng(11)
    views = [make_view(rng) for _ in range(3)]
    sun3d = tmp_path / "sun3d_test.h5"
    write_demon_file(str(sun3d), {
        "mit_32_d463.d463_1-0000123": (views, [0, 1, 2, 0, 1, 2], "camera_z"),
        "hotel_umd.maryland_hotel3-0000042": ([make_view(rng), make_view(rng)], [0, 1, 1, 0], "ray_length"),
    })
    nyu = tmp_path / "nyu2_test.h5"
    write_demon_file(str(nyu), {"0001": ([make_view(rng), make_view(rng)], [0, 1], "camera_z")})
    return {"sun3d": str(sun3d), "nyu": str(nyu), "views": views, "tmp": tmp_path}


def _import(paths, out, *extra):
    return main(["import-h5", *paths, "--out", str(out), "--workers", "0", "--quiet", *extra])


def test_import_writes_exact_ground_truth(files):
    out = files["tmp"] / "shards"
    assert _import([files["sun3d"], files["nyu"]], out, "--size", "native") == 0
    assert main(["verify", str(out), "--quiet"]) == 0
    samples = {s.key: s for s in iter_pair_samples(str(out))}
    assert len(samples) == 3 + 2 + 1
    s = samples["sun3d_test-mit_32_d463_d463_1-0000123-v1-v2"]
    a, b = files["views"][1], files["views"][2]
    np.testing.assert_array_equal(s.views[0].depth, a["z"].astype(np.float16).astype(np.float32))
    np.testing.assert_array_equal(s.views[1].depth, b["z"].astype(np.float16).astype(np.float32))
    np.testing.assert_array_equal(s.views[0].image, a["image"])
    np.testing.assert_array_equal(s.views[0].K, a["K"])
    R12, t12 = relative(a, b)
    np.testing.assert_allclose(s.motion().R, R12, atol=1e-12)
    np.testing.assert_allclose(s.motion().t, t12, atol=1e-12)
    assert s.scene == "mit_32_d463.d463_1-0000123" and s.frames == ("v1", "v2")
    assert s.metric_scale and s.motion_known
    nyu = samples["nyu2_test-0001-v0-v1"]
    assert not nyu.motion_known and nyu.motion().R is None and nyu.motion().t is None
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["counters"]["samples"] == 6 and manifest["counters"]["samples without motion"] == 1
    assert all(shard["file"].startswith("demon_h5-test-") for shard in manifest["shards"])


def test_ray_length_file_imports_as_camera_z(files):
    out = files["tmp"] / "ray"
    assert _import([files["sun3d"]], out, "--size", "native", "--pairs", "first") == 0
    samples = {s.key: s for s in iter_pair_samples(str(out))}
    assert len(samples) == 2
    s = samples["sun3d_test-hotel_umd_maryland_hotel3-0000042-v0-v1"]
    with h5py.File(files["sun3d"]) as h5:
        assert h5["hotel_umd.maryland_hotel3-0000042/frames/t0/v0/depth"].attrs["depth_metric"] == b"ray_length"
    finite = np.isfinite(s.views[0].depth) & (s.views[0].depth > 0)
    # Back to ray length with the test's own formula: the stored float16 values come back.
    stored = ray_length(s.views[0].depth, s.views[0].K)
    with h5py.File(files["sun3d"]) as h5:
        import lz4.block

        raw = h5["hotel_umd.maryland_hotel3-0000042/frames/t0/v0/depth"][()].tobytes()
        half = np.frombuffer(lz4.block.decompress(raw, uncompressed_size=2 * 48 * 64), np.float16).reshape(48, 64)
    np.testing.assert_allclose(stored[finite], half.astype(np.float32)[finite], rtol=1e-6)


def test_export_import_round_trip_is_lossless_apart_from_float16(files):
    first = files["tmp"] / "first"
    assert _import([files["sun3d"], files["nyu"]], first, "--size", "32x24") == 0
    exported = files["tmp"] / "export" / "ours.h5"
    assert main(["export-h5", str(first), "--out", str(exported), "--quiet"]) == 0
    assert [path.name for path in exported.parent.iterdir()] == ["ours.h5"]  # no temporary left
    with h5py.File(exported) as h5:
        group = next(iter(h5))
        assert h5[f"{group}/frames/t0"].attrs["viewpoint_pairs"].tolist() == [0, 1]
        assert h5[f"{group}/frames/t0/v0/depth"].attrs["format"] == b"lz4half"
    second = files["tmp"] / "second"
    assert _import([str(exported)], second, "--size", "32x24") == 0
    assert main(["verify", str(second), "--quiet"]) == 0
    before = {s.key: s for s in iter_pair_samples(str(first))}
    after = {s.key: s for s in iter_pair_samples(str(second))}
    assert before.keys() == after.keys() and len(before) == 6
    for key, a in before.items():
        b = after[key]
        for name in ("image1", "image2", "K"):
            np.testing.assert_array_equal(pair_fields(b)[name], pair_fields(a)[name], err_msg=f"{key} {name}")
        # Depth is stored as float16: camera-z files come back bit for bit, depth converted
        # from ray length comes back rounded to float16.
        for name in ("depth1", "depth2"):
            want = pair_fields(a)[name].astype(np.float16).astype(np.float32)
            np.testing.assert_array_equal(pair_fields(b)[name], want, err_msg=f"{key} {name}")
            if "hotel" not in key:
                np.testing.assert_array_equal(pair_fields(b)[name], pair_fields(a)[name])
        if a.motion_known:
            np.testing.assert_allclose(b.motion().R, a.motion().R, atol=1e-12)
            np.testing.assert_allclose(b.motion().t, a.motion().t, atol=1e-12)
            np.testing.assert_allclose(b.views[0].pose, a.views[0].pose, atol=0)
        meta_a, meta_b = a.meta(), b.meta()
        for name in ("R", "t", "pose1", "pose2"):
            meta_a.pop(name), meta_b.pop(name)
        assert meta_a == meta_b


def test_lossy_export_changes_only_images(files):
    first = files["tmp"] / "first"
    assert _import([files["nyu"]], first, "--size", "native") == 0
    exported = files["tmp"] / "lossy.h5"
    assert main(["export-h5", str(first), "--out", str(exported), "--quiet", "--webp-quality", "80"]) == 0
    second = files["tmp"] / "second"
    assert _import([str(exported)], second, "--size", "native") == 0
    (a,), (b,) = list(iter_pair_samples(str(first))), list(iter_pair_samples(str(second)))
    np.testing.assert_array_equal(b.views[0].depth, a.views[0].depth)
    assert b.key == a.key and not b.motion_known
    # The images are exactly what Pillow's lossy WebP at that quality makes of the originals.
    import io

    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(a.views[0].image).save(buffer, "WEBP", quality=80)
    np.testing.assert_array_equal(b.views[0].image, np.asarray(Image.open(buffer).convert("RGB")))
    assert not np.array_equal(b.views[0].image, a.views[0].image)


def test_bad_groups_are_counted_or_stop_the_run(files, capsys):
    with h5py.File(files["sun3d"], "a") as h5:
        del h5["mit_32_d463.d463_1-0000123/frames/t0/v2/depth"]
    out = files["tmp"] / "skip"
    assert _import([files["sun3d"]], out, "--size", "native") == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["counters"]["groups skipped: no depth"] == 1
    assert manifest["counters"]["samples"] == 2
    assert "sun3d_test.h5:mit_32_d463.d463_1-0000123/frames/t0/v2: no depth" in capsys.readouterr().err
    status = _import([files["sun3d"]], files["tmp"] / "strict", "--size", "native", "--strict")
    assert status == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert error.startswith("demon-data: error: ") and "sun3d_test.h5:mit_32_d463.d463_1-0000123" in error


def test_not_hdf5_stops_with_one_line(files, capsys):
    bogus = files["tmp"] / "mvs_test.h5"
    bogus.write_bytes(b"\x89HDF-not-really")
    assert _import([str(bogus)], files["tmp"] / "x") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "mvs_test.h5" in err


def test_units_are_bounded_blocks_of_groups(tmp_path):
    rng = np.random.default_rng(4)
    two = [make_view(rng), make_view(rng)]
    path = tmp_path / "scenes11_train.h5"
    write_demon_file(str(path), {f"{i:04d}.x": (two, [0, 1, 1, 0], "camera_z") for i in range(40)})
    units = import_h5.plan_units([str(path)], "all", limit=32)
    assert units == [[0, 0, 16], [0, 16, 32], [0, 32, 40]]
    assert import_h5.plan_units([str(path)], "first", limit=32) == [[0, 0, 32], [0, 32, 40]]


def test_skipped_groups_are_named_and_a_file_of_only_bad_groups_is_an_error(files, capsys):
    with h5py.File(files["sun3d"], "a") as h5:
        del h5["mit_32_d463.d463_1-0000123/frames/t0/v2/depth"]
    capsys.readouterr()
    out = files["tmp"] / "some"
    assert _import([files["sun3d"]], out, "--size", "native") == 0
    stdout = capsys.readouterr().out
    first = f"{files['sun3d']}:mit_32_d463.d463_1-0000123/frames/t0/v2: no depth dataset"
    assert f"skipped 1 group: no depth (first: {first}" in stdout
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["skip_examples"] == {"groups skipped: no depth": [first]}
    assert manifest["shards"][0]["skip_examples"] == manifest["skip_examples"]
    # Every group bad: the summary, then one error line naming the file, the most common
    # reason and its first group.
    rng = np.random.default_rng(3)
    bad = str(files["tmp"] / "mvs_bad.h5")
    write_demon_file(bad, {name: ([make_view(rng), make_view(rng)], [0, 1], "camera_z")
                           for name in ("a-0001", "b-0002", "c-0003")})
    with h5py.File(bad, "a") as h5:
        del h5["a-0001/frames"], h5["b-0002/frames/t0/v0/depth"], h5["c-0003/frames/t0/v0/depth"]
    status = _import([bad], files["tmp"] / "none", "--size", "native")
    stdout, stderr = capsys.readouterr()
    error = stderr.strip().splitlines()[-1]
    assert status == 2, stderr
    assert error == (f"demon-data: error: {bad}: nothing usable (all 3 groups skipped); most common: "
                     f"2 groups: no depth (first: {bad}:b-0002/frames/t0/v0: no depth dataset)")
    assert f"skipped 1 group: no frames (first: {bad}:a-0001: no frames/t0 group)" in stdout
    assert json.loads((files["tmp"] / "none" / "manifest.json").read_text())["counters"].get("samples", 0) == 0
    # A task of a job array sees only its share: nothing usable there is no error.
    assert _import([bad], files["tmp"] / "task", "--size", "native", "--task-index", "0", "--num-tasks", "2") == 0
    # Beside a good file, the bad one's groups are only skipped.
    assert _import([bad, files["nyu"]], files["tmp"] / "both", "--size", "native") == 0
