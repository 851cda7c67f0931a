"""``--executor ray`` on a local Ray instance: the same shards as a local run, timeouts, errors.

The command on a private instance it starts itself: tests/test_deploy_ray.py (deploy/ray/run.sh)."""

import importlib.util
import json
import logging

import pytest

import test_faults_units
from demon_data.executors import ExecutorOptions, run_job
from conftest import run_cli
from faults import same_output, tars
from test_faults_units import attempts, toy_job

ray = pytest.importorskip("ray")
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray instance for the module; the executor joins it instead of starting its own."""
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False,
             logging_level=logging.WARNING)
    assert ray.get_runtime_context().gcs_address.startswith("127.0.0.1:")
    # Ray's workers cannot import the test modules: their unit functions travel by value.
    ray.cloudpickle.register_pickle_by_value(test_faults_units)
    yield
    ray.shutdown()


@pytest.mark.blender
@pytest.mark.skipif(importlib.util.find_spec("bpy") is None, reason="needs bpy")
def test_render_scenes11_on_ray_equals_a_local_run(tmp_path, local_ray):
    render = ["render-scenes11", "--n", 4, "--pairs-per-scene", 2, "--seed", 6, "--size", "64x48", "--samples", 1,
              "--samples-per-shard", 2, "--quiet"]
    assert run_cli(*render, "--out", tmp_path / "ray", "--executor", "ray") == 0
    assert run_cli(*render, "--out", tmp_path / "local", "--workers", 0) == 0
    assert len(tars(tmp_path / "local")) == 2 and same_output(tmp_path / "ray", tmp_path / "local")


def test_a_hung_task_is_cancelled_retried_once_then_reported(tmp_path, local_ray):
    """Unit 1 hangs once (its retry succeeds), unit 2 every time (reported, its shard written without it).

    The timeout counts from when a task starts running, so the retries' wait for new worker
    processes (the hung ones were killed), seconds on a busy machine, does not count."""
    report = run_job(toy_job(tmp_path, hangs={"1": 1, "2": 9}), tmp_path / "out",
                     ExecutorOptions(executor="ray", unit_timeout=1, progress=False))
    assert [failure["unit"] for failure in report.failed_units] == [2]
    assert "ran past --unit-timeout 1 s" in report.failed_units[0]["error"]
    assert attempts(tmp_path) == ["1", "2", "2", "1"]
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert [shard["samples"] for shard in manifest["shards"]] == [2, 1] and manifest["complete"]


def test_a_crashed_worker_is_replaced_and_its_unit_retried_once(tmp_path, local_ray):
    report = run_job(toy_job(tmp_path, crashes={"0": 1, "3": 9}), tmp_path / "out",
                     ExecutorOptions(executor="ray", progress=False))
    assert [failure["unit"] for failure in report.failed_units] == [3]
    assert report.samples == 3 and attempts(tmp_path) == ["2", "1", "1", "2"]


def test_a_failing_task_reports_its_own_error_not_rays_wrapper(tmp_path, local_ray):
    report = run_job(toy_job(tmp_path, **{"raise": [0]}), tmp_path / "out",
                     ExecutorOptions(executor="ray", progress=False))
    assert report.failed_units == [{"unit": 0, "error": "ValueError: unit 0: bad scene"}]
    assert report.samples == 3
