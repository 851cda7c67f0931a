"""index and rebuild: a pair index names each sample's source files relative to the source,
and rebuild makes the same samples (images, depth, K, motion) from a copy of the sources;
a changed source file is named and skipped, or refused with --strict; generated sets are
re-rendered unit by unit."""

import importlib.util
import json
import shutil

import numpy as np
import pytest

from conftest import run_cli
from demon_data.shards.reader import iter_pair_samples
from faults import SMALL, make_inputs
from pair_samples import pair_fields
from realdata import TUM_ROOT, needs_real_tum


def same_samples(a, b):
    """The samples of two sets, by key: equal images, depth, K and motion (compared as arrays)."""
    first = {sample.key: sample for sample in iter_pair_samples(str(a))}
    second = {sample.key: sample for sample in iter_pair_samples(str(b))}
    assert sorted(first) == sorted(second) and first
    for key, sample in first.items():
        other = second[key]
        for name in ("image1", "image2", "depth1", "K", "R", "t"):
            np.testing.assert_array_equal(pair_fields(sample)[name], pair_fields(other)[name], err_msg=f"{key} {name}")
        assert sample.frames == other.frames and sample.scores == other.scores
    return len(first)


def index_of(directory, out):
    assert run_cli("index", directory, "--out", out, "--quiet") == 0
    return [json.loads(line) for line in out.read_text().splitlines()]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    return make_inputs(tmp_path_factory.mktemp("inputs"))


@pytest.fixture(scope="module")
def rgbd_set(inputs, tmp_path_factory):
    out = tmp_path_factory.mktemp("rgbd") / "set"
    assert run_cli("filter-rgbd", "--root", inputs / "tum", "--size", "64x48", "--stride", 3, "--window", 8,
                   "--out", out, *SMALL) == 0
    return out


def test_video_index_names_sources_relative_to_the_root(inputs, rgbd_set, tmp_path):
    lines = index_of(rgbd_set, tmp_path / "pairs.jsonl")
    assert len(lines) == len(list(iter_pair_samples(str(rgbd_set))))
    assert str(inputs) not in (tmp_path / "pairs.jsonl").read_text()  # nothing of the writer's machine
    for line in lines:
        assert (inputs / "tum" / line["sequence"]).is_dir()
        files = line["source_files"]
        assert f"{line['sequence']}/groundtruth.txt" in files["sequence"]
        assert all(len(view) == 2 for view in (files["view1"], files["view2"]))  # image and depth


def test_rebuild_from_a_copy_makes_the_same_samples(inputs, rgbd_set, tmp_path, capsys):
    copy = tmp_path / "my-tum"
    shutil.copytree(inputs / "tum", copy)
    index_of(rgbd_set, tmp_path / "pairs.jsonl")
    assert run_cli("rebuild", tmp_path / "pairs.jsonl", "--root", copy, "--out", tmp_path / "again", *SMALL) == 0
    count = same_samples(rgbd_set, tmp_path / "again")
    assert f"{count} of {count} samples equal to the index" in capsys.readouterr().out
    assert run_cli("verify", tmp_path / "again", "--quiet") == 0


def test_a_changed_source_file_is_named_and_skipped_or_refused(inputs, rgbd_set, tmp_path, capsys):
    copy = tmp_path / "my-tum"
    shutil.copytree(inputs / "tum", copy)
    lines = index_of(rgbd_set, tmp_path / "pairs.jsonl")
    changed = sorted(lines[0]["source_files"]["view1"])[0]
    (copy / changed).write_bytes((copy / changed).read_bytes() + b"\0")
    users = [line["key"] for line in lines if any(changed in view for view in line["source_files"].values())]
    capsys.readouterr()
    assert run_cli("rebuild", tmp_path / "pairs.jsonl", "--root", copy, "--out", tmp_path / "again", *SMALL) == 0
    out = capsys.readouterr().out
    assert f"skipped {len(users)} sample" in out and str(copy / changed) in out
    rebuilt = {sample.key for sample in iter_pair_samples(str(tmp_path / "again"))}
    assert rebuilt == {line["key"] for line in lines} - set(users)
    assert run_cli("rebuild", tmp_path / "pairs.jsonl", "--root", copy, "--out", tmp_path / "strict", "--strict",
                   *SMALL) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and str(copy / changed) in err


def test_synth_is_re_rendered_whole_or_by_subset(tmp_path):
    assert run_cli("synth", "--n", 6, "--seed", 3, "--size", "32x24", "--pairs-per-scene", 2, "--out",
                   tmp_path / "set", *SMALL) == 0
    lines = index_of(tmp_path / "set", tmp_path / "pairs.jsonl")
    assert {line["unit"] for line in lines} == {0, 1, 2} and all(line["params"]["seed"] == 3 for line in lines)
    assert run_cli("rebuild", tmp_path / "pairs.jsonl", "--out", tmp_path / "again", *SMALL) == 0
    assert same_samples(tmp_path / "set", tmp_path / "again") == 6
    subset = [line for line in lines if line["unit"] == 1][:1]
    (tmp_path / "subset.jsonl").write_text("".join(json.dumps(line) + "\n" for line in subset))
    assert run_cli("rebuild", tmp_path / "subset.jsonl", "--out", tmp_path / "one", *SMALL) == 0
    assert [sample.key for sample in iter_pair_samples(str(tmp_path / "one"))] == [subset[0]["key"]]


