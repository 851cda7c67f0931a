"""Scene records of ``render-scenes11 --scene-views K``: one per procedural scene, its cameras
drawn and checked as an N-view sample's, each rendered once, every ordered pair measured;
read back, verified, against warping by the rendered depth; bad input; determinism and
resumption."""

import json

import numpy as np
import pytest

from conftest import run_cli
from demon_data.shards.reader import iter_pair_samples, iter_samples
from faults import SMALL, rerun_and_resume_give
from rendered_scene_checks import check_covisibility_by_warping, check_record_matrices

pytest.importorskip("bpy")
pytestmark = [pytest.mark.blender, pytest.mark.usefixtures("one_torch_thread")]

ARGV = ["render-scenes11", "--n", 2, "--seed", 8, "--size", "64x48", "--samples", 2, "--scene-views", 6,
        "--samples-per-shard", 1, *SMALL]


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    out = tmp_path_factory.mktemp("scenes11") / "out"
    assert run_cli(*ARGV, "--out", out) == 0
    return out


def test_one_scene_record_per_scene_with_every_view_and_pair(scenes):
    samples = list(iter_samples(str(scenes)))
    assert [sample.scene for sample in samples] == ["000000", "000001"]
    assert run_cli("verify", scenes, "--quiet") == 0
    for sample in samples:
        count = len(sample.views)
        assert 2 <= count <= 6 and sample.frames == tuple(f"{n:02d}" for n in range(count))
        assert all(view.depth is not None for view in sample.views) and sample.metric_scale is False
        check_record_matrices(sample, 0.02)  # the key camera's sources passed the sampler's visibility check
    pairs = list(iter_pair_samples(str(scenes)))
    assert len(pairs) == sum(row.count("kept") for sample in samples for row in sample.scene_record.verdict)


def test_covisibility_agrees_with_warping_by_the_rendered_depth(scenes):
    check_covisibility_by_warping(next(iter_samples(str(scenes))))


def test_each_scene_is_one_kept_sample_draw_of_its_cameras(scenes, tmp_path):
    record = tmp_path / "decisions.jsonl"
    assert run_cli(*ARGV, "--out", tmp_path / "out", "--decisions", record) == 0
    lines = [json.loads(line) for line in record.read_text().splitlines()]
    kept = [line for line in lines if line["decision"] == "kept"]
    views = [len(sample.views) for sample in iter_samples(str(scenes))]
    assert [len(line["cameras"]) for line in kept] == views
    for line, sample in zip(kept, iter_samples(str(scenes))):
        np.testing.assert_allclose(line["cameras"][0]["R"], sample.views[0].R, atol=1e-9)


def test_bad_scene_options_are_one_line(tmp_path, capsys):
    for bad in ("1", "33"):
        with pytest.raises(SystemExit) as stop:
            run_cli("render-scenes11", "--n", 1, "--scene-views", bad, "--out", tmp_path / "o")
        assert stop.value.code == 2 and "--scene-views" in capsys.readouterr().err
    for option in (["--views", 3], ["--pairs-per-scene", 2]):
        assert run_cli("render-scenes11", "--n", 1, "--scene-views", 4, *option, "--out", tmp_path / "o") == 2
        assert f"leave out {option[0]}" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_scene_renders_are_byte_identical_and_resume_after_a_kill(scenes, tmp_path):
    rerun_and_resume_give(scenes, [str(arg) for arg in ARGV], tmp_path)


def test_rendered_scenes_are_indexed_and_rebuilt_from_their_options(scenes, tmp_path, capsys):
    assert run_cli("index", scenes, "--out", tmp_path / "scenes.jsonl", "--quiet") == 0
    assert run_cli("rebuild", tmp_path / "scenes.jsonl", "--out", tmp_path / "rebuilt", *SMALL) == 0
    assert "2 of 2 samples equal to the index" in capsys.readouterr().out
