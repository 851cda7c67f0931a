"""kill -9 of a writer at random points, then the same command again: the uninterrupted shards.

Each killed run is a process group killed with SIGKILL, either from outside at a random
moment after a random number of finished shards (the command and its pool worker; most of
the time is spent rendering or ray casting), or by the command itself at the k-th arrival
(k random) at a point that a random moment rarely hits: half-way through writing a shard,
just before a shard's rename, just before the manifest's rename (points in the writing
process, so these runs have no pool; each is forked from the test process's forkserver,
tests/forked.py). The run after the kills
must leave byte-identical shards, an identical complete manifest and no temporary files.
(tests/test_executor.py kills synth once after three shards; this extends that to random
points, repeated kills, a renderer and a filter.)
"""

import importlib.util
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import run_cli
from faults import a_full_disk, kill_at_point, leftovers, same_output, shard_entries, tars

pytestmark = pytest.mark.slow

def _kill_at_random_moment(argv, out: Path, shards_first: int, rng: random.Random) -> int:
    process = subprocess.Popen([sys.executable, "-m", "demon_data", *argv], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 300
    while len(list(out.glob("*.tar"))) < shards_first and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(rng.uniform(0.0, 0.5))
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGKILL)
    return process.wait()


def _kill_then_resume(argv, out: Path, num_shards: int, seed: int, points: list[str]) -> list[int]:
    """Kill runs of ``argv`` (writing ``out``, without ``--workers``) at ``points``, then finish it
    with one worker. A random moment may fall after the last shard (the run then died
    finishing, or finished): put those last."""
    rng = random.Random(seed)
    codes = []
    for point in points:
        done = len(list(out.glob("*.tar"))) if out.exists() else 0
        if point == "random":
            codes.append(_kill_at_random_moment([*argv, "--workers", "1"], out,
                                                rng.randint(done, max(done, num_shards - 2)), rng))
        else:  # the k-th arrival, k at most the shards still to write (each gives one arrival at least)
            when = rng.randint(1, max(1, min(3, num_shards - done)))
            codes.append(kill_at_point([*argv, "--workers", "0"], point, when))
    assert run_cli(*argv, "--workers", 1) == 0
    return codes


def test_synth_50_killed_at_random_points_resumes_to_the_uninterrupted_shards(tmp_path):
    common = ["synth", "--n", 50, "--seed", 11, "--size", "64x48", "--pairs-per-scene", 2, "--samples-per-shard", 2,
              "--quiet"]
    assert run_cli(*common, "--out", tmp_path / "reference", "--workers", 0) == 0
    assert len(tars(tmp_path / "reference")) == 25
    argv = [str(a) for a in common] + ["--out", str(tmp_path / "killed")]
    codes = _kill_then_resume(argv, tmp_path / "killed", 25, seed=1,
                              points=["mid-shard", "shard-rename", "manifest-rename", "random"])
    assert codes[:3] == [-signal.SIGKILL] * 3, codes  # the runs really died there
    assert same_output(tmp_path / "killed", tmp_path / "reference")
    assert run_cli("verify", tmp_path / "killed", "--quiet") == 0


def test_a_kill_leaves_only_complete_shards_and_temporaries_the_rerun_removes(tmp_path):
    """The state right after a kill: every *.tar is complete, a .part or .tmp may remain."""
    argv = ["synth", "--n", "24", "--seed", "2", "--size", "64x48", "--pairs-per-scene", "2", "--samples-per-shard", "4",
            "--workers", "0", "--quiet", "--out", str(tmp_path / "out")]
    assert kill_at_point(argv, "mid-shard", 9) == -signal.SIGKILL  # inside the third shard
    assert sorted(tars(tmp_path / "out")) == ["synth-train-000000.tar", "synth-train-000001.tar"]
    assert [name.split(".")[:2] + name.split(".")[-1:] for name in leftovers(tmp_path / "out")] == [
        ["synth-train-000002", "tar", "part"]]
    assert [shard["index"] for shard in shard_entries(tmp_path / "out")] == [0, 1]
    assert kill_at_point(argv, "manifest-rename", 2) == -signal.SIGKILL
    assert [name.split(".")[:2] + name.split(".")[-1:] for name in leftovers(tmp_path / "out")] == [
        ["manifest", "json", "tmp"]]
    assert run_cli(*argv) == 0 and not leftovers(tmp_path / "out")
    assert len(tars(tmp_path / "out")) == 6


@pytest.mark.blender
@pytest.mark.skipif(importlib.util.find_spec("bpy") is None, reason="needs bpy")
def test_render_scenes11_killed_mid_render_and_mid_shard_resumes_identically(tmp_path):
    common = ["render-scenes11", "--n", 8, "--seed", 4, "--size", "64x48", "--samples", 1, "--pairs-per-scene", 2,
              "--samples-per-shard", 2, "--quiet"]
    assert run_cli(*common, "--out", tmp_path / "reference", "--workers", 0) == 0
    argv = [str(a) for a in common] + ["--out", str(tmp_path / "killed")]
    codes = _kill_then_resume(argv, tmp_path / "killed", 4, seed=2, points=["mid-shard", "random"])
    assert codes[0] == -signal.SIGKILL, codes
    assert same_output(tmp_path / "killed", tmp_path / "reference")


@pytest.fixture(scope="module")
def sun3d_root(tmp_path_factory):
    """Six short synthetic SUN3D sequences (one shard each)."""
    from demon_data.sources import sun3d
    from demon_data.synth import video as synthetic

    root = tmp_path_factory.mktemp("sun3d")
    for seed in range(6):
        K, images, depths, R, t = synthetic.video_with_faults(24, (64, 48), seed=seed, perturbed=10)
        sun3d.write_sequence(str(root), f"place_{seed}/take", images, depths, K, R, t)
    return root


def test_filter_sun3d_killed_at_random_points_resumes_identically(tmp_path, sun3d_root):
    common = ["filter-sun3d", "--root", sun3d_root, "--size", "64x48", "--stride", 3, "--window", 12, "--quiet"]
    assert run_cli(*common, "--out", tmp_path / "reference", "--workers", 0) == 0
    assert len(tars(tmp_path / "reference")) == 6
    argv = [str(a) for a in common] + ["--out", str(tmp_path / "killed")]
    codes = _kill_then_resume(argv, tmp_path / "killed", 6, seed=3, points=["shard-rename", "random"])
    assert codes[0] == -signal.SIGKILL, codes
    assert same_output(tmp_path / "killed", tmp_path / "reference")


@pytest.mark.parametrize("budget", [5_000, 70_000])  # the first shard, a later one
def test_a_full_disk_mid_shard_prints_one_line_and_exits_2(tmp_path, budget, capsys):
    out = tmp_path / "out"
    with a_full_disk(budget):
        status = run_cli("synth", "--n", 4, "--size", "64x48", "--pairs-per-scene", 1, "--samples-per-shard", 1,
                         "--out", out, "--workers", 0, "--quiet")
    error = capsys.readouterr().err
    lines = error.strip().splitlines()
    assert status == 2 and len(lines) == 1, error
    assert lines[0].startswith(f"demon-data: error: {out}/synth-train-") and "No space left on device" in lines[0]
    assert not leftovers(out)
