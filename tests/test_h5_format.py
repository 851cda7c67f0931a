"""DeMoN's h5 layout: decoding written by an independent writer, errors that name file and group.

The writer here uses h5py, ``lz4.block`` and Pillow directly (not the project's encoders):
WebP images, raw LZ4 blocks of float16 depth without a size header, 17-number cameras with
R column by column, ``viewpoint_pairs`` on ``frames/t0``, group names with dots.
"""

from __future__ import annotations

import io

import h5py
import lz4.block
import numpy as np
import pytest
from PIL import Image

from demon_data.errors import InputError
from demon_data.sources import demon_h5

W, H = 64, 48
FX, FY, CX, CY = 57.03, 57.04, 32.0, 24.0  # DeMoN's intrinsics at 64 x 48, rounded


def random_rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def make_view(rng, seed_image=None):
    image = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    z = rng.uniform(0.5, 12.0, (H, W)).astype(np.float32)
    z[rng.random((H, W)) < 0.1] = 0.0  # unknown
    z[0, :3] = np.inf  # sky
    R = random_rotation(rng)
    t = rng.normal(size=3)
    K = np.array([[FX, 0.0, CX], [0.0, FY, CY], [0.0, 0.0, 1.0]])
    return {"image": image, "z": z, "K": K, "R": R, "t": t}


def ray_length(z, K):
    """Independent of the project: distance from the centre to the point of each pixel."""
    x = (np.arange(W) + 0.5 - K[0, 2]) / K[0, 0]
    y = (np.arange(H) + 0.5 - K[1, 2]) / K[1, 1]
    return z * np.sqrt(x[None, :] ** 2 + y[:, None] ** 2 + 1.0)


def write_view(group: h5py.Group, view, metric="camera_z", image_format="webp", lossless=True):
    buffer = io.BytesIO()
    Image.fromarray(view["image"]).save(buffer, "WEBP", lossless=lossless, quality=90)
    image = group.create_dataset("image", data=np.frombuffer(buffer.getvalue(), np.int8))
    image.attrs["format"] = np.bytes_(image_format)
    stored = view["z"] if metric == "camera_z" else ray_length(view["z"], view["K"])
    half = stored.astype(np.float16)
    depth = group.create_dataset(
        "depth", data=np.frombuffer(lz4.block.compress(half.tobytes(), mode="high_compression", store_size=False), np.int8)
    )
    depth.attrs["format"] = np.bytes_("lz4half")
    depth.attrs["extents"] = np.array([H, W], np.int32)
    depth.attrs["depth_metric"] = np.bytes_(metric)
    K, R, t = view["K"], view["R"], view["t"]
    camera = [K[0, 0], K[1, 1], K[0, 1], K[0, 2], K[1, 2]]
    camera += [R[row, col] for col in range(3) for row in range(3)] + list(t)
    group.create_dataset("camera", data=np.array(camera, np.float64)).attrs["format"] = np.bytes_("pinhole")


def write_demon_file(path, groups):
    """``groups``: name -> (views, flat viewpoint_pairs or None, metric)."""
    with h5py.File(path, "w") as h5:
        for name, (views, pairs, metric) in groups.items():
            t0 = h5.create_group(f"{name}/frames/t0")
            for k, view in enumerate(views):
                write_view(t0.create_group(f"v{k}"), view, metric)
            if pairs is not None:
                t0.attrs["viewpoint_pairs"] = np.array(pairs, np.int32)


@pytest.fixture
def demon_file(tmp_path):
    rng = np.random.default_rng(7)
    views = [make_view(rng) for _ in range(3)]
    ray_views = [make_view(rng) for _ in range(2)]
    path = tmp_path / "sun3d_test.h5"
    write_demon_file(str(path), {
        "mit_32_d463.d463_1-0000123": (views, [0, 1, 2, 0, 1, 2], "camera_z"),
        "scene.b-7": (ray_views, None, "ray_length"),
    })
    with h5py.File(path, "a") as h5:
        h5.create_group(".hidden/frames/t0")
    return str(path), views, ray_views