@pytest.mark.slow
@pytest.mark.parametrize("writer", ["render-scenes11", "render-blendswap"])
def test_a_rendered_subset_is_re_rendered_from_a_copy_of_its_scenes(writer, tmp_path, capsys):
    if importlib.util.find_spec("bpy") is None:
        pytest.skip("needs bpy")
    common = ["--size", "64x48", "--samples", 1, "--n", 4, "--pairs-per-scene", 2, "--samples-per-shard", 2]
    if writer == "render-blendswap":
        scenes = tmp_path / "mine" / "scenes"
        assert run_cli("make-demo-scenes", "--out", scenes, "--rooms", "kitchen", "--quiet") == 0
        common += ["--scenes", scenes, "--annotations", scenes / "annotations", "--pairs-per-unit", 2]
    assert run_cli(writer, *common, "--out", tmp_path / "set", *SMALL) == 0
    lines = index_of(tmp_path / "set", tmp_path / "pairs.jsonl")
    assert str(tmp_path) not in (tmp_path / "pairs.jsonl").read_text()
    (tmp_path / "one.jsonl").write_text(json.dumps(lines[-1]) + "\n")
    root = []
    if writer == "render-blendswap":  # the receiver's copy of the scenes, elsewhere
        shutil.copytree(tmp_path / "mine", tmp_path / "theirs")
        shutil.rmtree(tmp_path / "mine")
        root = ["--root", tmp_path / "theirs" / "scenes"]  # the folder holding the scenes, as --scenes did
    capsys.readouterr()
    assert run_cli("rebuild", tmp_path / "one.jsonl", *root, "--out", tmp_path / "again", *SMALL) == 0
    assert "1 of 1 samples equal to the index" in capsys.readouterr().out
    assert [sample.key for sample in iter_pair_samples(str(tmp_path / "again"))] == [lines[-1]["key"]]


def test_a_broken_index_line_is_a_one_line_error_naming_it(tmp_path, capsys):
    (tmp_path / "pairs.jsonl").write_text('{"key": "a", "writer": "synth"}\nnot json\n')
    assert run_cli("rebuild", tmp_path / "pairs.jsonl", "--out", tmp_path / "o", *SMALL) == 2
    assert f"{tmp_path / 'pairs.jsonl'}:2: not a JSON line" in capsys.readouterr().err


@needs_real_tum
@pytest.mark.slow
def test_real_frames_index_then_rebuild_from_a_copy_give_the_same_samples(tmp_path, capsys):
    assert run_cli("filter-rgbd", "--root", TUM_ROOT, "--size", "64x48", "--out", tmp_path / "set", *SMALL) == 0
    copy = tmp_path / "copy"
    shutil.copytree(TUM_ROOT, copy)
    index_of(tmp_path / "set", tmp_path / "pairs.jsonl")
    assert str(TUM_ROOT.resolve()) not in (tmp_path / "pairs.jsonl").read_text()
    assert run_cli("rebuild", tmp_path / "pairs.jsonl", "--root", copy, "--out", tmp_path / "again", *SMALL) == 0
    count = same_samples(tmp_path / "set", tmp_path / "again")
    assert count >= 10 and f"{count} of {count} samples equal to the index" in capsys.readouterr().out


def test_n_view_video_samples_are_rebuilt_with_every_view(inputs, tmp_path, capsys):
    from demon_data.shards.reader import iter_samples

    views = tmp_path / "views"
    assert run_cli("filter-rgbd", "--root", inputs / "tum", "--size", "64x48", "--stride", 3, "--window", 8,
                   "--views", 3, "--depth-all", "--out", views, *SMALL) == 0
    lines = index_of(views, tmp_path / "views.jsonl")
    assert lines and all(len(line["frames"]) == 3 and len(line["view_scores"]) == 2 for line in lines)
    assert all(line["depth_all"] for line in lines)
    copy = tmp_path / "my-tum"
    shutil.copytree(inputs / "tum", copy)
    assert run_cli("rebuild", tmp_path / "views.jsonl", "--root", copy, "--out", tmp_path / "again", *SMALL) == 0
    assert f"{len(lines)} of {len(lines)} samples equal to the index" in capsys.readouterr().out
    first = {s.key: s for s in iter_samples(str(views))}
    for sample in iter_samples(str(tmp_path / "again")):
        original = first[sample.key]
        assert len(sample.views) == 3
        for view, other in zip(sample.views, original.views):
            np.testing.assert_array_equal(view.image, other.image)
            np.testing.assert_array_equal(view.depth, other.depth)
            assert view.frame == other.frame and view.scores == other.scores
