"""The multi-view torch datasets of docs/reading.md run on synth --views shards and agree with the samples."""

import re
from pathlib import Path

import numpy as np
import pytest

from conftest import run_cli
from demon_data.shards.reader import iter_samples

PAGE = Path(__file__).resolve().parents[1] / "docs" / "reading.md"


@pytest.fixture(scope="module")
def recipes():
    text = PAGE.read_text()
    section = text[text.index("## Multi-view samples in torch"):]
    namespace: dict = {}
    for block in re.findall(r"```python\n(.*?)```", section, re.S):
        exec(compile(block, str(PAGE), "exec"), namespace)
    return namespace


@pytest.fixture(scope="module")
def three_views(tmp_path_factory):
    out = tmp_path_factory.mktemp("recipes") / "three"
    assert run_cli("synth", "--n", 2, "--out", out, "--seed", 5, "--size", "64x48", "--pairs-per-scene", 2,
                   "--views", 3, "--depth-all", "--workers", 0, "--quiet") == 0
    return out


def _relative(sample, number):
    pair = sample.pair(number)
    return pair.motion().R, pair.motion().t


def test_the_robustmvd_style_dataset_gives_poses_relative_to_the_key_view(recipes, three_views):
    items = list(recipes["MultiViewDepth"](str(three_views), size=(32, 24), scale=(1.0, 1.0)))
    samples = list(iter_samples(str(three_views)))
    assert len(items) == 2
    for item, sample in zip(items, samples):
        assert len(item["images"]) == 3 and item["images"][0].shape == (3, 24, 32) and item["keyview_idx"] == 0
        assert np.allclose(item["poses"][0], np.eye(4), atol=1e-5)
        for number in (2, 3):
            r, t = _relative(sample, number)  # cropping changes K, never the poses
            assert np.allclose(item["poses"][number - 1][:3, :3], r, atol=1e-5)
            assert np.allclose(item["poses"][number - 1][:3, 3], t, atol=1e-5)
        depth = item["depth"][0]
        assert depth.shape == (24, 32) and np.isfinite(depth).all()
        assert np.allclose(item["invdepth"][0][depth > 0], 1 / depth[depth > 0])


def test_the_dust3r_style_dataset_pairs_the_key_view_with_each_source(recipes, three_views):
    pairs = list(recipes["ViewPairs"](str(three_views), size=(32, 24)))
    samples = list(iter_samples(str(three_views)))
    assert len(pairs) == 4
    for (first, second), sample, number in zip(pairs, np.repeat(samples, 2), (2, 3, 2, 3)):
        # camera-to-world poses: the motion between them is the sample's key-to-source motion
        motion = np.linalg.inv(second["camera_pose"]) @ first["camera_pose"]
        r, t = _relative(sample, number)
        assert np.allclose(motion[:3, :3], r, atol=1e-5) and np.allclose(motion[:3, 3], t, atol=1e-4)
        for view in (first, second):
            assert view["img"].shape == (3, 24, 32) and -1 <= view["img"].min() and view["img"].max() <= 1
            assert np.array_equal(view["valid_mask"], view["depthmap"] > 0)
