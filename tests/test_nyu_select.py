"""NYU Depth v2: labeled-file reader, raw scene folders and the choice of the second frame.

The tests write their own files in NYU's layouts: a MATLAB v7.3 labeled file through h5py
(512-byte userblock, the real key names, MATLAB's reversed axes, cell strings as object
references to UTF-16 code units) and raw scene folders with ``r-*.ppm`` and big-endian
``d-*.pgm`` frames named by timestamp.
"""

from __future__ import annotations

import os

import cv2
import h5py
import numpy as np
import pytest

from demon_data.errors import InputError
from demon_data.sources import nyu

H, W = 480, 640


# ---------------------------------------------------------------- writers of NYU's layouts


def texture(seed: int, contrast: float = 45.0) -> np.ndarray:
    """A float32 grey image with natural-image statistics (1/f amplitude spectrum)."""
    rng = np.random.default_rng(seed)
    f = np.hypot(np.fft.fftfreq(H)[:, None], np.fft.fftfreq(W)[None, :])
    f[0, 0] = 1.0
    image = np.real(np.fft.ifft2((rng.normal(size=(H, W)) + 1j * rng.normal(size=(H, W))) / f))
    return (120 + contrast * (image - image.mean()) / image.std()).astype(np.float32)


def rgb(grey: np.ndarray, shift_x: float = 0.0) -> np.ndarray:
    moved = cv2.warpAffine(grey, np.float32([[1, 0, shift_x], [0, 1, 0]]), (W, H), borderMode=cv2.BORDER_REFLECT)
    out = np.clip(np.round(moved), 0, 255).astype(np.uint8)
    return np.stack([out, out // 8 * 7, out // 4 * 3 + 20], -1)


def write_ppm(path: str, image: np.ndarray):
    with open(path, "wb") as f:
        f.write(b"P6\n%d %d\n255\n" % (image.shape[1], image.shape[0]))
        f.write(np.ascontiguousarray(image, np.uint8).tobytes())


def write_pgm16(path: str, values: np.ndarray):
    """16-bit PGM: big-endian samples, as the Kinect dumps raw depth."""
    with open(path, "wb") as f:
        f.write(b"P5\n%d %d\n65535\n" % (values.shape[1], values.shape[0]))
        f.write(np.ascontiguousarray(values, ">u2").tobytes())


def raw_name(kind: str, time: float, counter: int, ext: str) -> str:
    return f"{kind}-{time:.6f}-{counter}.{ext}"


def write_raw_scene(folder: str, images: list, t0: float = 1294886363.01106, unreadable=()) -> list[str]:
    """Frames ``images`` at ~30 Hz (``None`` = a truncated file); returns the r-*.ppm names.

    Files are created in reverse order so that directory order is not time order.
    """
    os.makedirs(folder, exist_ok=True)
    names = []
    for i, image in enumerate(images):
        time = t0 + i / 30.0
        names.append(raw_name("r", time, 3164794231 + 7 * i, "ppm"))
    for i in reversed(range(len(images))):
        path = os.path.join(folder, names[i])
        if images[i] is None:
            with open(path, "wb") as f:
                f.write(b"P6\n640 480\n255\n\x00\x01")
        else:
            write_ppm(path, images[i])
        depth_time = t0 + i / 30.0 - 0.011
        write_pgm16(os.path.join(folder, raw_name("d", depth_time, 3143255701 + 7 * i, "pgm")),
                    np.full((H, W), 700 + i, np.uint16))
        with open(os.path.join(folder, raw_name("a", depth_time + 0.002, 11 + i, "dump")), "wb") as f:
            f.write(b"\x00" * 16)
    with open(os.path.join(folder, "INDEX.txt"), "w") as f:
        f.write("\n".join(sorted(os.listdir(folder))))
    return names


def _matlab_strings(h5: h5py.File, key: str, values: list[str]):
    refs = []
    for i, value in enumerate(values):
        codes = np.frombuffer(value.encode("utf-16-le"), "<u2").reshape(-1, 1)
        ds = h5.create_dataset(f"#refs#/{key}_{i}", data=codes)
        ds.attrs["MATLAB_class"] = np.bytes_("char")
        ds.attrs["MATLAB_int_decode"] = np.int32(2)
        refs.append(ds.ref)
    cell = h5.create_dataset(key, data=np.array([refs], dtype=h5py.ref_dtype))  # MATLAB N x 1 -> (1, N)
    cell.attrs["MATLAB_class"] = np.bytes_("cell")


def write_labeled(path: str, images, depths, raw_depths, raw_names, scenes, omit=()):
    """``nyu_depth_v2_labeled.mat`` as MATLAB 7.3 writes it (HDF5 behind a 512-byte header)."""
    with h5py.File(path, "w", userblock_size=512) as h5:
        def put(key, data):
            if key not in omit:
                h5.create_dataset(key, data=data).attrs["MATLAB_class"] = np.bytes_(str(data.dtype))

        put("images", np.asarray(images, np.uint8).transpose(0, 3, 2, 1))  # N x 3 x W x H
        put("depths", np.asarray(depths, np.float32).transpose(0, 2, 1))  # N x W x H
        put("rawDepths", np.asarray(raw_depths, np.float32).transpose(0, 2, 1))
        for key, values in (("rawRgbFilenames", raw_names), ("scenes", scenes)):
            if key not in omit:
                _matlab_strings(h5, key, values)
        _matlab_strings(h5, "sceneTypes", ["bedroom"] * len(scenes))
    with open(path, "r+b") as f:
        f.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan 10 10:00:00 2011 HDF5 schema 1.00 .")


# ---------------------------------------------------------------- fixtures


@pytest.fixture
def nyu_files(tmp_path):
    """Two labeled frames of one scene; the raw folder of the first has, after it, a
    duplicate, an unreadable frame, a 0.5-px move and a 4-px move (the expected pick)."""
    base = texture(3)
    raw_root = tmp_path / "raw"
    frames = [rgb(base, -9.0), rgb(base), rgb(base), None, rgb(base, 0.5), rgb(base, 4.0), rgb(base, 9.0)]
    names = write_raw_scene(str(raw_root / "bedroom_0001a"), frames)
    labeled = [rgb(texture(5)), rgb(texture(6))]
    rng = np.random.default_rng(0)
    depths = rng.uniform(0.5, 9.0, (2, H, W)).astype(np.float32)
    raw_depths = np.where(rng.random((2, H, W)) < 0.2, 0.0, depths).astype(np.float32)
    rel = [f"bedroom_0001a/{names[1]}", f"bedroom_0001a/{names[5]}"]
    path = tmp_path / "nyu_depth_v2_labeled.mat"
    write_labeled(str(path), labeled, depths, raw_depths, rel, ["bedroom_0001", "bedroom_0001"])
    return {"labeled": str(path), "raw": str(raw_root), "names": names, "images": labeled,
            "depths": depths, "raw_depths": raw_depths, "rel": rel}


# ---------------------------------------------------------------- tests


def test_labeled_file_reads_what_was_written(nyu_files):
    f = nyu_files
    labeled = nyu.LabeledFile(f["labeled"], depth="raw")
    assert labeled.count == 2
    np.testing.assert_array_equal(labeled.image(1), f["images"][1])
    np.testing.assert_array_equal(labeled.depth(0), f["raw_depths"][0])
    assert labeled.raw_rgb_filename(1) == f["rel"][1]
    assert labeled.scene(0) == "bedroom_0001"
    inpainted = nyu.LabeledFile(f["labeled"], depth="inpainted")
    np.testing.assert_array_equal(inpainted.depth(1), f["depths"][1])


def test_raw_frames_are_in_time_order_and_only_rgb(nyu_files):
    frames = nyu.list_raw_frames(os.path.join(nyu_files["raw"], "bedroom_0001a"))
    assert [fr.name for fr in frames] == nyu_files["names"]
    assert nyu.parse_raw_name("r-1294886363.011060-3164794231.ppm") == pytest.approx(1294886363.01106)
    assert nyu.parse_raw_name("d-1294886363.011060-3164794231.pgm") is None


def test_selection_skips_duplicates_unreadable_and_small_moves(nyu_files):
    folder = os.path.join(nyu_files["raw"], "bedroom_0001a")
    frames = nyu.list_raw_frames(folder)
    selection = nyu.select_next_frame(frames, 1, nyu.DEFAULT_THRESHOLD, max_offset=10)
    assert selection.frame.name == nyu_files["names"][5]
    assert selection.offset == 4
    assert selection.skipped == {"unreadable": 1, "near_duplicate": 1, "similar": 1}
    assert selection.difference > nyu.DEFAULT_THRESHOLD
    # Independent check of the score: grey levels of the 4x4 block means inside the crop.
    a, b = (nyu.read_raw_rgb(frames[i].path) for i in (1, 5))
    assert selection.difference == pytest.approx(nyu.frame_difference(a, b))


def test_selection_gives_up_after_max_offset(nyu_files):
    frames = nyu.list_raw_frames(os.path.join(nyu_files["raw"], "bedroom_0001a"))
    selection = nyu.select_next_frame(frames, 1, nyu.DEFAULT_THRESHOLD, max_offset=3)
    assert selection.frame is None
    assert selection.skipped == {"unreadable": 1, "near_duplicate": 1, "similar": 1}


def test_difference_is_noise_robust_and_grows_with_motion():
    base = texture(11)
    rng = np.random.default_rng(2)

    def noisy(shift):
        image = rgb(base, shift).astype(np.float32) + rng.normal(0, 2.5, (H, W, 3))
        return np.clip(np.round(image), 0, 255).astype(np.uint8)

    reference = noisy(0.0)
    assert nyu.frame_difference(reference, noisy(0.0)) < 1.5
    moves = [nyu.frame_difference(reference, noisy(d)) for d in (1.0, 3.0, 6.0)]
    assert moves[0] < moves[1] < moves[2]
    assert moves[2] > nyu.DEFAULT_THRESHOLD


def test_labeled_file_errors_name_file_and_key(tmp_path, nyu_files):
    bad = tmp_path / "not.mat"
    bad.write_bytes(b"MATLAB 5.0 MAT-file" + b"\x00" * 200)
    with pytest.raises(InputError, match="not.mat"):
        nyu.LabeledFile(str(bad))
    missing = tmp_path / "nofiles.mat"
    write_labeled(str(missing), nyu_files["images"], nyu_files["depths"], nyu_files["raw_depths"],
                  nyu_files["rel"], ["a", "b"], omit=("rawRgbFilenames",))
    with pytest.raises(InputError, match=r"nofiles\.mat.*rawRgbFilenames"):
        nyu.LabeledFile(str(missing))


def test_split_file_is_one_based(tmp_path):
    import scipy.io

    path = tmp_path / "splits.mat"
    scipy.io.savemat(str(path), {"testNdxs": np.array([[1], [2], [5]]), "trainNdxs": np.array([[3], [4]])})
    assert nyu.read_split(str(path)) == [0, 1, 4]


def test_a_split_file_unreadable_or_without_frames_is_an_input_error(tmp_path):
    import scipy.io

    empty = tmp_path / "empty.mat"
    scipy.io.savemat(str(empty), {"testNdxs": np.zeros((0, 1))})
    with pytest.raises(InputError, match=r"empty\.mat: 'testNdxs' lists no frames"):
        nyu.read_split(str(empty))
    truncated = tmp_path / "truncated.mat"
    truncated.write_bytes(b"")
    with pytest.raises(InputError, match=r"truncated\.mat: cannot read split file"):
        nyu.read_split(str(truncated))


def test_rgb_intrinsics_move_to_pixel_centres():
    K = nyu.rgb_intrinsics()
    assert K[0, 2] == pytest.approx(nyu.RGB_INTRINSICS[2] + 0.5)
    assert K[1, 2] == pytest.approx(nyu.RGB_INTRINSICS[3] + 0.5)


def test_scene_folder_found_one_level_deeper_or_by_scene(tmp_path):
    deep = tmp_path / "raw" / "bedrooms_part1" / "bedroom_0001a"
    deep.mkdir(parents=True)
    (deep / "r-1.5-2.ppm").write_bytes(b"")
    by_scene = tmp_path / "raw" / "office_0004"
    by_scene.mkdir()
    (by_scene / "r-3.5-4.ppm").write_bytes(b"")
    root = str(tmp_path / "raw")
    assert nyu.find_scene_folder(root, "bedroom_0001a/r-1.5-2.ppm", "bedroom_0001") == str(deep)
    assert nyu.find_scene_folder(root, "r-3.5-4.ppm", "office_0004") == str(by_scene)
    assert nyu.find_scene_folder(root, "office_0004/r-9.5-9.ppm", "office_0004") == str(by_scene)
    assert nyu.find_scene_folder(root, "kitchen_0001/r-1.5-2.ppm", "kitchen_0001") is None
