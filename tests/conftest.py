"""Shared fixtures: tiny synth datasets made by the project itself."""

from __future__ import annotations

import os

import pytest

# Ray reads this when first imported: "0" keeps local instances on 127.0.0.1 (as the Ray
# executor does for its private instance), whichever test module imports ray first.
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")

from demon_data.cli import main


def run_cli(*argv) -> int:
    return main([str(arg) for arg in argv])


@pytest.fixture(scope="session")
def tiny_synth(tmp_path_factory):
    """8 synth pairs at 64x48 with depth 2 and normals: 4 scenes of 2 pairs, one scene per shard."""
    out = tmp_path_factory.mktemp("synth") / "tiny"
    status = run_cli("synth", "--n", 8, "--out", out, "--seed", 7, "--size", "64x48", "--pairs-per-scene", 2,
                     "--samples-per-shard", 2, "--depth2", "--normals", "--workers", 0, "--quiet")
    assert status == 0
    return out


@pytest.fixture(scope="module")
def one_torch_thread():
    """Small tensors: torch's thread pool costs more than it gains on a busy machine."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
