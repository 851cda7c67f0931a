"""A catalogue of bad inputs across the commands: each gives its one-line error or a counted skip.

Every case copies a small valid input made by the project (synth shards, SUN3D and TUM
videos, a DeMoN h5 file, an NYU labeled file, a COLMAP reconstruction), breaks one thing
and runs the command in process. Expected outcomes:

- ``error``: exit status 2 and exactly one line on stderr, ``demon-data: error: ...``,
  naming the broken file (the needle);
- ``skip``: exit status 0, the run goes on, and the manifest counts the skip (a counter
  whose name contains the needle is >= 1);
- ``reported``: exit status 0, and the summary names the skipped file and why;
- ``problem``: ``verify`` exits 1 and its report names the broken file.
"""

import contextlib
import importlib.util
import io
import json
import shutil
import subprocess
import tarfile
from pathlib import Path

import numpy as np
import pytest

from demon_data.cli import main
from faults import SMALL, leftovers, make_inputs

FILTER = [*SMALL, "--size", "64x48", "--stride", "3", "--window", "8"]


def _run(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = main([str(arg) for arg in argv])
        except SystemExit as exit:  # argparse
            status = exit.code
    return status, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    return make_inputs(tmp_path_factory.mktemp("inputs"))


def _copy(inputs: Path, tmp_path: Path, name: str) -> Path:
    shutil.copytree(inputs / name, tmp_path / name)
    return tmp_path / name


def _first(folder: Path, pattern: str, index: int = 0) -> Path:
    return sorted(folder.glob(pattern))[index]


def _truncate(path: Path, keep: float = 0.5) -> Path:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])
    return path


def _garble_member(shard: Path, suffix: str, garble=lambda data: b"\x89PNG\r\n\x1a\n" + b"\x00garbage" * 8) -> None:
    """Rewrite ``shard`` with the first member ending in ``suffix`` replaced by ``garble(its bytes)``
    (default: garbage behind a PNG signature)."""
    with tarfile.open(shard) as tar:
        members = [(info, tar.extractfile(info).read()) for info in tar.getmembers()]
    with tarfile.open(shard, "w", format=tarfile.PAX_FORMAT) as tar:
        garbled = False
        for info, data in members:
            if not garbled and info.name.endswith(suffix):
                data, garbled = garble(data), True
                info.size = len(data)
            tar.addfile(info, io.BytesIO(data))


# -- shards and manifests -----------------------------------------------------------------------

def truncated_shard_verify(inputs, tmp_path):
    shards = _copy(inputs, tmp_path, "shards")
    return ["verify", shards, "--quiet"], "problem", _truncate(_first(shards, "*.tar")).name


def truncated_shard_stats(inputs, tmp_path):
    shards = _copy(inputs, tmp_path, "shards")
    return ["stats", shards, "--quiet"], "error", _truncate(_first(shards, "*.tar")).name


def truncated_shard_preview(inputs, tmp_path):
    shards = _copy(inputs, tmp_path, "shards")
    return ["preview", shards, "--out", tmp_path / "p.png"], "error", _truncate(_first(shards, "*.tar")).name


def preview_not_a_png_name(inputs, tmp_path):
    shards = _copy(inputs, tmp_path, "shards")
    return ["preview", shards, "--out", tmp_path / "sheet.jpg"], "error", "sheet.jpg"


def corrupt_png_in_shard(inputs, tmp_path):
    shards = _copy(inputs, tmp_path, "shards")
    shard = _first(shards, "*.tar")
    _garble_member(shard, ".image1.png")
    return ["verify", shards, "--quiet"], "problem", shard.name


def export_h5_into_an_unwritable_folder(inputs, tmp_path):
    return ["export-h5", inputs / "shards", "--out", "/proc/demon-data/x.h5", "--quiet"], "error", \
        "/proc/demon-data/x.h5: cannot write"


def corrupt_png_in_shard_export_h5(inputs, tmp_path):
    shards = _copy(inputs, tmp_path, "shards")
    shard = _first(shards, "*.tar")
    _garble_member(shard, ".image2.png")
    return ["export-h5", shards, "--out", tmp_path / "x.h5", "--quiet"], "error", shard.name


