"""Remote shards under the loaders a trainer runs: DataLoaders of two workers and two ranks read
a set served by a real HTTP server on 127.0.0.1 (tests/remote_server.py) with faults injected.

The training stream is endless and resampled (demon_model/data.py): each (rank, worker)
stream draws shards with replacement in an order fixed by (seed, rank, worker). So "no sample
repeated or lost" means: the first items of each rank's loader, with their streams and
positions, are those the same loader gives on the set's local folder. Where the data is
intact after the fault (a transfer cut off once and resumed, a slow server within the
timeout) they are; where it is not (connections reset every time, a server too slow, a
truncated or corrupt shard, a missing one), the loader raises the one-line error naming the
shard's URL once, whichever worker met it, and the trainer (one process or two under
torchrun) exits with it, status 2, by itself."""

import itertools
import json
import multiprocessing
import os
import re
import shutil
import subprocess
import sys
import time

import pytest

from demon_data.errors import InputError
from demon_data.shards import remote
from demon_model import data, distributed, runlog
from demon_model.train import main as train_main
from forked import run_forked_command
from remote_server import no_backoff, serve, synth_set  # noqa: F401  (fixtures)
from test_deploy_torchrun import _free_port

ITEMS = 16  # per rank: two passes' worth of the 8-sample set
WORKERS = 2
PAUSE_S, TIMEOUT_S = 0.03, 0.4  # a slow server: every 4 KiB within the timeout, a whole shard beyond it


def drawn(spec: str, rank: int, items: int = ITEMS) -> list[tuple]:
    """The first ``items`` of rank ``rank``'s loader of two workers, one record a batch: each
    record's key with its stream and position."""
    stream = data.TrainStream(data.shard_sets([[spec]]), 1, (64, 64), rank=rank, shuffle_buffer=4,
                              augmentation=False)
    return [(batch["key"][0], *batch["stream"]) for batch in
            itertools.islice(data.train_loader(stream, WORKERS), items)]


@pytest.fixture
def short_timeout(monkeypatch):
    monkeypatch.setattr(remote, "TIMEOUT_S", TIMEOUT_S)


def names(folder) -> list[str]:
    return [path.name for path in sorted(folder.glob("*.tar"))]


@pytest.fixture(params=["cut off once", pytest.param("slow", marks=pytest.mark.slow)])
def intact(request, synth_set, serve, short_timeout):
    """``intact()`` -> the set's URL on a new server with a fault the reader recovers from."""
    if request.param == "cut off once":
        return lambda: serve(synth_set.parent, drops={name: 1 for name in names(synth_set)}) + "set/"
    slow = {name: PAUSE_S for name in [*names(synth_set), "manifest.json"]}
    return lambda: serve(synth_set.parent, pauses=slow) + "set/"


@pytest.fixture(scope="module")
def drawn_from_the_folder(synth_set) -> dict[int, list[tuple]]:
    """Each rank's :func:`drawn` on the set's local folder, the reference of every recovered fault."""
    return {rank: drawn(str(synth_set), rank) for rank in (0, 1)}


def test_two_workers_of_each_rank_draw_from_a_recovered_fault_what_they_draw_from_the_folder(drawn_from_the_folder,
                                                                                           intact):
    for rank, local in drawn_from_the_folder.items():
        assert drawn(intact(), rank) == local
        assert {stream for _, stream, _ in local} == {rank * 1000, rank * 1000 + 1}  # both workers drew


