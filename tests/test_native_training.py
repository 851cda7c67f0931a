"""Training from views stored at their own resolution gives the arrays of shards written at
the network's size: the real TUM frames filtered with --size native and with --size 256x192."""

import numpy as np
import pytest

from conftest import run_cli
from demon_data.shards.reader import iter_pair_samples
from demon_model import data
from pair_samples import pair_fields
from realdata import TUM_ROOT, needs_real_tum


@pytest.mark.slow
@needs_real_tum
def test_native_tum_shards_train_like_shards_written_at_256x192(tmp_path):
    common = ["filter-rgbd", "--root", TUM_ROOT, "--stride", 40, "--max-pose-correction", "off", "--workers", 0,
              "--quiet"]
    assert run_cli(*common, "--size", "native", "--out", tmp_path / "native") == 0
    assert run_cli(*common, "--size", "256x192", "--out", tmp_path / "small") == 0
    native, small = list(iter_pair_samples(str(tmp_path / "native"))), list(iter_pair_samples(str(tmp_path / "small")))
    assert len(native) == len(small) >= 3 and native[0].views[0].image.shape == (480, 640, 3)
    assert not np.allclose(native[0].views[0].K, small[0].views[0].K)  # the camera's own K
    for stored, written in zip(native, small, strict=True):
        read = data.to_size(stored, (256, 192))  # what the loader gives the network
        assert read["key"] == written.key
        # the same resampling, once when writing and once when reading: no interpolation error at all
        for name in ("image1", "image2", "depth1"):
            assert np.array_equal(read[name], pair_fields(written)[name]), name
        for name in ("K", "R", "t"):
            assert np.allclose(read[name], pair_fields(written)[name], rtol=0, atol=1e-12), name