def unreadable_manifest(inputs, tmp_path):
    shards = _copy(inputs, tmp_path, "shards")
    (shards / "manifest.json").write_text("{not json")
    return ["verify", shards, "--quiet"], "error", "manifest.json"


def empty_directory_stats(inputs, tmp_path):
    (tmp_path / "empty").mkdir()
    return ["stats", tmp_path / "empty", "--quiet"], "error", "empty"


def corrupt_partial_manifest_merge(inputs, tmp_path):
    (tmp_path / "array").mkdir()
    (tmp_path / "array" / "manifest.task-0000-of-0002.json").write_text("[1, 2")
    return ["merge", tmp_path / "array"], "error", "manifest.task-0000-of-0002.json"


def out_is_a_file(inputs, tmp_path):
    (tmp_path / "taken").write_text("")
    return ["synth", "--n", 2, "--size", "64x48", "--out", tmp_path / "taken", *SMALL], "error", "taken"


def full_disk(inputs, tmp_path):
    """A 48 KiB tmpfs: the first shard does not fit."""
    tiny = tmp_path / "tiny"
    tiny.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=48k", "tmpfs", str(tiny)], capture_output=True).returncode:
        pytest.skip("cannot mount a tiny tmpfs here (needs root)")
    return ["synth", "--n", 8, "--size", "64x48", "--out", tiny / "out", *SMALL], "error", "synth-train-000000.tar"


# -- SUN3D and TUM videos -------------------------------------------------------------------------

def _sun3d(inputs, tmp_path):
    root = _copy(inputs, tmp_path, "sun3d")
    return root, root / "room" / "take"


def truncated_jpeg(inputs, tmp_path):
    root, take = _sun3d(inputs, tmp_path)
    _truncate(_first(take / "image", "*.jpg", 6), 0.3)
    return ["filter-sun3d", "--root", root, "--out", tmp_path / "o", *FILTER], "skip", "frames skipped: image"


def garbage_jpeg(inputs, tmp_path):
    root, take = _sun3d(inputs, tmp_path)
    _first(take / "image", "*.jpg", 6).write_bytes(b"\xff\xd8\xff\xe0 not a jpeg")  # a reference frame
    return ["filter-sun3d", "--root", root, "--out", tmp_path / "o", *FILTER], "skip", "frames skipped: image"


def garbage_jpeg_strict(inputs, tmp_path):
    root, take = _sun3d(inputs, tmp_path)
    image = _first(take / "image", "*.jpg")
    image.write_bytes(b"\xff\xd8\xff\xe0 not a jpeg")
    return ["filter-sun3d", "--root", root, "--out", tmp_path / "o", "--strict", *FILTER], "error", image.name


def missing_depth_folder(inputs, tmp_path):
    root, take = _sun3d(inputs, tmp_path)
    shutil.rmtree(take / "depthTSDF")
    return ["filter-sun3d", "--root", root, "--out", tmp_path / "o", *FILTER], "skip", "sequences skipped"


def every_sequence_unusable(inputs, tmp_path):
    root = _copy(inputs, tmp_path, "sun3d")
    for take in (root / "room" / "take", root / "hall" / "take"):
        shutil.rmtree(take / "depthTSDF")
    return ["filter-sun3d", "--root", root, "--out", tmp_path / "o", *FILTER], "error", "depthTSDF"


def missing_depth_file(inputs, tmp_path):
    root = _copy(inputs, tmp_path, "tum")
    _first(root / "rgbd_dataset_freiburg3_office" / "depth", "*.png").unlink()
    return ["filter-rgbd", "--root", root, "--out", tmp_path / "o", *FILTER], "skip", "frames skipped: depth"


def wrong_size_depth_strict(inputs, tmp_path):
    import cv2

    root, take = _sun3d(inputs, tmp_path)
    depth = _first(take / "depthTSDF", "*.png")
    cv2.imwrite(str(depth), np.zeros((24, 32), np.uint16))
    return ["filter-sun3d", "--root", root, "--out", tmp_path / "o", "--strict", *FILTER], "error", depth.name


