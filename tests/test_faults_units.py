"""Units that hang or fail on the local pool: timed out, retried once, then reported."""

import json
from pathlib import Path

import pytest

from demon_data.executors import ExecutorOptions, Job, UnitResult, run_job


def sleepy_unit(params, unit, *, record=False):
    """Hangs on unit u for its first params['hangs'][u] attempts, kills its worker process for
    the first params['crashes'][u], raises on params['raise'] units (attempts are counted in
    files, so they survive the worker process)."""
    import os
    import time

    marker = Path(params["markers"]) / f"unit-{unit}"
    attempts = int(marker.read_text()) + 1 if marker.exists() else 1
    marker.write_text(str(attempts))
    if attempts <= params["hangs"].get(str(unit), 0):
        time.sleep(3600)
    if attempts <= params.get("crashes", {}).get(str(unit), 0):
        os._exit(3)
    if unit in params.get("raise", []):
        raise ValueError(f"unit {unit}: bad scene")
    return UnitResult(records=[{"__key__": f"u{unit}", "txt": str(unit).encode()}], counters={"ok": 1})


def toy_job(tmp_path, **params) -> Job:
    """4 units of one sample each, 2 units per shard."""
    markers = tmp_path / "markers"
    markers.mkdir(parents=True)
    return Job("toy", "train", 4, 2, sleepy_unit, {"markers": str(markers), "hangs": {}, **params})


def attempts(tmp_path) -> list[str]:
    return [(tmp_path / "markers" / f"unit-{unit}").read_text() for unit in range(4)]


@pytest.mark.slow
def test_a_hung_worker_is_killed_retried_once_then_reported(tmp_path):
    """Unit 1 hangs once (its retry succeeds), unit 2 every time (reported, its shard written without it)."""
    report = run_job(toy_job(tmp_path, hangs={"1": 1, "2": 9}), tmp_path / "out",
                     ExecutorOptions(workers=2, unit_timeout=1, progress=False))
    assert [failure["unit"] for failure in report.failed_units] == [2]
    assert "TimeoutError" in report.failed_units[0]["error"]
    assert attempts(tmp_path) == ["1", "2", "2", "1"]
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert [shard["samples"] for shard in manifest["shards"]] == [2, 1] and manifest["complete"]
    assert manifest["shards"][1]["failed_units"][0]["unit"] == 2


def test_an_error_in_a_unit_is_reported_with_its_message(tmp_path):
    report = run_job(toy_job(tmp_path, **{"raise": [0]}), tmp_path / "out", ExecutorOptions(workers=0, progress=False))
    assert report.failed_units == [{"unit": 0, "error": "ValueError: unit 0: bad scene"}]
    assert report.samples == 3 and attempts(tmp_path) == ["2", "1", "1", "1"]
