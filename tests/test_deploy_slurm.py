"""deploy/slurm: the array script run as two array tasks plus merge equals one run; submit.sh's jobs."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import run_cli
from faults import same_output

SLURM = Path(__file__).resolve().parents[1] / "deploy" / "slurm"
SYNTH = ["--size", "64x48", "--pairs-per-scene", "2", "--samples-per-shard", "4", "--seed", "3", "--workers", "0"]
KNOWN_OPTIONS = {"job-name", "array", "cpus-per-task", "mem", "time", "requeue", "output"}


def _environment(**variables) -> dict:
    path = os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]])
    return {**os.environ, "PATH": path, **{key: str(value) for key, value in variables.items()}}


def test_scripts_parse_and_sbatch_options_are_well_formed():
    for script in ("array.sbatch", "submit.sh"):
        subprocess.run(["bash", "-n", str(SLURM / script)], check=True)
    options = re.findall(r"^#SBATCH --([a-z-]+)(?:=(\S+))?$", (SLURM / "array.sbatch").read_text(), re.MULTILINE)
    assert {name for name, _ in options} == KNOWN_OPTIONS
    assert re.fullmatch(r"0-\d+", dict(options)["array"])


@pytest.mark.slow
def test_two_array_tasks_then_merge_equal_one_run(tmp_path):
    out = tmp_path / "array"
    for task in (1, 0):
        subprocess.run(["bash", str(SLURM / "array.sbatch"), *SYNTH], check=True, capture_output=True, timeout=300,
                       env=_environment(COMMAND="synth", N=12, OUT=out, SLURM_ARRAY_TASK_ID=task + 5,
                                        SLURM_ARRAY_TASK_MIN=5, SLURM_ARRAY_TASK_COUNT=2, SLURM_CPUS_PER_TASK=1))
    assert sorted(p.name for p in out.glob("manifest*")) == ["manifest.task-0000-of-0002.json",
                                                             "manifest.task-0001-of-0002.json"]
    assert run_cli("merge", out) == 0
    assert run_cli("synth", "--n", 12, *SYNTH, "--out", tmp_path / "one", "--quiet") == 0
    assert same_output(out, tmp_path / "one")


def test_submit_chains_the_merge_after_the_array(tmp_path):
    """sbatch replaced by a recorder: the array goes first, the merge waits for all of it."""
    log = tmp_path / "sbatch.log"
    fake = tmp_path / "bin" / "sbatch"
    fake.parent.mkdir()
    fake.write_text(f'#!/bin/bash\nprintf "%s\\n" "$*" >> {log}\necho "4242;cluster"\n')
    fake.chmod(0o755)
    env = _environment(OUT=tmp_path / "out")
    env["PATH"] = f"{fake.parent}{os.pathsep}{env['PATH']}"
    subprocess.run(["bash", str(SLURM / "submit.sh"), "--seed", "7"], check=True, env=env, timeout=60)
    array, merge = log.read_text().splitlines()
    assert array.endswith("array.sbatch --seed 7") and "--parsable" in array
    assert "--dependency=afterok:4242 " in merge and f"demon-data merge '{tmp_path / 'out'}'" in merge
