"""Scene records of ``render-blendswap --scene-views K``: one per block of the demo kitchen, its
cameras drawn and checked as an N-view sample's, each rendered once, every ordered pair
measured; read back, verified, against warping by the rendered depth; bad input; determinism
and resumption."""

import pytest

from conftest import run_cli
from demon_data.shards.reader import iter_samples
from faults import SMALL, rerun_and_resume_give
from rendered_scene_checks import check_covisibility_by_warping, check_record_matrices

pytest.importorskip("bpy")
pytestmark = [pytest.mark.blender, pytest.mark.usefixtures("one_torch_thread")]

VIEWS = 3  # more than a pair: six ordered pairs, four distinct ones in the warping check


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    assert run_cli("make-demo-scenes", "--out", out, "--rooms", "kitchen", "--quiet") == 0
    return out


def _argv(demo, *options):
    return ["render-blendswap", "--scenes", demo, "--annotations", demo / "annotations", "--size", "64x48",
            "--samples", 1, "--seed", 3, *options, *SMALL]


@pytest.fixture(scope="module")
def argv(demo):
    return [str(arg) for arg in _argv(demo, "--n", 2, "--scene-views", VIEWS, "--samples-per-shard", 1)]


@pytest.fixture(scope="module")
def scenes(argv, tmp_path_factory):
    out = tmp_path_factory.mktemp("blendswap") / "out"
    assert run_cli(*argv, "--out", out) == 0
    return out


@pytest.mark.slow
def test_one_scene_record_per_block_with_every_view_and_pair(scenes):
    samples = list(iter_samples(str(scenes)))
    assert [sample.scene for sample in samples] == ["kitchen", "kitchen"]
    assert run_cli("verify", scenes, "--quiet") == 0
    for index, sample in enumerate(samples):
        count = len(sample.views)
        assert 2 <= count <= VIEWS and sample.frames == tuple(f"{index:04d}_{n:02d}" for n in range(count))
        assert all(view.depth is not None for view in sample.views) and sample.metric_scale is True
        check_record_matrices(sample, 0.05)  # the sampler checks visibility on 64 x 48 ray casts


def test_covisibility_agrees_with_warping_by_the_rendered_depth(scenes):
    for sample in iter_samples(str(scenes)):
        check_covisibility_by_warping(sample)


def test_bad_scene_options_are_one_line(demo, tmp_path, capsys):
    out = tmp_path / "o"
    for bad in ("1", "33"):
        with pytest.raises(SystemExit) as stop:
            run_cli(*_argv(demo, "--n", 1, "--scene-views", bad, "--out", out))
        assert stop.value.code == 2 and "--scene-views" in capsys.readouterr().err
    for option in (["--views", 3], ["--pairs-per-scene", 2]):
        assert run_cli(*_argv(demo, "--n", 1, "--scene-views", 4, *option, "--out", out)) == 2
        assert f"leave out {option[0]}" in capsys.readouterr().err
    assert run_cli(*_argv(demo, "--scene-views", 4, "--out", out)) == 2
    assert "give --n" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.slow
def test_scene_renders_are_byte_identical_and_resume_after_a_kill(scenes, argv, tmp_path):
    rerun_and_resume_give(scenes, argv, tmp_path)


@pytest.mark.slow
def test_rendered_scenes_are_indexed_and_rebuilt_from_their_options(scenes, demo, tmp_path, capsys):
    assert run_cli("index", scenes, "--out", tmp_path / "scenes.jsonl", "--quiet") == 0
    assert run_cli("rebuild", tmp_path / "scenes.jsonl", "--root", demo, "--out", tmp_path / "rebuilt", *SMALL) == 0
    assert "2 of 2 samples equal to the index" in capsys.readouterr().out
