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
