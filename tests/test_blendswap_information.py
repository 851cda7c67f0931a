"""The information check of rendered views, against made images and real frames."""

import numpy as np
import pytest
from PIL import Image

from realdata import TUM_SEQUENCE, needs_real_tum

from demon_data.blendswap.information import information, information_rejection

REAL = TUM_SEQUENCE / "rgb"


def _texture(rng, shape=(192, 256)):
    noise = rng.uniform(0, 255, (shape[0] // 8, shape[1] // 8, 3))
    return np.asarray(Image.fromarray(noise.astype(np.uint8)).resize(shape[::-1], Image.BILINEAR))


def test_black_white_and_flat_views_are_rejected():
    rng = np.random.default_rng(0)
    textured = _texture(rng)
    assert information_rejection(textured) is None
    dark = (textured * 0.02).astype(np.uint8)  # a corner the lamps do not reach
    assert information_rejection(dark) == "clipped_view"
    white = np.full_like(textured, 252)
    white[:40] = textured[:40]
    assert information_rejection(white) == "clipped_view"
    wall = np.full_like(textured, 128) + rng.integers(0, 2, textured.shape, dtype=np.uint8)  # flat, barely noisy
    assert information(wall)["clipped"] == 0 and information_rejection(wall) == "flat_view"


@needs_real_tum
def test_real_frames_pass():
    files = sorted(REAL.glob("*.png"))[::40]
    assert files
    for file in files:
        image = np.asarray(Image.open(file).convert("RGB").resize((256, 192), Image.BILINEAR))
        assert information_rejection(image) is None, file.name