def relative(a, b):
    R12 = b["R"] @ a["R"].T
    return R12, b["t"] - R12 @ a["t"]


def test_groups_pairs_and_views_decode_exactly(demon_file):
    path, views, _ = demon_file
    with demon_h5.open_file(path) as h5:
        assert demon_h5.list_groups(h5) == ["mit_32_d463.d463_1-0000123", "scene.b-7"]
        group = "mit_32_d463.d463_1-0000123"
        assert demon_h5.viewpoint_pairs(h5, group, path) == [(0, 1), (2, 0), (1, 2)]
        assert demon_h5.viewpoint_pairs(h5, group, path, "first") == [(0, 1)]
        assert demon_h5.viewpoint_pairs(h5, "scene.b-7", path) == [(0, 1), (1, 0)]
        view = demon_h5.read_view(h5, group, 2, path)
    np.testing.assert_array_equal(view.image, views[2]["image"])
    np.testing.assert_array_equal(view.depth, views[2]["z"].astype(np.float16).astype(np.float32))
    np.testing.assert_array_equal(view.K, views[2]["K"])
    np.testing.assert_array_equal(view.R, views[2]["R"])
    np.testing.assert_array_equal(view.t, views[2]["t"])


def test_samples_carry_exact_depth_camera_and_motion(demon_file):
    path, views, ray_views = demon_file
    with demon_h5.open_file(path) as h5:
        samples = demon_h5.group_pairs(h5, path, "mit_32_d463.d463_1-0000123")
        ray_samples = demon_h5.group_pairs(h5, path, "scene.b-7", "first")
    assert [s.frames for s in samples] == [("v0", "v1"), ("v2", "v0"), ("v1", "v2")]
    s = samples[1]
    a, b = views[2], views[0]
    np.testing.assert_array_equal(s.views[0].depth, a["z"].astype(np.float16).astype(np.float32))
    np.testing.assert_array_equal(s.views[1].depth, b["z"].astype(np.float16).astype(np.float32))
    np.testing.assert_array_equal(s.views[1].image, b["image"])
    R12, t12 = relative(a, b)
    np.testing.assert_allclose(s.motion().R, R12, atol=1e-12)
    np.testing.assert_allclose(s.motion().t, t12, atol=1e-12)
    np.testing.assert_allclose(s.views[0].pose, np.c_[a["R"], a["t"]], atol=0)
    assert s.metric_scale and s.motion_known and s.source == "sun3d_test"
    assert s.key == "sun3d_test-mit_32_d463_d463_1-0000123-v2-v0"
    assert "." not in s.key
    # ray_length comes back as camera z, to float16 precision of the stored ray length.
    got, want = ray_samples[0].views[0].depth, ray_views[0]["z"]
    finite = np.isfinite(want) & (want > 0)
    np.testing.assert_allclose(got[finite], want[finite], rtol=1.5e-3)
    assert np.all(got[~finite] == want[~finite])


def test_resampled_samples_keep_demon_intrinsics(demon_file):
    path, views, _ = demon_file
    with demon_h5.open_file(path) as h5:
        (sample,) = demon_h5.group_pairs(h5, path, "mit_32_d463.d463_1-0000123", "first", size=(32, 24))
    from demon_data.geometry import np as gnp

    np.testing.assert_allclose(sample.views[0].K, gnp.demon_intrinsics(32, 24))
    assert sample.views[0].image.shape == (24, 32, 3) and sample.views[0].depth.shape == (24, 32)
    # Nearest-neighbour depth: every output value is one of the stored values.
    stored = set(views[0]["z"].astype(np.float16).astype(np.float32).ravel().tolist()) | {0.0}
    assert set(sample.views[0].depth.ravel().tolist()) <= stored


def test_nyu2_test_pairs_have_no_motion(tmp_path):
    rng = np.random.default_rng(1)
    path = tmp_path / "nyu2_test.h5"
    write_demon_file(str(path), {"0000": ([make_view(rng), make_view(rng)], [0, 1], "camera_z")})
    with demon_h5.open_file(str(path)) as h5:
        (sample,) = demon_h5.group_pairs(h5, str(path), "0000")
    assert sample.motion_known is False and sample.motion().R is None and sample.motion().t is None
    assert sample.views[0].pose is None and sample.metric_scale is True
    assert sample.meta()["R"] is None


