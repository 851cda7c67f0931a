"""filter-frames on real frames: the TUM key frames (fr3/cabinet, 58 JPEG frames) rewritten as a
per-frame layout with TUM pose lines and as nerfstudio's transforms.json keep the same pairs
as filter-rgbd on the original layout (docs/filter-frames.md quotes the counts)."""

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import run_cli
from demon_data.shards.reader import iter_pair_samples
from demon_data.sources import nerfstudio, tum
from demon_data.sources.frames import camera_to_world

KEYFRAMES = Path(__file__).resolve().parents[1] / ".." / "shared" / "realdata" / "tum-keyframes"
NAME = "rgbd_dataset_freiburg3_cabinet"

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not (KEYFRAMES / NAME).is_dir(),
                                                     reason=f"real TUM key frames not found at {KEYFRAMES / NAME}")]
RUN = ["--workers", "0", "--quiet"]


def per_frame_layout(sequence, folder: Path) -> list[str]:
    """The frames the TUM reader associated, as color/<name>.jpg, depth/<name>.png, poses.txt
    (TUM lines at the image times) and K.txt (OpenCV pixel centres); returns the reader flags."""
    for sub in ("color", "depth"):
        (folder / sub).mkdir(parents=True)
    frames = [frame for frame in sequence.frames if frame.usable]
    lines = []
    for frame in frames:
        shutil.copy(frame.image_path, folder / "color" / f"{frame.name}.jpg")
        shutil.copy(frame.depth_path, folder / "depth" / f"{frame.name}.png")
        pose = camera_to_world(frame.R[None], frame.t[None])[0]
        quaternion = Rotation.from_matrix(pose[:, :3]).as_quat()
        lines.append(" ".join([f"{frame.timestamp:.6f}", *(f"{v:.12g}" for v in (*pose[:, 3], *quaternion))]))
    (folder / "poses.txt").write_text("\n".join(lines) + "\n")
    K = sequence.K.copy()
    K[:2, 2] -= 0.5
    np.savetxt(folder / "K.txt", K)
    return ["--poses", "poses.txt", "--intrinsics", "K.txt", "--depth-scale", 5000]


def transforms_layout(sequence, folder: Path) -> list[str]:
    """The same frames as nerfstudio's transforms.json (OpenGL axes, 1/5000 m per depth unit)."""
    images = folder / "images"
    images.mkdir(parents=True)
    entries = []
    for frame in (frame for frame in sequence.frames if frame.usable):
        shutil.copy(frame.image_path, images / f"{frame.name}.jpg")
        shutil.copy(frame.depth_path, images / f"{frame.name}.depth.png")
        pose = np.vstack([camera_to_world(frame.R[None], frame.t[None])[0], [0, 0, 0, 1]]) @ nerfstudio.GL_TO_CV
        entries.append({"file_path": f"images/{frame.name}.jpg", "depth_file_path": f"images/{frame.name}.depth.png",
                        "transform_matrix": pose.tolist()})
    K = sequence.K
    (folder / "transforms.json").write_text(json.dumps({
        "fl_x": K[0, 0], "fl_y": K[1, 1], "cx": K[0, 2], "cy": K[1, 2], "w": sequence.size[0], "h": sequence.size[1],
        "depth_unit_scale_factor": 1 / 5000, "frames": entries}))
    return ["--transforms", "transforms.json"]


def kept(out: Path) -> tuple[int, set]:
    counters = json.loads((out / "manifest.json").read_text())["counters"]
    return counters["candidates"], {sample.frames for sample in iter_pair_samples(str(out))}


def test_filter_frames_keeps_what_filter_rgbd_keeps_on_real_key_frames(tmp_path, capsys):
    sequence = tum.read_sequence(str(KEYFRAMES), NAME)
    assert run_cli("filter-rgbd", "--root", KEYFRAMES, "--out", tmp_path / "rgbd", *RUN) == 0
    candidates, pairs = kept(tmp_path / "rgbd")
    assert pairs
    flags = per_frame_layout(sequence, tmp_path / "per-frame")
    assert run_cli("filter-frames", "--root", tmp_path / "per-frame", *flags, "--out", tmp_path / "frames", *RUN) == 0
    assert "poses: camera-to-world (TUM's pose lines" in capsys.readouterr().out
    assert kept(tmp_path / "frames") == (candidates, pairs)
    flags = transforms_layout(sequence, tmp_path / "nerfstudio")
    assert run_cli("filter-frames", "--root", tmp_path / "nerfstudio", *flags, "--out", tmp_path / "ns", *RUN) == 0
    printed = capsys.readouterr().out
    assert "frame times: none in the layout" in printed
    assert kept(tmp_path / "ns") == (candidates, pairs)
    print(f"tum-keyframes: {candidates} candidates, {len(pairs)} pairs kept by filter-rgbd and both "
          f"filter-frames layouts", file=os.sys.stderr)
