"""``--decisions FILE.jsonl``: a line per candidate a writer judged, with its frames or cameras,
what was measured and the decision; as many lines per reason as the summary counts, the same
shards with and without it, complete after a kill and a resume, the same with a worker pool,
and joined from a job array's tasks."""

import collections
import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from demon_data.cli import main
from demon_data.decision_lines import line_key
from demon_data.executors import decisions as record
from demon_data.sources import posed_frames, scannet, sevenscenes, sun3d, tum
from demon_data.synth import video as synthetic
from faults import kill_at_point, leftovers
from realdata import TUM_ROOT, needs_real_tum

QUIET = ["--quiet"]
VIDEO = ["--size", "64x48", "--stride", "3", "--window", "8", "--seed", "1"]


def lines_of(path: Path) -> list[dict]:
    return [json.loads(text) for text in Path(path).read_text().splitlines()]


def reason_counts(lines: list[dict]) -> dict:
    return dict(collections.Counter(line_key(line) for line in lines))


def counted(out: Path, kept: str) -> dict:
    """The manifest's counters the lines stand for: ``rejected: <reason>`` and ``kept`` (the writer's ``kept`` counter)."""
    counters = json.loads((Path(out) / "manifest.json").read_text())["counters"]
    counts = {key: value for key, value in counters.items() if key.startswith("rejected: ") and value}
    if counters.get(kept):
        counts["kept"] = counters[kept]
    return counts


def shard_hashes(out: Path) -> dict:
    return {path.name: hashlib.sha256(path.read_bytes()).hexdigest() for path in sorted(Path(out).glob("*.tar"))}


def run(*argv) -> int:
    return main([str(item) for item in argv])


def check_record(out: Path, path: Path, kept: str) -> list[dict]:
    """The record's lines, after checking them against the manifest's counters and the schema."""
    lines = lines_of(path)
    assert lines and reason_counts(lines) == counted(out, kept)
    names = list(lines[0]["measurements"]) if "measurements" in lines[0] else None
    for line in lines:
        assert line["schema"] == record.SCHEMA and line["decision"] in ("kept", "rejected")
        assert (line["reason"] is None) == (line["decision"] == "kept")
        if names is not None:
            assert list(line["measurements"]) == names  # every line names every measurement
    return lines


# -- the video filters ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def videos(tmp_path_factory):
    """Two 12-frame synthetic videos in each video source's layout: ``{command: (root, reader flags)}``."""
    base = tmp_path_factory.mktemp("videos")
    K_fr3 = tum.camera_matrix("fr3", (64, 48))
    for seed, name in enumerate(("room", "hall")):
        K, images, depths, R, t = synthetic.video_with_faults(12, (64, 48), seed=seed)
        sun3d.write_sequence(str(base / "sun3d"), f"{name}/take", images, depths, K, R, t)
        sevenscenes.write_sequence(str(base / "7scenes"), f"{name}/seq-01", images, depths, R, t, K=K)
        scannet.write_sequence(str(base / "scannet"), f"scene000{seed}_00", images, depths, R, t, K, K, (64, 48))
        options = posed_frames.write_sequence(str(base / "frames"), name, images, depths, R, t, K)
        K, images, depths, R, t = synthetic.video_with_faults(12, (64, 48), seed=seed + 2, K=K_fr3)
        tum.write_sequence(str(base / "tum"), f"rgbd_dataset_freiburg3_{name}", images, depths, R, t)
    flags = [item for key, value in options.items() for item in (f"--{key.replace('_', '-')}", value)]
    return {"filter-sun3d": (base / "sun3d", []), "filter-rgbd": (base / "tum", []),
            "filter-7scenes": (base / "7scenes", []), "filter-scannet": (base / "scannet", []),
            "filter-frames": (base / "frames" / "room", flags)}


@pytest.fixture(scope="module")
def recorded_run(videos, tmp_path_factory):
    """A video filter's run on its videos with ``--decisions`` (no pool), made once per command
    for the tests that check it or compare another run's record with it: ``command -> (out,
    record)``."""
    runs = {}

    def recorded(command):
        if command not in runs:
            root, flags = videos[command]
            base = tmp_path_factory.mktemp(command)
            out, path = base / "out", base / "decisions.jsonl"
            assert run(command, "--root", root, *flags, *VIDEO, "--workers", "0", *QUIET, "--out", out,
                       "--decisions", path) == 0
            runs[command] = out, path
        return runs[command]

    return recorded


