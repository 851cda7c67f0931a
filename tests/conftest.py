"""Shared fixtures: tiny synth datasets made by the project itself."""

from __future__ import annotations

import os
import sys

import pytest

# Ray reads this when first imported: "0" keeps local instances on 127.0.0.1 (as the Ray
# executor does for its private instance), whichever test module imports ray first.
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
# The suite runs one test process per core (pytest-xdist, `make test`), and the commands it
# starts run their own workers: torch's thread pools in each would only oversubscribe the cores.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

from demon_data.cli import main  # noqa: E402

torch.set_num_threads(1)

#: Test modules that start local Ray instances: one xdist worker runs them, one after another.
RAY_MODULES = {"test_faults_ray", "test_deploy_ray"}


def _group(item) -> str:
    module = item.module.__name__ if getattr(item, "module", None) else item.nodeid.split("::")[0]
    return "ray" if module in RAY_MODULES else module


def pytest_collection_modifyitems(items):
    """Under ``--dist loadgroup`` each module runs on one worker (its module fixtures are made
    once), and the Ray modules share one. The groups with the most ``slow`` tests go first, so
    the longest ones do not start last and leave one core idle at the end."""
    slow = {}
    for item in items:
        group = _group(item)
        item.add_marker(pytest.mark.xdist_group(group))
        slow[group] = slow.get(group, 0) + (item.get_closest_marker("slow") is not None)
    items.sort(key=lambda item: -slow[_group(item)])


def load_bench(name: str):
    """The benchmark script ``bench/<name>.py`` as a module (bench/ is not a package)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "bench" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"bench_{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # where its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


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
