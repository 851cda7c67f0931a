"""deploy/kubernetes: the Indexed Job's command is a valid demon-data command whose tasks
(one per completion index) cover every shard once; the merge Job joins the same directory."""

import math
from pathlib import Path

import pytest

from demon_data.cli import build_parser
from demon_data.commands.common import units_per_shard
from demon_data.commands.render_scenes11 import job_params
from demon_data.executors.job import task_shards
from demon_data.executors.tasks import resolve_task

yaml = pytest.importorskip("yaml")
KUBERNETES = Path(__file__).resolve().parents[1] / "deploy" / "kubernetes"


def _job(name: str) -> dict:
    (document,) = list(yaml.safe_load_all((KUBERNETES / name).read_text()))
    assert document["apiVersion"] == "batch/v1" and document["kind"] == "Job"
    return document


def test_indexed_job_runs_one_task_per_index_and_covers_every_shard():
    job = _job("indexed-job.yaml")
    spec = job["spec"]
    assert spec["completionMode"] == "Indexed" and spec["template"]["spec"]["restartPolicy"] == "Never"
    (container,) = spec["template"]["spec"]["containers"]
    command = container["command"]
    assert command[0] == "demon-data" and all(isinstance(arg, str) for arg in command)
    args = build_parser().parse_args(command[1:])
    assert args.num_tasks == spec["completions"] and args.task_index is None
    assert any(str(args.out).startswith(mount["mountPath"]) for mount in container["volumeMounts"])
    pairs_per_scene = job_params(args).samples_per_scene
    scenes = math.ceil(args.n / pairs_per_scene)
    num_shards = math.ceil(scenes / units_per_shard(args.samples_per_shard, pairs_per_scene))
    shards = []
    for index in range(spec["completions"]):
        task, count = resolve_task(None, args.num_tasks, {"JOB_COMPLETION_INDEX": str(index)})
        shards += list(task_shards(num_shards, task, count))
    assert shards == list(range(num_shards))


def test_merge_job_joins_and_verifies_the_indexed_jobs_output():
    out = build_parser().parse_args(_job("indexed-job.yaml")["spec"]["template"]["spec"]["containers"][0]
                                    ["command"][1:]).out
    (container,) = _job("merge-job.yaml")["spec"]["template"]["spec"]["containers"]
    assert container["command"][:2] == ["sh", "-c"]
    assert container["command"][2] == f"demon-data merge {out} && demon-data verify {out} --quiet"