@pytest.mark.parametrize("command", ["filter-sun3d", "filter-rgbd", "filter-7scenes", "filter-scannet",
                                     "filter-frames"])
def test_video_filters_record_every_candidate_as_counted_without_changing_the_shards(videos, recorded_run, command,
                                                                                     tmp_path):
    root, flags = videos[command]
    plain = tmp_path / "plain"
    assert run(command, "--root", root, *flags, *VIDEO, "--workers", "0", *QUIET, "--out", plain) == 0
    recorded, path = recorded_run(command)
    assert shard_hashes(plain) == shard_hashes(recorded) and shard_hashes(plain)
    lines = check_record(recorded, path, "pairs kept")
    assert not list(plain.glob("*.jsonl"))  # nothing recorded without --decisions
    counters = json.loads((recorded / "manifest.json").read_text())["counters"]
    assert len(lines) == counters["candidates"]
    for line in lines:
        assert len(line["frames"]) == 2 and line["sequence"] and line["source"]
        assert line["measurements"]["baseline"] is not None  # the pose stage measures every candidate
    kept = [line for line in lines if line["decision"] == "kept"]
    assert kept and all(line["measurements"]["visibility"] is not None for line in kept)


def test_video_record_keeps_what_was_measured_up_to_the_rejection(videos, tmp_path):
    root, _ = videos["filter-rgbd"]
    path = tmp_path / "decisions.jsonl"
    assert run("filter-rgbd", "--root", root, *VIDEO, "--max-photo-error", "0.0001", "--workers", "0", *QUIET,
               "--out", tmp_path / "out", "--decisions", path) == 0
    lines = check_record(tmp_path / "out", path, "pairs kept")
    by_reason = collections.defaultdict(list)
    for line in lines:
        by_reason[line["reason"]].append(line["measurements"])
    assert by_reason["photo consistency"], reason_counts(lines)
    for measured in by_reason["photo consistency"]:
        assert measured["photo_error"] > 0.0001 and measured["visibility"] is not None
        assert measured.get("pose_correction") is None  # the pose check comes after: none reached it
    for measured in by_reason["baseline"]:
        assert measured["baseline"] < 0.05 and measured["visibility"] is None


def test_worker_pool_records_the_same_lines_in_the_same_order(videos, recorded_run, tmp_path):
    root, _ = videos["filter-sun3d"]
    alone, record = recorded_run("filter-sun3d")
    pooled, path = tmp_path / "out", tmp_path / "decisions.jsonl"
    assert run("filter-sun3d", "--root", root, *VIDEO, "--workers", "2", *QUIET, "--out", pooled,
               "--decisions", path) == 0
    assert path.read_bytes() == record.read_bytes()
    assert shard_hashes(pooled) == shard_hashes(alone)


def test_resume_completes_the_record_also_of_shards_written_without_it(videos, recorded_run, tmp_path):
    root, _ = videos["filter-rgbd"]
    _, whole = recorded_run("filter-rgbd")
    path = tmp_path / "resumed.jsonl"
    argv = ["filter-rgbd", "--root", root, *VIDEO, "--workers", "0", *QUIET]
    out = tmp_path / "out"
    assert run(*argv, "--out", out) == 0  # shards complete, no record
    hashes = shard_hashes(out)
    assert run(*argv, "--out", out, "--decisions", path) == 0
    assert path.read_bytes() == whole.read_bytes() and shard_hashes(out) == hashes
    path.unlink()
    assert run(*argv, "--out", out, "--decisions", path) == 0  # everything complete: joined again
    assert path.read_bytes() == whole.read_bytes()