def nan_pose(inputs, tmp_path):
    root, take = _sun3d(inputs, tmp_path)
    extrinsics = _first(take / "extrinsics", "*.txt")
    lines = extrinsics.read_text().splitlines()
    lines[0] = " ".join(["nan"] * 4)
    extrinsics.write_text("\n".join(lines) + "\n")
    return ["filter-sun3d", "--root", root, "--out", tmp_path / "o", *FILTER], "skip", "frames skipped: pose"


def bad_intrinsics_strict(inputs, tmp_path):
    root, take = _sun3d(inputs, tmp_path)
    (take / "intrinsics.txt").write_text("fx fy\n")
    return ["filter-sun3d", "--root", root, "--out", tmp_path / "o", "--strict", *FILTER], "error", "intrinsics.txt"


def empty_video_root(inputs, tmp_path):
    (tmp_path / "nothing").mkdir()
    return ["filter-sun3d", "--root", tmp_path / "nothing", "--out", tmp_path / "o", *FILTER], "error", "nothing"


def bad_groundtruth_line_strict(inputs, tmp_path):
    root = _copy(inputs, tmp_path, "tum")
    groundtruth = root / "rgbd_dataset_freiburg3_office" / "groundtruth.txt"
    groundtruth.write_text(groundtruth.read_text() + "1305031199.0 1 2 three\n")
    return ["filter-rgbd", "--root", root, "--out", tmp_path / "o", "--strict", *FILTER], "error", "groundtruth.txt"


def nan_quaternion(inputs, tmp_path):
    root = _copy(inputs, tmp_path, "tum")
    groundtruth = root / "rgbd_dataset_freiburg3_office" / "groundtruth.txt"
    lines = groundtruth.read_text().splitlines()
    fields = lines[4].split()
    lines[4] = " ".join(fields[:4] + ["nan"] * 4)
    groundtruth.write_text("\n".join(lines) + "\n")
    return ["filter-rgbd", "--root", root, "--out", tmp_path / "o", *FILTER], "skip", "frames skipped: pose"


def corrupt_depth_png(inputs, tmp_path):
    root = _copy(inputs, tmp_path, "tum")
    _truncate(_first(root / "rgbd_dataset_freiburg3_office" / "depth", "*.png"), 0.4)
    return ["filter-rgbd", "--root", root, "--out", tmp_path / "o", *FILTER], "skip", "frames skipped: depth"


# -- DeMoN h5, NYU, COLMAP, Scenes11 --------------------------------------------------------------

def truncated_h5(inputs, tmp_path):
    from test_h5_format import make_view, write_demon_file

    path = tmp_path / "sun3d_train.h5"
    rng = np.random.default_rng(0)
    write_demon_file(str(path), {"a-0001": ([make_view(rng), make_view(rng)], [0, 1], "camera_z")})
    _truncate(path, 0.5)
    return ["import-h5", path, "--out", tmp_path / "o", *SMALL], "error", path.name


def h5_group_without_depth_strict(inputs, tmp_path):
    import h5py
    from test_h5_format import make_view, write_demon_file

    path = tmp_path / "scenes11_train.h5"
    rng = np.random.default_rng(0)
    write_demon_file(str(path), {"a-0001": ([make_view(rng), make_view(rng)], [0, 1], "camera_z")})
    with h5py.File(path, "a") as h5:
        del h5["a-0001/frames/t0/v0/depth"]
    return ["import-h5", path, "--out", tmp_path / "o", "--strict", *SMALL], "error", "a-0001"


def unreadable_nyu_labeled(inputs, tmp_path):
    labeled = tmp_path / "nyu_depth_v2_labeled.mat"
    labeled.write_bytes(b"MATLAB 5.0 MAT-file" + b"\x00" * 200)
    (tmp_path / "raw").mkdir()
    return ["select-nyu", "--labeled", labeled, "--raw", tmp_path / "raw", "--out", tmp_path / "o", *SMALL], \
        "error", labeled.name


