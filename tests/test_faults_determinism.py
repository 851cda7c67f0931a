"""Every writer: two runs with the same seed, on one and on two worker processes, give
byte-identical shards and the same manifest entries."""

import importlib.util

import pytest

from conftest import run_cli
from faults import make_inputs, same_output, tars
from test_nyu_select import nyu_files  # noqa: F401  (fixture)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    return make_inputs(tmp_path_factory.mktemp("inputs"))


def _synth(inputs, tmp_path, request):
    return ["synth", "--n", 12, "--seed", 4, "--size", "64x48", "--pairs-per-scene", 2, "--samples-per-shard", 4]


def _render_scenes11(inputs, tmp_path, request):
    if importlib.util.find_spec("bpy") is None:
        pytest.skip("needs bpy")
    return ["render-scenes11", "--n", 4, "--seed", 8, "--size", "64x48", "--samples", 2, "--pairs-per-scene", 2,
            "--samples-per-shard", 2]


def _render_blendswap(inputs, tmp_path, request):
    if importlib.util.find_spec("bpy") is None:
        pytest.skip("needs bpy")
    scenes = tmp_path / "scenes"
    assert run_cli("make-demo-scenes", "--out", scenes, "--rooms", "kitchen", "--quiet") == 0
    return ["render-blendswap", "--scenes", scenes, "--annotations", scenes / "annotations", "--n", 2,
            "--pairs-per-scene", 2, "--pairs-per-unit", 1, "--samples-per-shard", 1, "--size", "64x48",
            "--samples", 1, "--seed", 3]


def _filter_sun3d(inputs, tmp_path, request):
    return ["filter-sun3d", "--root", inputs / "sun3d", "--size", "64x48", "--stride", 3, "--window", 8, "--seed", 1]


def _filter_rgbd(inputs, tmp_path, request):
    return ["filter-rgbd", "--root", inputs / "tum", "--size", "64x48", "--stride", 3, "--window", 8, "--seed", 1]


def _import_h5(inputs, tmp_path, request):
    return ["import-h5", inputs / "sun3d_train.h5", inputs / "rgbd_train.h5", "--samples-per-shard", 32]


def _select_nyu(inputs, tmp_path, request):
    files = request.getfixturevalue("nyu_files")
    return ["select-nyu", "--labeled", files["labeled"], "--raw", files["raw"], "--samples-per-shard", 1]


def _filter_colmap(inputs, tmp_path, request):
    from test_colmap_filter import write_reconstruction

    dense, *_ = write_reconstruction(tmp_path / "colmap")
    return ["filter-colmap", "--model", dense / "sparse", "--images", dense / "images", "--depth",
            dense / "stereo" / "depth_maps", "--size", "64x48"]


WRITERS = [_synth, _render_scenes11, _render_blendswap, _filter_sun3d, _filter_rgbd, _import_h5, _select_nyu, _filter_colmap]
SINGLE_UNIT = {_filter_colmap}  # the test reconstruction is one camera group, one unit


@pytest.mark.parametrize("writer", WRITERS, ids=lambda writer: writer.__name__.strip("_").replace("_", "-"))
def test_one_and_two_workers_write_identical_shards(writer, inputs, tmp_path, request):
    argv = [*writer(inputs, tmp_path, request), "--quiet"]
    assert run_cli(*argv, "--out", tmp_path / "one", "--workers", 1) == 0
    assert run_cli(*argv, "--out", tmp_path / "two", "--workers", 2) == 0
    assert len(list(tars(tmp_path / "one"))) >= (1 if writer in SINGLE_UNIT else 2), "too few shards"
    assert same_output(tmp_path / "one", tmp_path / "two")