@pytest.mark.slow
def test_a_killed_run_leaves_no_partial_record_and_its_resume_completes_it(videos, recorded_run, tmp_path):
    root, _ = videos["filter-sun3d"]
    _, whole = recorded_run("filter-sun3d")
    path, out = tmp_path / "decisions.jsonl", tmp_path / "out"
    argv = ["filter-sun3d", "--root", str(root), *VIDEO, "--workers", "0", *QUIET]
    assert kill_at_point([*argv, "--out", str(out), "--decisions", str(path)], "shard-rename", 2) != 0
    assert not path.exists() and len(list(out.glob("*.decisions.jsonl"))) == 2  # the second shard's came first
    assert run(*argv, "--out", out, "--decisions", path) == 0
    assert path.read_bytes() == whole.read_bytes() and not leftovers(out)


def test_job_array_tasks_write_their_parts_and_merge_joins_the_whole(videos, recorded_run, tmp_path):
    root, _ = videos["filter-rgbd"]
    _, whole = recorded_run("filter-rgbd")
    path, out = tmp_path / "decisions.jsonl", tmp_path / "out"
    argv = ["filter-rgbd", "--root", root, *VIDEO, "--workers", "0", *QUIET]
    for task in ("0", "1"):
        assert run(*argv, "--out", out, "--task-index", task, "--num-tasks", "2", "--decisions", path) == 0
    parts = [tmp_path / f"decisions.task-000{task}-of-0002.jsonl" for task in (0, 1)]
    assert b"".join(part.read_bytes() for part in parts) == whole.read_bytes()
    assert not path.exists()
    assert run("merge", out, "--decisions", path) == 0
    assert path.read_bytes() == whole.read_bytes()


def test_released_code_groups_record_each_pair_they_keep(videos, tmp_path):
    root, _ = videos["filter-sun3d"]
    path = tmp_path / "decisions.jsonl"
    assert run("filter-sun3d", "--root", root, "--preset", "released-code", "--sharpness-window", "2", "--size",
               "64x48", "--workers", "0", *QUIET, "--out", tmp_path / "out", "--decisions", path) == 0
    lines = check_record(tmp_path / "out", path, "pairs kept")
    kept = [line for line in lines if line["decision"] == "kept"]
    assert {line.get("tested") for line in kept} >= {None, "untested"}
    assert all("baseline_range" in line for line in lines if "tested" not in line)
    assert all(line["measurements"]["sharpness1"] is not None for line in kept)


def test_filter_colmap_records_the_candidates_without_shared_points(tmp_path):
    from test_colmap_filter import write_reconstruction

    write_reconstruction(tmp_path / "colmap")
    dense = tmp_path / "colmap" / "plane-scene" / "dense"
    argv = ["filter-colmap", "--model", dense / "sparse", "--images", dense / "images", "--depth",
            dense / "stereo" / "depth_maps", "--size", "64x48", "--workers", "0", *QUIET]
    for views in ("2", "3"):
        path = tmp_path / f"decisions-{views}.jsonl"
        assert run(*argv, "--views", views, "--out", tmp_path / f"plain-{views}") == 0
        assert run(*argv, "--views", views, "--out", tmp_path / f"out-{views}", "--decisions", path) == 0
        assert shard_hashes(tmp_path / f"plain-{views}") == shard_hashes(tmp_path / f"out-{views}")
        lines = check_record(tmp_path / f"out-{views}", path, "pairs kept")
        assert all(line["frames"][0].endswith(".JPG") for line in lines)
    shared = [line for line in lines if line["reason"] == "shared points"]
    assert shared and all(line["measurements"]["shared_points"] == 0 for line in shared)
    assert all(line["measurements"]["view_score"] is not None for line in lines if line["decision"] == "kept")


