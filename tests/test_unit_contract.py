"""The executor's contract with a work unit (``executors.job.Unit``), checked when a job is made,
and the execution options a command passes whole (``commands.common.executor_options``)."""

from pathlib import Path

import pytest

from demon_data import cli
from demon_data.commands.common import executor_options
from demon_data.executors import ExecutorOptions, Job, UnitResult


def unit_with_record(params, unit, *, record=False):
    return UnitResult()


def unit_without_record(params, unit):
    return UnitResult()


def test_a_unit_that_takes_record_makes_a_job():
    job = Job("toy", "train", 2, 1, unit_with_record, {"seed": 1})
    assert job.recorded_params == {"seed": 1} and job.unit_id.endswith("unit_with_record")


def test_a_unit_without_record_is_refused_when_its_job_is_made():
    with pytest.raises(TypeError, match=r"unit_without_record is no work unit: .*record=\.\.\."):
        Job("toy", "train", 2, 1, unit_without_record, {})


def test_a_unit_defined_inside_a_function_is_refused():
    def local_unit(params, unit, *, record=False):
        return UnitResult()

    with pytest.raises(TypeError, match="must be top-level"):
        Job("toy", "train", 2, 1, local_unit, {})


def test_the_execution_options_are_read_from_the_command_line_as_one_object():
    args = cli.build_parser().parse_args([
        "synth", "--n", "2", "--out", "x", "--workers", "3", "--task-index", "1", "--num-tasks", "2",
        "--unit-timeout", "5", "--quiet", "--decisions", "d.jsonl"])
    assert executor_options(args) == ExecutorOptions(workers=3, task_index=1, num_tasks=2, executor="local",
                                                     ray_address=None, unit_timeout=5.0, progress=False,
                                                     decisions=Path("d.jsonl"))


def test_a_command_without_decisions_runs_without_a_record():
    args = cli.build_parser().parse_args(["import-h5", "a.h5", "--out", "x"])
    assert executor_options(args).decisions is None