def colmap_without_images_bin(inputs, tmp_path):
    from test_colmap_filter import write_reconstruction

    dense, *_ = write_reconstruction(tmp_path)
    (dense / "sparse" / "images.bin").unlink()
    return ["filter-colmap", "--model", dense / "sparse", "--images", dense / "images", "--depth",
            dense / "stereo" / "depth_maps", "--out", tmp_path / "o", *SMALL], "error", "sparse"


def corrupt_texture_image(inputs, tmp_path):
    (tmp_path / "textures").mkdir()
    (tmp_path / "textures" / "wood.jpg").write_bytes(b"\xff\xd8\xff garbage")
    return ["render-scenes11", "--n", 2, "--pairs-per-scene", 2, "--size", "64x48", "--samples", 1,
            "--textures", tmp_path / "textures", "--out", tmp_path / "o", *SMALL], "error", "wood.jpg"


def corrupt_mesh_asset(inputs, tmp_path):
    (tmp_path / "assets").mkdir()
    (tmp_path / "assets" / "chair.obj").write_text("v 0 0 0\nv one 0 0\nf 1 2 3\n")
    return ["render-scenes11", "--n", 2, "--pairs-per-scene", 2, "--size", "64x48", "--samples", 1,
            "--assets", tmp_path / "assets", "--out", tmp_path / "o", *SMALL], "error", "chair.obj"


def _demo_scenes(inputs, tmp_path) -> Path:
    """A copy of two demo rooms (.blend and annotations), made once per module."""
    scenes = inputs / "scenes"
    if not scenes.exists():
        assert main(["make-demo-scenes", "--out", str(scenes), "--rooms", "kitchen", "bedroom", "--quiet"]) == 0
    return _copy(inputs, tmp_path, "scenes")


def _blendswap(scenes, tmp_path):
    return ["render-blendswap", "--scenes", scenes, "--annotations", scenes / "annotations", "--n", 2, "--size",
            "64x48", "--samples", 1, "--out", tmp_path / "o", *SMALL]


def _drop_room(scenes, room):
    (scenes / "annotations" / f"{room}.json").unlink()
    (scenes / f"{room}.blend").unlink()


def truncated_blend(inputs, tmp_path):
    """A .blend cut in half (its header still says BLENDER), annotated with its new sha256."""
    from demon_data.hashing import sha256_of

    scenes = _demo_scenes(inputs, tmp_path)
    _drop_room(scenes, "bedroom")
    blend = _truncate(scenes / "kitchen.blend")
    notes = json.loads((scenes / "annotations" / "kitchen.json").read_text())
    notes["scene"]["sha256"] = sha256_of(blend)
    (scenes / "annotations" / "kitchen.json").write_text(json.dumps(notes))
    # The only scene does not open: nothing usable, one line naming the .blend.
    return _blendswap(scenes, tmp_path), "error", f"unreadable blend (first: {blend}: Blender cannot open it"


def annotation_not_json(inputs, tmp_path):
    scenes = _demo_scenes(inputs, tmp_path)
    _drop_room(scenes, "bedroom")
    (scenes / "annotations" / "kitchen.json").write_text('{"format": "demon-data-scene-annotation", ')
    return _blendswap(scenes, tmp_path), "error", "kitchen.json"


def bad_annotation_among_good_ones(inputs, tmp_path):
    scenes = _demo_scenes(inputs, tmp_path)
    notes = json.loads((scenes / "annotations" / "bedroom.json").read_text())
    notes["camera_volumes"][0]["size"] = [1.0, -2.0, 1.0]
    (scenes / "annotations" / "bedroom.json").write_text(json.dumps(notes))
    argv = _blendswap(scenes, tmp_path)
    argv[argv.index("--n") + 1] = 4
    return argv, "reported", "bedroom.json: camera_volumes[0].size[1]: must be > 0"