def test_select_nyu_records_each_labeled_frame(tmp_path):
    from test_nyu_select import rgb, texture, write_labeled, write_raw_scene

    frames = [rgb(texture(3), shift) for shift in (-9.0, 0.0, 0.0, 0.5, 0.6, 0.7)]
    names = write_raw_scene(str(tmp_path / "raw" / "bedroom_0001a"), frames)
    height, width = frames[0].shape[:2]
    depths = np.random.default_rng(0).uniform(0.5, 9.0, (2, height, width)).astype(np.float32)
    write_labeled(str(tmp_path / "labeled.mat"), [rgb(texture(5)), rgb(texture(6))], depths, depths,
                  [f"bedroom_0001a/{names[0]}", f"bedroom_0001a/{names[4]}"], ["bedroom_0001"] * 2)
    argv = ["select-nyu", "--labeled", tmp_path / "labeled.mat", "--raw", tmp_path / "raw", "--workers", "0", *QUIET]
    path = tmp_path / "decisions.jsonl"
    assert run(*argv, "--out", tmp_path / "plain") == 0
    assert run(*argv, "--out", tmp_path / "out", "--decisions", path) == 0
    assert shard_hashes(tmp_path / "plain") == shard_hashes(tmp_path / "out")
    lines = check_record(tmp_path / "out", path, "pairs")
    assert [line["labeled_index"] for line in lines] == [1, 2]
    kept = [line for line in lines if line["decision"] == "kept"]
    assert kept and kept[0]["measurements"]["offset"] >= 1 and len(kept[0]["frames"]) == 2


@needs_real_tum
def test_real_tum_frames_record_as_counted(tmp_path):
    path = tmp_path / "decisions.jsonl"
    assert run("filter-rgbd", "--root", TUM_ROOT, "--size", "64x48", "--stride", "4", "--window", "8",
               "--workers", "0", *QUIET, "--out", tmp_path / "out", "--decisions", path) == 0
    lines = check_record(tmp_path / "out", path, "pairs kept")
    judged = [line for line in lines if line["measurements"]["pose_correction"] is not None]
    assert judged and all(line["measurements"]["rotation_sd"] is not None for line in judged)


def test_sidecar_names_and_task_parts():
    assert record.sidecar_name("synth-train-000003.tar") == "synth-train-000003.decisions.jsonl"
    assert record.task_part(Path("a/d.jsonl"), 1, 4) == Path("a/d.task-0001-of-0004.jsonl")
    assert record.task_part(Path("d.jsonl"), 0, 1) == Path("d.jsonl")
    assert record.plain({"x": float("nan"), "y": np.float32(0.5), "z": np.arange(2)}) == {"x": None, "y": 0.5,
                                                                                       "z": [0, 1]}


def test_a_record_missing_for_a_finished_shard_is_refused_by_merge(videos, tmp_path):
    root, _ = videos["filter-rgbd"]
    out = tmp_path / "out"
    for task in ("0", "1"):
        assert run("filter-rgbd", "--root", root, *VIDEO, "--workers", "0", *QUIET, "--out", out,
                   "--task-index", task, "--num-tasks", "2") == 0
    assert run("merge", out, "--decisions", tmp_path / "d.jsonl") == 2
    assert not (tmp_path / "d.jsonl").exists()
    shutil.rmtree(out)


# -- the renderers -------------------------------------------------------------------------------

def check_renderer_record(out: Path, path: Path, views: int) -> list[dict]:
    """A renderer's record: counted like the summary, a kept line per written sample (in order)
    naming every camera, each rejected proposal its cameras."""
    noun = "pairs" if views == 2 else "samples"
    lines = check_record(out, path, noun)
    for line in lines:
        assert line["proposal"] in ("camera", "pair", "source", "sample") and isinstance(line["sample"], int)
        assert all(len(camera["R"]) == 3 and len(camera["t"]) == 3 for camera in line["cameras"])
        if line["decision"] == "kept":
            assert len(line["cameras"]) == views and line["measurements"]["visibility"] >= 0.5
            assert (views > 2) == ("source_measurements" in line)
    return lines


def sample_poses(out: Path) -> list:
    from demon_data.shards.reader import iter_samples

    return [[np.asarray(view.R).tolist() for view in sample.views] for sample in iter_samples(str(out))]


