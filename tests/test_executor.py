"""The work-unit executor: the same shards whatever runs them, resume, holes, job arrays."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from demon_data.errors import InputError
from demon_data.executors import ExecutorOptions, Job, UnitResult, run_job
from demon_data.executors.tasks import resolve_task
from demon_data.shards.manifest import merge
from conftest import run_cli

SYNTH = ["synth", "--n", 12, "--seed", 5, "--size", "64x48", "--pairs-per-scene", 2, "--samples-per-shard", 4, "--quiet"]


def _tars(directory: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted(directory.glob("*.tar"))}


def _shard_entries(directory: Path) -> list[dict]:
    """The manifest's shard entries without their (run-dependent) timings."""
    shards = json.loads((directory / "manifest.json").read_text())["shards"]
    return [{key: value for key, value in shard.items() if key != "timings"} for shard in shards]


def _record(unit: int, index: int) -> dict:
    return {"__key__": f"u{unit}-{index}", "txt": f"{unit}:{index}".encode()}


def counting_unit(params, unit, *, record=False):
    """Fails on the units listed in params['fail'] the first ``failures`` times (counted in files)."""
    marker = Path(params["markers"]) / f"unit-{unit}"
    attempts = int(marker.read_text()) + 1 if marker.exists() else 1
    marker.write_text(str(attempts))
    if unit in params["fail"] and attempts <= params["failures"]:
        if params.get("crash"):
            os._exit(3)  # the worker process dies
        raise RuntimeError(f"unit {unit} broke")
    return UnitResult(records=[_record(unit, i) for i in range(2)], counters={"units_ok": 1})


def _job(tmp_path, **params):
    markers = tmp_path / "markers"
    markers.mkdir(exist_ok=True)
    return Job("toy", "train", 6, 2, counting_unit, {"markers": str(markers), "fail": [], "failures": 0, **params})


@pytest.mark.slow
def test_one_worker_and_two_workers_write_identical_shards(tmp_path):
    assert run_cli(*SYNTH, "--out", tmp_path / "inline", "--workers", 0) == 0
    assert run_cli(*SYNTH, "--out", tmp_path / "pool", "--workers", 2) == 0
    inline, pool = _tars(tmp_path / "inline"), _tars(tmp_path / "pool")
    assert len(inline) == 3 and inline == pool


def test_two_array_tasks_and_merge_equal_one_run(tmp_path):
    assert run_cli(*SYNTH, "--out", tmp_path / "one", "--workers", 0) == 0
    for index in (1, 0):
        assert run_cli(*SYNTH, "--out", tmp_path / "array", "--workers", 0, "--task-index", index, "--num-tasks", 2) == 0
    assert not (tmp_path / "array" / "manifest.json").exists()
    assert run_cli("merge", tmp_path / "array") == 0
    assert _tars(tmp_path / "one") == _tars(tmp_path / "array")
    assert _shard_entries(tmp_path / "one") == _shard_entries(tmp_path / "array")
    assert json.loads((tmp_path / "array" / "manifest.json").read_text())["complete"]
    assert not list((tmp_path / "array").glob("manifest.task-*"))
    assert run_cli("verify", tmp_path / "array", "--quiet") == 0


def test_merge_refuses_missing_tasks_and_overlaps(tmp_path):
    out = tmp_path / "array"
    assert run_cli(*SYNTH, "--out", out, "--workers", 0, "--task-index", 0, "--num-tasks", 2) == 0
    with pytest.raises(InputError, match=r"tasks \[1\] of 2 are missing"):
        merge(out)
    part = json.loads((out / "manifest.task-0000-of-0002.json").read_text())
    part["task"]["index"] = 1
    (out / "manifest.task-0001-of-0002.json").write_text(json.dumps(part))
    with pytest.raises(InputError, match="also written by"):
        merge(out)


def test_a_unit_that_fails_is_retried_once_then_left_as_a_recorded_hole(tmp_path):
    report = run_job(_job(tmp_path, fail=[2, 3], failures=1), tmp_path / "once",
                     ExecutorOptions(workers=0, progress=False))
    assert report.failed_units == [] and report.samples == 12  # one failure each: the retry succeeded
    (tmp_path / "m2").mkdir()
    report = run_job(_job(tmp_path / "m2", fail=[3], failures=5), tmp_path / "hole",
                     ExecutorOptions(workers=0, progress=False))
    assert [failure["unit"] for failure in report.failed_units] == [3]
    assert "unit 3 broke" in report.failed_units[0]["error"]
    manifest = json.loads((tmp_path / "hole" / "manifest.json").read_text())
    assert [shard["samples"] for shard in manifest["shards"]] == [4, 2, 4]  # no later sample moved
    assert manifest["shards"][1]["failed_units"][0]["unit"] == 3
    assert int((tmp_path / "m2" / "markers" / "unit-3").read_text()) == 2  # tried twice


