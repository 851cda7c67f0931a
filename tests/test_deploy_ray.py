"""deploy/ray/run.sh as a user runs it without RAY_ADDRESS: the command starts a private Ray
instance itself (on loopback), says where, shuts it down, and writes the local run's shards."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import run_cli
from faults import same_output, tars

pytest.importorskip("ray")
RUN = Path(__file__).resolve().parents[1] / "deploy" / "ray" / "run.sh"
SYNTH = ["--size", "64x48", "--pairs-per-scene", "2", "--samples-per-shard", "4", "--seed", "3", "--quiet"]
N = 8


@pytest.fixture(scope="module")
def run_sh(tmp_path_factory):
    """run.sh writing synth on a private instance: its output folder and stderr."""
    out = tmp_path_factory.mktemp("ray") / "out"
    env = {key: value for key, value in os.environ.items() if not key.startswith("RAY_")}
    env.update(PATH=os.pathsep.join([str(Path(sys.executable).parent), env["PATH"]]), COMMAND="synth", N=str(N),
               OUT=str(out))
    result = subprocess.run(["bash", str(RUN), *SYNTH], check=True, capture_output=True, text=True, env=env,
                            timeout=300)
    return out, result.stderr


def test_script_parses():
    subprocess.run(["bash", "-n", str(RUN)], check=True)


@pytest.mark.slow
def test_run_sh_on_a_fresh_private_instance_writes_the_local_runs_shards(run_sh, tmp_path):
    assert run_cli("synth", "--n", N, *SYNTH, "--out", tmp_path / "local", "--workers", 0) == 0
    assert list(tars(tmp_path / "local")) == [f"synth-train-{i:06d}.tar" for i in range(2)]
    assert same_output(run_sh[0], tmp_path / "local")


@pytest.mark.slow
def test_a_private_instance_listens_on_loopback(run_sh):
    """The private instance has a 127.0.0.1 (GCS) address, as the backend reports it."""
    address = re.search(r"units run on a private Ray instance at (\S+),", run_sh[1])
    assert address and address[1].startswith("127.0.0.1:"), run_sh[1][-2000:]
