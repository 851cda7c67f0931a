"""The output directory is owned: one run per task writes into it; a killed run's lock is taken over.

The end-to-end cases run real ``synth`` commands side by side (subprocesses, and a killed run
forked from the forkserver, tests/forked.py, so each holds its own lock as separate runs do);
the lock's rules (same task, overlapping tasks, stale records, filesystems without locks) are
checked against a lock held by a helper process.
"""

import contextlib
import errno
import io
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import run_cli
from demon_data.cli import main
from demon_data.errors import InputError
from demon_data.shards import lock as locks
from demon_data.shards.atomic import atomic_file
from demon_data.shards.manifest import merge
from faults import kill_at_point, leftovers, same_output, tars

SYNTH = ["synth", "--seed", "3", "--size", "64x48", "--pairs-per-scene", "2", "--samples-per-shard", "2",
         "--quiet", "--workers", "0"]

# Holds output_lock(directory, manifest name, shards, task) until its stdin closes.
_HOLDER = r"""
import sys
from demon_data.shards.lock import output_lock
directory, name, start, stop, index, count = sys.argv[1:]
with output_lock(directory, name, range(int(start), int(stop)), (int(index), int(count))):
    print("held", flush=True)
    sys.stdin.read()
"""


# Runs the command, pausing after each shard it writes until the gate file exists.
_PAUSING = r"""
import os, sys, time
from demon_data.cli import main

gate, argv = sys.argv[1], sys.argv[2:]
replace = os.replace

def paused_replace(source, target):
    replace(source, target)
    while str(target).endswith(".tar") and not os.path.exists(gate):
        time.sleep(0.01)

os.replace = paused_replace
sys.exit(main(argv))
"""


