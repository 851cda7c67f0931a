"""Scene records of ``render-scenes11 --scene-views K``: one per procedural scene, its cameras
drawn and checked as an N-view sample's, each rendered once, every ordered pair measured;
read back, verified, against warping by the rendered depth; bad input; determinism and
resumption."""

import json

import numpy as np
import pytest

from conftest import run_cli
from demon_data.shards.reader import iter_pair_samples, iter_samples
from faults import SMALL, kill_at_point, same_output
from test_scene_records import _project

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
        record = sample.scene_record
        off = ~np.eye(count, dtype=bool)
        for name in ("covisibility", "visibility", "baseline", "rotation"):
            assert np.isfinite(record.matrices[name][off]).all(), name
        assert np.isnan(record.matrices["pose_correction"]).all()
        assert (record.matrices["visibility"][off] >= record.matrices["covisibility"][off] - 1e-9).all()
        # the key camera's sources passed the sampler's visibility check against it
        assert (record.matrices["covisibility"][0, 1:] >= 0.5 - 0.02).all()
        kept = record.matrices["covisibility"] >= 0.5
        assert all(record.verdict[i][j] == ("kept" if kept[i, j] else "low visibility")
                   for i in range(count) for j in range(count) if i != j)
    pairs = list(iter_pair_samples(str(scenes)))
    assert len(pairs) == sum(row.count("kept") for sample in samples for row in sample.scene_record.verdict)


def _hidden(u, v, z, depth2):
    """Points hidden in view 2: all four pixel centres around them nearer than 0.98 z (sky never hides)."""
    seen = np.where(np.isfinite(depth2) & (depth2 > 0), depth2, np.inf)
    height, width = depth2.shape
    farthest = np.full(z.shape, -np.inf)
    for dx in (0, 1):
        for dy in (0, 1):
            column = np.clip(np.floor(np.nan_to_num(u - 0.5)).astype(int) + dx, 0, width - 1)
            row = np.clip(np.floor(np.nan_to_num(v - 0.5)).astype(int) + dy, 0, height - 1)
            farthest = np.maximum(farthest, seen[row, column])
    return farthest < (1 - 0.02) * z


def test_covisibility_agrees_with_warping_by_the_rendered_depth(scenes):
    sample = next(iter_samples(str(scenes)))
    matrix = sample.scene_record.matrices["covisibility"]
    count = len(sample.views)
    for i, j in [(0, 1), (1, 0), (1, count - 1), (count - 1, 0)]:
        first, second = sample.views[i], sample.views[j]
        R12 = second.R @ first.R.T
        t12 = second.t - R12 @ first.t
        depth = np.where(np.isfinite(first.depth), first.depth, 0.0).astype(np.float64)
        u, v, z, inside = _project(depth, first.K, R12, t12, second.K, second.size)
        agree = inside & ~_hidden(u, v, z, second.depth.astype(np.float64))
        assert matrix[i, j] == pytest.approx(agree.sum() / (depth > 0).sum(), abs=1e-3), (i, j)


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
    argv = [str(arg) for arg in ARGV]
    assert run_cli(*argv, "--out", tmp_path / "again") == 0
    assert same_output(scenes, tmp_path / "again")
    killed = tmp_path / "killed"
    assert kill_at_point([*argv, "--out", str(killed)], "shard-rename", 2) != 0
    assert run_cli(*argv, "--out", killed) == 0
    assert same_output(scenes, killed)


def test_rendered_scenes_are_indexed_and_rebuilt_from_their_options(scenes, tmp_path, capsys):
    assert run_cli("index", scenes, "--out", tmp_path / "scenes.jsonl", "--quiet") == 0
    assert run_cli("rebuild", tmp_path / "scenes.jsonl", "--out", tmp_path / "rebuilt", *SMALL) == 0
    assert "2 of 2 samples equal to the index" in capsys.readouterr().out
