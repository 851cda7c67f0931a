"""deploy/ray/run.sh on a local Ray instance (no RAY_ADDRESS): the same shards as a local run."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import run_cli
from faults import same_output

pytest.importorskip("ray")
RUN = Path(__file__).resolve().parents[1] / "deploy" / "ray" / "run.sh"
SYNTH = ["--size", "64x48", "--pairs-per-scene", "2", "--samples-per-shard", "4", "--seed", "2", "--quiet"]


def test_script_parses():
    subprocess.run(["bash", "-n", str(RUN)], check=True)


@pytest.mark.slow
def test_run_sh_writes_the_local_runs_shards(tmp_path):
    env = {key: value for key, value in os.environ.items() if not key.startswith("RAY_")}
    env.update(PATH=os.pathsep.join([str(Path(sys.executable).parent), env["PATH"]]), COMMAND="synth", N="8",
               OUT=str(tmp_path / "ray"))
    subprocess.run(["bash", str(RUN), *SYNTH], check=True, capture_output=True, env=env, timeout=300)
    assert run_cli("synth", "--n", 8, *SYNTH, "--out", tmp_path / "local", "--workers", 0) == 0
    assert same_output(tmp_path / "ray", tmp_path / "local")