@pytest.mark.slow
def test_a_crashed_worker_process_is_replaced_and_its_unit_retried(tmp_path):
    job = _job(tmp_path, fail=[1], failures=1, crash=True)
    report = run_job(job, tmp_path / "out", ExecutorOptions(workers=2, progress=False))
    assert report.failed_units == [] and report.samples == 12
    assert int((tmp_path / "markers" / "unit-1").read_text()) == 2


def test_rerun_skips_complete_shards_and_refuses_a_different_job(tmp_path):
    out = tmp_path / "out"
    run_job(_job(tmp_path), out, ExecutorOptions(workers=0, progress=False))
    first = _tars(out)
    (out / "toy-train-000001.tar").unlink()
    (out / "toy-train-000002.tar.part").write_bytes(b"half")
    report = run_job(_job(tmp_path), out, ExecutorOptions(workers=0, progress=False))
    assert (report.shards_skipped, report.shards_written) == (2, 1)
    assert _tars(out) == first and not list(out.glob("*.part"))
    with pytest.raises(InputError, match="different job"):
        run_job(_job(tmp_path, failures=9), out, ExecutorOptions(workers=0, progress=False))


@pytest.mark.slow
def test_kill_minus_9_mid_run_then_rerun_gives_the_uninterrupted_shards(tmp_path):
    argv = [sys.executable, "-m", "demon_data", "synth", "--n", "24", "--seed", "9", "--size", "64x48",
            "--pairs-per-scene", "2", "--samples-per-shard", "4", "--workers", "1", "--quiet"]
    reference = tmp_path / "reference"
    assert run_cli(*argv[3:], "--workers", 0, "--out", reference) == 0  # in this process, without a pool
    killed = tmp_path / "killed"
    process = subprocess.Popen(argv + ["--out", str(killed)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
    deadline = time.monotonic() + 120
    while len(list(killed.glob("*.tar"))) < 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    assert len(list(killed.glob("*.tar"))) < 6, "the run finished before it could be killed"
    assert run_cli(*argv[3:], "--out", killed) == 0  # the rerun, in this process
    assert _tars(killed) == _tars(reference)
    assert not [p for p in killed.iterdir() if p.name.endswith((".part", ".tmp"))]
    assert _shard_entries(killed) == _shard_entries(reference)


def test_task_index_defaults_to_the_schedulers_variables():
    assert resolve_task(None, None, {"SLURM_ARRAY_TASK_ID": "7", "SLURM_ARRAY_TASK_MIN": "5", "SLURM_ARRAY_TASK_COUNT": "4"}) == (2, 4)
    assert resolve_task(None, 3, {"JOB_COMPLETION_INDEX": "1"}) == (1, 3)
    assert resolve_task(None, None, {}) == (0, 1)
    with pytest.raises(InputError, match="needs --num-tasks"):
        resolve_task(None, None, {"JOB_COMPLETION_INDEX": "1"})
    with pytest.raises(InputError, match="outside"):
        resolve_task(4, 4, {})


def bad_input_unit(params, unit, *, record=False):
    if unit == 3:
        raise InputError(f"{params['file']}: unreadable")
    return UnitResult(records=[_record(unit, 0)])


def test_bad_input_inside_a_unit_stops_the_run_at_once_with_its_error(tmp_path):
    job = Job("toy", "train", 6, 2, bad_input_unit, {"file": "scene.blend"})
    with pytest.raises(InputError, match="scene.blend: unreadable"):
        run_job(job, tmp_path / "out", ExecutorOptions(workers=0, progress=False))
    assert (tmp_path / "out" / "toy-train-000000.tar").exists()  # finished shards stay
    assert not list((tmp_path / "out").glob("*.part"))


def test_a_directory_written_before_stable_unit_ids_resumes_and_skips_its_finished_shards(tmp_path, capsys):
    out = tmp_path / "old"
    assert run_cli(*SYNTH, "--out", out, "--workers", 0) == 0
    before = _tars(out)
    manifest_path = out / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    job = manifest["job"]
    assert job.pop("unit") == "synth"
    job["unit_fn"] = "demon_data.synth.pairs.synth_unit"  # how manifests named the unit before
    manifest_path.write_text(json.dumps(manifest))
    (out / sorted(before)[-1]).unlink()
    capsys.readouterr()
    assert run_cli(*SYNTH, "--out", out, "--workers", 0) == 0
    assert "1 new shard (2 already complete)" in capsys.readouterr().out
    assert _tars(out) == before
    assert json.loads(manifest_path.read_text())["job"]["unit"] == "synth"