@pytest.mark.parametrize("views", [2, 3])
def test_synth_records_each_camera_proposal(views, tmp_path):
    argv = ["synth", "--n", "8", "--size", "64x48", "--pairs-per-scene", "2", "--samples-per-shard", "4",
            "--views", str(views), "--workers", "0", *QUIET]
    path = tmp_path / "decisions.jsonl"
    assert run(*argv, "--out", tmp_path / "plain") == 0
    assert run(*argv, "--out", tmp_path / "out", "--decisions", path) == 0
    assert shard_hashes(tmp_path / "plain") == shard_hashes(tmp_path / "out")
    lines = check_renderer_record(tmp_path / "out", path, views)
    rejected = [line for line in lines if line["decision"] == "rejected"]
    assert all(line["measurements"] for line in rejected if line["proposal"] != "sample")
    low = [line["measurements"]["visibility"] for line in rejected if line["reason"] == "low visibility"]
    assert (views == 2 or low) and all(value < 0.5 for value in low)
    kept_poses = [[camera["R"] for camera in line["cameras"]] for line in lines if line["decision"] == "kept"]
    assert np.allclose(kept_poses, sample_poses(tmp_path / "out"))


@pytest.mark.slow
def test_scenes11_records_each_camera_proposal(tmp_path):
    argv = ["render-scenes11", "--n", "2", "--seed", "8", "--size", "64x48", "--samples", "1", "--pairs-per-scene",
            "2", "--engine", "workbench", "--min-visible", "0.7", "--workers", "0", *QUIET]
    path = tmp_path / "decisions.jsonl"
    assert run(*argv, "--out", tmp_path / "plain") == 0
    assert run(*argv, "--out", tmp_path / "out", "--decisions", path) == 0
    assert shard_hashes(tmp_path / "plain") == shard_hashes(tmp_path / "out")
    lines = check_renderer_record(tmp_path / "out", path, 2)
    rejected = {line["reason"] for line in lines if line["decision"] == "rejected"}
    assert "low visibility" in rejected, rejected
    kept_poses = [[camera["R"] for camera in line["cameras"]] for line in lines if line["decision"] == "kept"]
    assert np.allclose(kept_poses, sample_poses(tmp_path / "out"))


@pytest.mark.slow
def test_blendswap_records_each_camera_proposal_and_rendered_sample(tmp_path):
    scenes = tmp_path / "scenes"
    assert run("make-demo-scenes", "--out", scenes, "--rooms", "kitchen", "--quiet") == 0
    argv = ["render-blendswap", "--scenes", scenes, "--annotations", scenes / "annotations", "--n", "2",
            "--pairs-per-scene", "2", "--pairs-per-unit", "1", "--size", "64x48", "--samples", "1", "--seed", "3",
            "--clearance", "0.6", "--min-visible", "0.7", "--workers", "0", *QUIET]
    path = tmp_path / "decisions.jsonl"
    assert run(*argv, "--out", tmp_path / "plain") == 0
    assert run(*argv, "--out", tmp_path / "out", "--decisions", path) == 0
    assert shard_hashes(tmp_path / "plain") == shard_hashes(tmp_path / "out")
    lines = check_renderer_record(tmp_path / "out", path, 2)
    assert {line["unit"] for line in lines} == {0, 1}
    rejected = [line for line in lines if line["decision"] == "rejected" and line["proposal"] == "camera"]
    assert all(line["measurements"] or line["reason"] in ("camera excluded", "target excluded") for line in rejected)
    close = [line["measurements"]["clearance"] for line in rejected if line["reason"] == "too close"]
    assert close and max(close) < 0.6
    low = [line["measurements"]["visibility"] for line in lines if line["reason"] == "low visibility"]
    assert low and max(low) < 0.7
    kept_poses = [[camera["R"] for camera in line["cameras"]] for line in lines if line["decision"] == "kept"]
    assert np.allclose(kept_poses, sample_poses(tmp_path / "out"))


def test_a_later_check_overrules_a_kept_sample():
    from demon_data.scenes.camera_sampler import Rejections

    rejections = Rejections(lines=[])
    rejections.reject("too_close", "camera", [(np.eye(3), np.zeros(3))], {"clearance": 0.1})
    rejections.keep([(np.eye(3), np.zeros(3))] * 2, {"visibility": 0.8})
    rejections.overrule(rejections.last_kept[0], "flat_view")
    assert dict(rejections) == {"too_close": 1, "flat_view": 1}
    assert [(line["decision"], line["reason"]) for line in rejections.lines] == [
        ("rejected", "too close"), ("rejected", "flat view")]
    silent = Rejections()
    silent.reject("too_close", "camera")
    assert silent.lines is None and dict(silent) == {"too_close": 1}