def _paused_synth(out: Path, gate: Path, n: int, *extra) -> subprocess.Popen:
    """A synth run that holds its lock, paused after its first shard until ``gate`` exists."""
    argv = [*SYNTH, "--n", str(n), "--out", str(out), *extra]
    return subprocess.Popen([sys.executable, "-c", _PAUSING, str(gate), *argv],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_shards(out: Path, count: int, processes) -> None:
    deadline = time.monotonic() + 120
    while len(list(out.glob("*.tar"))) < count:
        assert time.monotonic() < deadline and all(process.poll() is None for process in processes)
        time.sleep(0.02)


def _run(*argv) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            status = main([str(arg) for arg in argv])
        except SystemExit as exit:
            status = exit.code
    return status, err.getvalue()


@contextlib.contextmanager
def _held_elsewhere(directory: Path, name: str, shards: range, task=(0, 1)):
    process = subprocess.Popen([sys.executable, "-c", _HOLDER, str(directory), name, str(shards.start),
                                str(shards.stop), str(task[0]), str(task[1])],
                               stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert process.stdout.readline() == "held\n"
        yield process.pid
    finally:
        process.stdin.close()
        process.wait(timeout=30)


@pytest.mark.slow
def test_a_second_run_on_a_busy_directory_fails_at_once_naming_the_holder(tmp_path):
    out, gate = tmp_path / "out", tmp_path / "gate"
    first = _paused_synth(out, gate, 8)
    _wait_for_shards(out, 1, [first])
    holder = json.loads((out / "manifest.json.lock").read_text())
    assert holder["pid"] == first.pid and holder["host"] == socket.gethostname()
    status, err = _run(*SYNTH, "--n", "8", "--out", out)  # same job: it would have written the same shards
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "manifest.json.lock: output directory in use by" in lines[0]
    assert f"pid {first.pid} on host {socket.gethostname()} since" in lines[0]
    assert _run(*SYNTH, "--n", "8", "--seed", "4", "--out", out)[0] == 2  # nor a different one
    gate.touch()
    assert first.wait(timeout=300) == 0, first.stderr.read()
    assert run_cli("verify", out, "--quiet") == 0
    assert not leftovers(out) and not (out / "manifest.json.lock").exists()


@pytest.mark.slow
def test_a_killed_runs_lock_is_taken_over_and_the_rerun_completes_identical_shards(tmp_path):
    argv = [*SYNTH, "--n", "12"]
    assert run_cli(*argv, "--out", tmp_path / "reference") == 0
    killed = tmp_path / "killed"
    assert kill_at_point([*argv, "--out", str(killed)], "mid-shard", 5) == -signal.SIGKILL
    stale = json.loads((killed / "manifest.json.lock").read_text())
    with pytest.raises(ProcessLookupError):
        os.kill(stale["pid"], 0)  # the holder is dead: its lock is free, its record stays
    status, err = _run(*argv, "--out", killed)
    assert status == 0
    assert f"taking over from pid {stale['pid']} on host {stale['host']}" in err
    assert same_output(killed, tmp_path / "reference")
    assert not (killed / "manifest.json.lock").exists()


@pytest.mark.slow
def test_two_array_tasks_with_different_indices_run_side_by_side(tmp_path):
    argv = [*SYNTH, "--n", "16"]
    assert run_cli(*argv, "--out", tmp_path / "reference") == 0
    out, gate = tmp_path / "array", tmp_path / "gate"
    tasks = [_paused_synth(out, gate, 16, "--task-index", str(index), "--num-tasks", "2") for index in (0, 1)]
    _wait_for_shards(out, 2, tasks)  # both are running, each paused after its first shard
    assert sorted(path.name for path in out.glob("*.lock")) == [
        "manifest.task-0000-of-0002.json.lock", "manifest.task-0001-of-0002.json.lock"]
    gate.touch()
    assert [task.wait(timeout=300) for task in tasks] == [0, 0], [task.stderr.read() for task in tasks]
    assert run_cli("merge", out) == 0
    assert tars(out) == tars(tmp_path / "reference") and not leftovers(out)
    assert run_cli("verify", out, "--quiet") == 0


def test_the_same_task_or_an_overlapping_one_is_refused_a_disjoint_one_runs(tmp_path):
    with _held_elsewhere(tmp_path, "manifest.task-0001-of-0004.json", range(2, 4), (1, 4)) as pid:
        for name, shards, task in [("manifest.task-0001-of-0004.json", range(2, 4), (1, 4)),  # the same task
                                   ("manifest.json", range(0, 8), (0, 1)),                      # a single run over all
                                   ("manifest.task-0000-of-0002.json", range(0, 4), (0, 2))]:   # another array size
            with pytest.raises(InputError, match=f"in use by pid {pid} on host .* \\(task 1 of 4\\)"):
                with locks.output_lock(tmp_path, name, shards, task):
                    pass
        with locks.output_lock(tmp_path, "manifest.task-0000-of-0004.json", range(0, 2), (0, 4)) as record:
            assert record["pid"] == os.getpid()
            with pytest.raises(InputError, match="in use by pid"):  # a second run inside this process
                with locks.output_lock(tmp_path, "manifest.task-0000-of-0004.json", range(0, 2), (0, 4)):
                    pass
        with pytest.raises(InputError, match=f"in use by pid {pid} .*; merge once it has finished"):
            merge(tmp_path)
    with locks.output_lock(tmp_path, "manifest.json", range(0, 8), (0, 1)):  # all free again
        assert sorted(path.name for path in tmp_path.iterdir()) == ["manifest.json.lock"]
    assert list(tmp_path.iterdir()) == []


def _dead_pid() -> int:
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


def test_without_file_locks_the_record_decides(tmp_path, monkeypatch, capsys):
    """Filesystems that refuse record locks: a dead holder on this host is taken over, a live
    one or one on another host (which cannot be checked from here) is refused."""
    def unsupported(fd, operation):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(locks.fcntl, "lockf", unsupported)
    lock_file = tmp_path / "manifest.json.lock"
    here = socket.gethostname()
    for holder, refused in [({"host": here, "pid": _dead_pid()}, None),
                            ({"host": here, "pid": os.getppid()}, "wait for it"),
                            ({"host": here + "-other", "pid": 1}, "remove manifest.json.lock")]:
        lock_file.write_text(json.dumps({**holder, "started": 0, "task": [0, 1], "shards": [0, 1]}))
        if refused:
            with pytest.raises(InputError, match=f"pid {holder['pid']} on host {holder['host']} .*{refused}"):
                with locks.output_lock(tmp_path, "manifest.json", range(1), (0, 1)):
                    pass
        else:
            with locks.output_lock(tmp_path, "manifest.json", range(1), (0, 1)):
                assert json.loads(lock_file.read_text())["pid"] == os.getpid()
            assert f"taking over from pid {holder['pid']}" in capsys.readouterr().err


def test_temporary_names_are_unique_per_writer(tmp_path):
    target = tmp_path / "shard.tar"
    with atomic_file(target, ".part", "wb") as first, atomic_file(target, ".part", "wb") as second:
        first.write(b"first")
        second.write(b"second")
        names = sorted(path.name for path in tmp_path.iterdir())
        assert len(names) == 2 and all(name.startswith(f"shard.tar.{os.getpid()}-") for name in names)
    assert target.read_bytes() == b"first" and not leftovers(tmp_path)  # the last to finish wins, whole


@pytest.mark.parametrize("argv, option", [
    (["synth", "--n", "4", "--size", "0x0"], "--size"),
    (["synth", "--n", "0"], "--n"),
    (["synth", "--n", "4", "--pairs-per-scene", "-2"], "--pairs-per-scene"),
    (["synth", "--n", "4", "--samples-per-shard", "0"], "--samples-per-shard"),
    (["synth", "--n", "4", "--workers", "-1"], "--workers"),
    (["synth", "--n", "4", "--num-tasks", "0"], "--num-tasks"),
    (["synth", "--n", "4", "--unit-timeout", "0"], "--unit-timeout"),
    (["render-scenes11", "--n", "4", "--size", "0x0"], "--size"),
    (["render-scenes11", "--n", "4", "--samples", "0"], "--samples"),
    (["render-scenes11", "--n", "4", "--rotation-mean", "nan"], "--rotation-mean"),
    (["render-scenes11", "--n", "4", "--rotation-sd", "0"], "--rotation-sd"),
    (["render-scenes11", "--n", "4", "--floating-fraction", "2"], "--floating-fraction"),
    (["render-scenes11", "--n", "4", "--objects-min", "0"], "--objects-min"),
    (["render-blendswap", "--scenes", "s", "--annotations", "a", "--max-clipped", "1.5"], "--max-clipped"),
    (["render-blendswap", "--scenes", "s", "--annotations", "a", "--pairs-per-unit", "0"], "--pairs-per-unit"),
    (["render-blendswap", "--scenes", "s", "--annotations", "a", "--clip-start", "0"], "--clip-start"),
    (["filter-sun3d", "--root", "r", "--stride", "0"], "--stride"),
    (["filter-sun3d", "--root", "r", "--min-visibility", "-0.5"], "--min-visibility"),
    (["filter-rgbd", "--root", "r", "--depth-scale", "0"], "--depth-scale"),
    (["filter-rgbd", "--root", "r", "--min-depth-finite", "1.5"], "--min-depth-finite"),
    (["filter-colmap", "--model", "m", "--images", "i", "--depth", "d", "--max-partners", "0"], "--max-partners"),
    (["select-nyu", "--labeled", "l", "--raw", "r", "--max-offset", "0"], "--max-offset"),
    (["import-h5", "x.h5", "--size", "4x4"], "--size"),
    (["export-h5", "x", "--webp-quality", "101"], "--webp-quality"),
])
def test_bad_numbers_are_one_line_errors_before_any_work(tmp_path, argv, option):
    out = tmp_path / ("out.h5" if argv[0] == "export-h5" else "out")
    status, err = _run(*argv, "--out", out)
    assert status == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith(f"demon-data: error: argument {option}")
    assert not out.exists()