CASES = [
    truncated_shard_verify, truncated_shard_stats, truncated_shard_preview, preview_not_a_png_name,
    corrupt_png_in_shard,
    corrupt_png_in_shard_export_h5, export_h5_into_an_unwritable_folder, unreadable_manifest, empty_directory_stats,
    corrupt_partial_manifest_merge,
    out_is_a_file, full_disk, truncated_jpeg, garbage_jpeg, garbage_jpeg_strict, missing_depth_folder,
    every_sequence_unusable, missing_depth_file, wrong_size_depth_strict, nan_pose, bad_intrinsics_strict,
    empty_video_root,
    bad_groundtruth_line_strict, nan_quaternion, corrupt_depth_png, truncated_h5, h5_group_without_depth_strict,
    unreadable_nyu_labeled, colmap_without_images_bin, corrupt_texture_image, corrupt_mesh_asset, truncated_blend,
    annotation_not_json, bad_annotation_among_good_ones,
]
NEEDS_BPY = {corrupt_texture_image, corrupt_mesh_asset, truncated_blend, annotation_not_json,
             bad_annotation_among_good_ones}
SLOW = {bad_annotation_among_good_ones}  # renders the good scenes

def _params():
    for case in CASES:
        marks = []
        if case in NEEDS_BPY:
            marks = [pytest.mark.blender, pytest.mark.skipif(importlib.util.find_spec("bpy") is None, reason="needs bpy")]
        if case in SLOW:
            marks.append(pytest.mark.slow)
        yield pytest.param(case, id=case.__name__, marks=marks)


@pytest.mark.parametrize("case", list(_params()))
def test_bad_input(case, inputs, tmp_path):
    argv, expected, needle = case(inputs, tmp_path)
    try:
        status, out, err = _run(argv)
        if case is full_disk:  # nothing half-written stays behind
            assert not leftovers(tmp_path / "tiny" / "out")
    finally:
        if case is full_disk:
            subprocess.run(["umount", str(tmp_path / "tiny")], check=False)
    if expected == "error":
        lines = err.strip().splitlines()
        assert status == 2 and len(lines) == 1 and lines[0].startswith("demon-data: error: "), (status, err[-2000:])
        assert needle in lines[0], lines[0]
    elif expected == "skip":
        assert status == 0, (status, err[-2000:])
        counters = json.loads((Path(argv[argv.index("--out") + 1]) / "manifest.json").read_text())["counters"]
        assert any(needle in key and value >= 1 for key, value in counters.items()), counters
    elif expected == "reported":
        assert status == 0 and needle in out, (status, out[-2000:])
    else:
        assert status == 1 and needle in out + err, (status, out[-2000:])


@pytest.mark.parametrize("command", ["stats", "export-h5"])
def test_corrupt_depth_exr_in_shard_prints_only_our_line(command, inputs, tmp_path, capfd):
    """A truncated depth EXR: OpenEXR's own messages (its C core writes to file descriptor 2,
    its binding to stdout) stay off the terminal; the one line names shard, key and member."""
    shards = _copy(inputs, tmp_path, "shards")
    shard = _first(shards, "*.tar")
    _garble_member(shard, ".depth1.exr", lambda data: data[: len(data) // 2])
    argv = [command, str(shards)] + (["--out", str(tmp_path / "x.h5")] if command == "export-h5" else [])
    status = main([*argv, "--quiet"])
    out, err = capfd.readouterr()
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1 and lines[0].startswith("demon-data: error: "), err
    assert shard.name in lines[0] and "depth1.exr" in lines[0] and "corrupt EXR" in lines[0]
    assert "EXR_ERR" not in out and "Warning" not in out


def test_an_os_error_no_command_expected_is_one_line_naming_its_file(monkeypatch, capsys):
    import errno

    from demon_data.commands import synth

    def full_disk(args):
        raise OSError(errno.ENOSPC, "No space left on device", "/data/out/synth-train-000003.tar")

    monkeypatch.setattr(synth, "run", full_disk)
    assert main(["synth", "--n", "1", "--out", "/data/out"]) == 2
    assert capsys.readouterr().err.splitlines() == [
        "demon-data: error: /data/out/synth-train-000003.tar: No space left on device"]