DAMAGE = {
    "truncated": (lambda data: data[: len(data) // 3], "truncated: "),
    "corrupt": (lambda data: data[:3000] + bytes([data[3000] ^ 0xFF]) + data[3001:],
                "sha256 differs from the manifest (corrupted); not used"),
    "missing": (None, "HTTP 404 File not found"),
}
FAULTS = ["reset", "too slow", *DAMAGE]


def faulty(fault: str, synth_set, serve, tmp_path) -> tuple[str, str, str]:
    """The URL of a copy of the set with ``fault`` in its first shard; that shard's URL and
    the problem its error line gives."""
    copy = tmp_path / "served" / "set"
    shutil.copytree(synth_set, copy)
    bad = sorted(copy.glob("*.tar"))[0]
    if fault in DAMAGE:
        damage, problem = DAMAGE[fault]
        if damage is None:
            bad.unlink()
        else:
            bad.write_bytes(damage(bad.read_bytes()))
        url = serve(copy.parent) + "set/"
    elif fault == "reset":
        url, problem = serve(copy.parent, resets={bad.name: 10 ** 6}) + "set/", "connection failed 4 times"
    else:
        url, problem = serve(copy.parent, pauses={bad.name: 4 * TIMEOUT_S}) + "set/", "timed out"
    return url, url + bad.name, problem


def one_line_naming(message: str, shard: str, problem: str) -> bool:
    return "\n" not in message and message.startswith(f"{shard}: ") and problem in message \
        and message.count(shard) == 1


@pytest.mark.parametrize("fault", FAULTS)
def test_a_fault_met_by_a_worker_is_raised_once_as_its_line_naming_the_url(fault, synth_set, serve, tmp_path,
                                                                            short_timeout):
    url, shard, problem = faulty(fault, synth_set, serve, tmp_path)
    for rank in (0, 1):
        start = time.monotonic()
        with pytest.raises(InputError) as raised:
            drawn(url, rank, items=10 ** 6)
        assert one_line_naming(str(raised.value), shard, problem), str(raised.value)
        assert time.monotonic() - start < 60
        assert multiprocessing.active_children() == []  # the loader's workers have ended


def as_rank(rank: int, port: int) -> None:
    """This process as rank ``rank`` of two meeting at ``port``, as torchrun sets up each of its ranks."""
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), LOCAL_RANK=str(rank),
                      WORLD_SIZE="2")


def forked_ranks(target, *args) -> list[int]:
    """``target(rank, port, *args)`` in two processes forked from this one, ranks 0 and 1 meeting
    at a free port; their exit statuses once both have ended."""
    port, context = _free_port(), multiprocessing.get_context("fork")
    ranks = [context.Process(target=target, args=(rank, port, *args)) for rank in (0, 1)]
    for process in ranks:
        process.start()
    for process in ranks:
        process.join(timeout=300)
    return [process.exitcode for process in ranks]


def _rank(rank: int, port: int, fails_at: int | None, folder: str) -> None:
    """One of two gloo processes taking items through :func:`distributed.agreed`; rank 1's
    loader fails at ``fails_at``; what it took and how it stopped go to ``{folder}/{rank}.json``."""
    as_rank(rank, port)
    processes = distributed.start("cpu")

    def loader():
        for item in itertools.count():
            if rank == 1 and item == fails_at:
                raise InputError("http://127.0.0.1/set/a.tar: truncated")
            yield item

    taken, stopped = [], None
    try:
        for item in distributed.agreed(loader(), processes):
            taken.append(item)
            if len(taken) == 5:
                break
    except (InputError, distributed.StoppedElsewhere) as error:
        stopped = f"{type(error).__name__}: {error}"
    processes.close()
    with open(os.path.join(folder, f"{rank}.json"), "w") as file:
        json.dump({"taken": taken, "stopped": stopped}, file)


@pytest.mark.parametrize("fails_at", [None, 3])
def test_a_loader_failing_on_one_rank_stops_both_at_that_step_named_by_the_first(tmp_path, fails_at):
    assert forked_ranks(_rank, fails_at, str(tmp_path)) == [0, 0]  # both ended by themselves
    outcome = [json.loads((tmp_path / f"{rank}.json").read_text()) for rank in (0, 1)]
    if fails_at is None:
        assert outcome == [{"taken": [0, 1, 2, 3, 4], "stopped": None}] * 2
    else:
        assert outcome == [{"taken": [0, 1, 2], "stopped": "InputError: http://127.0.0.1/set/a.tar: truncated"},
                           {"taken": [0, 1, 2], "stopped": "StoppedElsewhere: "}]


