"""Where the tests find the real TUM RGB-D frames (fr1/rpy, 200 frames), and the skip that
says so where they are absent: ``../shared/realdata/tum`` beside the repository, or the
folder named by ``DEMON_DATA_REAL_TUM``."""

import os
from pathlib import Path

import pytest

TUM_ROOT = Path(os.environ.get("DEMON_DATA_REAL_TUM",
                               Path(__file__).resolve().parents[1] / ".." / "shared" / "realdata" / "tum"))
TUM_NAME = "rgbd_dataset_freiburg1_rpy"
TUM_SEQUENCE = TUM_ROOT / TUM_NAME

needs_real_tum = pytest.mark.skipif(
    not TUM_SEQUENCE.is_dir(),
    reason=f"real TUM frames not found at {TUM_SEQUENCE} (set DEMON_DATA_REAL_TUM to the folder holding it)")

#: Each real recording of ``../shared/realdata`` (TUM's layout) as a test parameter, skipped
#: where absent: fr1/rpy, its fast turns, fr3/cabinet's key frames.
REAL_RECORDINGS = [
    pytest.param(folder, id=folder.name, marks=pytest.mark.skipif(
        not any(folder.glob("*/rgb.txt")), reason=f"real recording not found at {folder}"))
    for folder in (TUM_ROOT.parent / name for name in ("tum", "tum-fast", "tum-keyframes"))]


def first_frames(root: Path, count: int, out: Path) -> Path:
    """A copy of the TUM-layout recording ``root`` holding its first ``count`` colour frames
    (``rgb.txt`` cut, every other file linked), for tests whose point is not the length."""
    for sequence in root.iterdir():
        if not (sequence / "rgb.txt").is_file():
            continue
        copy = out / sequence.name
        copy.mkdir(parents=True)
        for entry in sequence.iterdir():
            if entry.name != "rgb.txt":
                (copy / entry.name).symlink_to(entry.resolve())
        lines = (sequence / "rgb.txt").read_text().splitlines()
        header = [line for line in lines if line.startswith("#")]
        frames = [line for line in lines if line.strip() and not line.startswith("#")][:count]
        (copy / "rgb.txt").write_text("\n".join([*header, *frames]) + "\n")
    return out
