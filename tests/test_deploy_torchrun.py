"""deploy/torchrun/train.sh: two gloo processes on the CPU (DDP) train a few steps and checkpoint,
each rank reading its own shards."""

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from conftest import run_cli

TRAIN = Path(__file__).resolve().parents[1] / "deploy" / "torchrun" / "train.sh"


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_script_parses():
    subprocess.run(["bash", "-n", str(TRAIN)], check=True)


@pytest.mark.slow
def test_two_processes_train_and_write_a_checkpoint(tmp_path):
    shards = tmp_path / "shards"
    assert run_cli("synth", "--n", 8, "--size", "128x96", "--pairs-per-scene", 2, "--samples-per-shard", 2,
                   "--out", shards, "--workers", 0, "--quiet") == 0
    env = {**os.environ, "PATH": os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]]),
           "SHARDS": str(shards), "RUN": str(tmp_path / "run"), "NPROC": "2", "MASTER_PORT": str(_free_port()),
           "OMP_NUM_THREADS": "1"}
    result = subprocess.run(
        ["bash", str(TRAIN), "--steps", "2", "--batch-size", "2", "--size", "128x96", "--width", "0.125",
         "--workers", "0", "--device", "cpu", "--threads", "1", "--no-tensorboard", "--log-every", "1"],
        capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "2 process(es)" in result.stdout + result.stderr
    state = torch.load(tmp_path / "run" / "last.pt", weights_only=False)
    assert state["step"] == 2 and state["config"]["world_size"] == 2 and len(state["ranks"]) == 2
    assert state["ranks"][0]["positions"].keys() != state["ranks"][1]["positions"].keys()