TRAIN = ["--size", "64x64", "--batch-size", "2", "--width", "0.125", "--workers", str(WORKERS), "--no-tensorboard",
         "--stage", "joint", "--device", "cpu", "--threads", "1", "--shuffle-buffer", "4", "--log-every", "1"]


def train(shards: str, out, steps: int, ranks: int = 1) -> subprocess.CompletedProcess:
    """The trainer on ``shards``, to its end by itself: one rank in a process of its own forked
    from a clean one (:mod:`forked`), two ranks as the command under torchrun (gloo); its exit
    status and standard error."""
    argv = ["--shards", shards, "--out", str(out), "--steps", str(steps), *TRAIN]
    if ranks == 1:
        return run_forked_command(train_main, argv)
    launcher = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", str(ranks),
                "--master-port", str(_free_port())]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": os.pathsep.join(sys.path)}
    return subprocess.run([*launcher, "-m", "demon_model.train", *argv], capture_output=True, text=True, env=env,
                          timeout=300)


def _train_rank(rank: int, port: int, argv: list[str]) -> None:
    """One of two gloo ranks of the trainer."""
    as_rank(rank, port)
    train_main(argv)


def train_two_forked_ranks(shards: str, out, steps: int) -> list[int]:
    """The trainer's two ranks (gloo, two loader workers each) forked from this process, which
    has imported torch and the trainer already; their exit statuses. The launcher and its
    report are torchrun's (:func:`train`); here the ranks' training is what is tested."""
    import torch._dynamo  # noqa: F401  (every optimiser step imports it: once here, not once a rank)

    return forked_ranks(_train_rank, ["--shards", shards, "--out", str(out), "--steps", str(steps), *TRAIN])


def assert_stopped_by(result: subprocess.CompletedProcess, shard: str, problem: str) -> None:
    """The run ended with one line naming ``shard``, printed once, and no trainer traceback."""
    lines = [line for line in result.stderr.splitlines() if shard in line]
    assert len(lines) == 1 and re.search(rf"error: {re.escape(shard)}: .*{re.escape(problem)}", lines[0]), \
        result.stderr[-3000:]
    assert "demon_model" not in "".join(re.findall(r'File ".*"', result.stderr))


@pytest.mark.slow
@pytest.mark.parametrize("fault", ["reset", "corrupt"])  # every fault's line: the loader tests above
def test_the_trainer_with_two_workers_stops_at_a_fault_with_its_line(fault, synth_set, serve, tmp_path):
    url, shard, problem = faulty(fault, synth_set, serve, tmp_path)
    result = train(url, tmp_path / "run", steps=50)
    assert result.returncode == 2
    assert_stopped_by(result, shard, problem)
    assert "Traceback" not in result.stderr


@pytest.mark.slow
def test_two_ranks_of_two_workers_train_from_a_recovered_fault_as_from_the_folder(synth_set, serve, tmp_path):
    url = serve(synth_set.parent, drops={name: 1 for name in names(synth_set)}) + "set/"
    losses = []
    for name, shards in (("folder", str(synth_set)), ("url", url)):
        assert train_two_forked_ranks(shards, tmp_path / name, steps=3) == [0, 0]
        losses.append([row["joint/loss"] for row in runlog.read(tmp_path / name / "train.csv")[1]])
    assert len(losses[0]) == 3 and losses[0] == losses[1]


@pytest.mark.slow
@pytest.mark.parametrize("fault", ["missing"])
def test_two_ranks_stop_at_a_fault_either_meets_with_its_line_once(fault, synth_set, serve, tmp_path):
    url, shard, problem = faulty(fault, synth_set, serve, tmp_path)
    result = train(url, tmp_path / "run", steps=50, ranks=2)
    assert result.returncode != 0  # torchrun's own status (1) once a rank has failed
    assert "2" in re.findall(r"exitcode\s*:\s*(-?\d+)", result.stderr)  # torchrun's report of the ranks
    assert_stopped_by(result, shard, problem)