def _broken(tmp_path, mutate):
    rng = np.random.default_rng(2)
    path = tmp_path / "mvs_test.h5"
    write_demon_file(str(path), {"g.1": ([make_view(rng), make_view(rng)], [0, 1], "camera_z")})
    with h5py.File(path, "a") as h5:
        mutate(h5["g.1/frames/t0"])
    return str(path)


@pytest.mark.parametrize(
    "mutate, reason, match",
    [
        (lambda t0: t0["v0"].__delitem__("depth"), "no depth", r"mvs_test\.h5:g\.1/frames/t0/v0: no depth"),
        (lambda t0: t0["v0/image"].attrs.__setitem__("format", np.bytes_("png")), "bad image format",
         r"mvs_test\.h5:g\.1/frames/t0/v0/image: format 'png'"),
        (lambda t0: _replace(t0["v0"], "depth", t0["v0/depth"][()][:-20]), "corrupt lz4",
         r"mvs_test\.h5:g\.1/frames/t0/v0/depth: .*LZ4"),
        (lambda t0: _replace(t0["v1"], "image", np.frombuffer(b"RIFFjunkWEBPjunk", np.int8)), "bad image",
         r"mvs_test\.h5:g\.1/frames/t0/v1/image: cannot decode"),
    ],
)
def test_bad_groups_raise_errors_naming_file_and_group(tmp_path, mutate, reason, match):
    path = _broken(tmp_path, mutate)
    with demon_h5.open_file(path) as h5:
        with pytest.raises(demon_h5.GroupError, match=match) as error:
            demon_h5.group_pairs(h5, path, "g.1")
    assert error.value.reason == reason
    assert "\n" not in str(error.value)


def _replace(group, name, data):
    attrs = dict(group[name].attrs)
    del group[name]
    ds = group.create_dataset(name, data=data)
    ds.attrs.update(attrs)


def test_not_hdf5_is_an_input_error(tmp_path):
    path = tmp_path / "rgbd_test.h5"
    path.write_bytes(b"this is not hdf5")
    with pytest.raises(InputError, match="rgbd_test.h5"):
        demon_h5.open_file(str(path))


def test_encoders_round_trip():
    rng = np.random.default_rng(3)
    view = make_view(rng)
    image = demon_h5.decode_image(demon_h5.encode_image(view["image"]).tobytes(), "x")
    np.testing.assert_array_equal(image, view["image"])  # lossless by default
    depth = demon_h5.decode_depth_block(demon_h5.encode_depth_block(view["z"]).tobytes(), (H, W), "x")
    np.testing.assert_array_equal(depth, view["z"].astype(np.float16).astype(np.float32))
    K, R, t = demon_h5.decode_camera(demon_h5.encode_camera(view["K"], view["R"], view["t"]), "x")
    np.testing.assert_array_equal(R, view["R"])


def test_second_view_may_lack_depth(tmp_path):
    rng = np.random.default_rng(8)
    path = tmp_path / "nyu2_test.h5"
    write_demon_file(str(path), {"0002": ([make_view(rng), make_view(rng)], [0, 1], "camera_z")})
    with h5py.File(path, "a") as h5:
        del h5["0002/frames/t0/v1/depth"]
        t0 = h5["0002/frames/t0"]
        t0.attrs["viewpoint_pairs"] = np.array([0, 1, 1, 0], np.int32)
    with demon_h5.open_file(str(path)) as h5:
        (sample,) = demon_h5.group_pairs(h5, str(path), "0002", "first", size=(32, 24))
        assert sample.views[1].depth is None and sample.views[0].depth.shape == (24, 32)
        with pytest.raises(demon_h5.GroupError, match="0002/frames/t0/v1: no depth"):
            demon_h5.group_pairs(h5, str(path), "0002", "all")
