"""Who owns an output directory: one run per task of a job array writes into it at a time.

A run holds ``<manifest>.lock`` (``manifest.json.lock``, or
``manifest.task-0002-of-0008.json.lock`` for task 2 of an array of 8) for as long as it
writes. The file holds a POSIX record lock (``fcntl``) and a JSON record of its holder: host,
pid, start time, task and the block of shards it writes. A second run of the same task, or of
any task whose block of shards overlaps a running one (a single run beside an array, arrays of
different sizes), stops at once with a one-line error naming the holder.

Stale locks. The kernel drops a record lock when its process dies, however it dies, so a
lock file whose lock is free was left by a run that was killed: the next run takes it over
and says whose it was. Pool workers do not inherit the lock (record locks belong to one
process and are not passed on by ``fork``).

Other hosts. On a shared filesystem the lock is kept by the file server (NFS v3 through
lockd, NFS v4, CephFS, GPFS, BeeGFS, Lustre mounted with ``-o flock``), so runs on different
machines exclude each other too; a lock held by a machine that crashed is dropped by the
server when that machine's lease runs out (about 90 s on NFS v4) or it reboots. Where the
filesystem refuses record locks (ENOLCK, EOPNOTSUPP: Lustre without ``flock``, some FUSE
filesystems) the record alone decides, best effort: a holder on this host whose pid is gone
is taken over; a holder on another host cannot be checked from here, so the run stops and
names the file to remove once that run is known to be dead. Lustre's ``-o localflock`` locks
only within one client: there, start each task on one machine only.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from ..errors import InputError

LOCK_SUFFIX = ".lock"
_ATTEMPTS = 5
_UNSUPPORTED = {errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOTSUP, errno.ENOSYS}
#: Lock files this process holds, by path, with their records. Record locks are per process,
#: so a second run inside the same process (threads, tests) is refused here, and these files
#: are never opened again (closing any descriptor of a file drops the process's lock on it).
_HELD: dict[str, dict] = {}


def describe(record: dict | None) -> str:
    """``pid 4711 on host node07 since 2026-12-15 00:10:03 UTC (task 2 of 8)``."""
    if not record:
        return "another run (its details are not written yet)"
    started = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(record.get("started", 0)))
    task = record.get("task", [0, 1])
    text = f"pid {record.get('pid')} on host {record.get('host')} since {started}"
    return text + (f" (task {task[0]} of {task[1]})" if task[1] > 1 else "")


def _busy(path: Path, record: dict | None, hint: str = "wait for it to finish or use another --out") -> InputError:
    return InputError(f"{path}: output directory in use by {describe(record)}; {hint}")


def _read_record(fd: int) -> dict | None:
    try:
        return json.loads(os.pread(fd, 1 << 16, 0) or b"null")
    except ValueError:
        return None  # being written by its holder, or garbage: no holder to name


def _write_record(fd: int, record: dict) -> None:
    os.ftruncate(fd, 0)
    os.pwrite(fd, json.dumps(record, sort_keys=True).encode() + b"\n", 0)
    os.fsync(fd)


def _lock(fd: int) -> bool | None:
    """Try the exclusive lock: True when taken, False when held elsewhere, None when the
    filesystem has no record locks."""
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError as error:
        if error.errno in (errno.EACCES, errno.EAGAIN):
            return False
        if error.errno in _UNSUPPORTED:
            return None
        raise


def _alive_here(record: dict) -> bool:
    """Whether the record's holder is a running process of this host."""
    if record.get("host") != socket.gethostname():
        return False
    try:
        os.kill(int(record["pid"]), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # exists, owned by someone else
    return True


def _open_locked(path: Path) -> tuple[int, dict | None, bool]:
    """Open ``path`` and take its lock; return the descriptor, the previous record and
    whether record locks work here. Raises the one-line busy error when it is held (after a
    few quick retries: another run's overlap check holds a free lock for a moment)."""
    refusals = 0
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            taken = _lock(fd)
            previous = _read_record(fd)
            if taken is False:
                refusals += 1
                if refusals == _ATTEMPTS:
                    raise _busy(path, previous)
                os.close(fd)
                time.sleep(0.02)
                continue
            if taken is None and previous and previous.get("pid") != os.getpid():
                if previous.get("host") != socket.gethostname():
                    raise _busy(path, previous, f"this filesystem has no locks, so remove {path.name} "
                                                "if that run is known to be dead")
                if _alive_here(previous):
                    raise _busy(path, previous)
            try:
                same_file = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same_file = False
            if same_file:  # not unlinked by a holder that finished meanwhile
                return fd, previous, taken is not None
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)


def _holder_of(path: Path) -> dict | None:
    """The record of a running holder of ``path``, or None when nobody holds it."""
    if _key(path) in _HELD:
        return _HELD[_key(path)]
    try:
        fd = os.open(path, os.O_RDWR | os.O_CLOEXEC)
    except FileNotFoundError:
        return None
    try:
        taken = _lock(fd)
        record = _read_record(fd)
    finally:
        os.close(fd)  # drops the lock again if this probe took it
    if taken is None:
        return record if record and (record.get("host") != socket.gethostname() or _alive_here(record)) else None
    return None if taken else record or {}


def refuse_if_running(directory: Path, doing: str) -> None:
    """Raise the one-line busy error if any run holds a lock in ``directory`` (``doing``: what
    would clash with it, e.g. ``"merge"``)."""
    for path in sorted(Path(directory).glob("manifest*" + LOCK_SUFFIX)):
        holder = _holder_of(path)
        if holder is not None:
            raise _busy(path, holder, f"{doing} once it has finished")


def _key(path: Path) -> str:
    return os.path.abspath(path)


def _overlaps(a, b) -> bool:
    return a[0] < b[1] and b[0] < a[1]


@contextmanager
def output_lock(directory: Path, manifest_name: str, shards: range, task: tuple[int, int]):
    """Hold the lock of the task writing ``shards`` under ``manifest_name`` in ``directory``.

    Raises :class:`InputError` naming the holder when the same task, or a task whose shards
    overlap, is running; takes over (and says so on stderr) a lock left by a killed run.
    """
    path = Path(directory) / (manifest_name + LOCK_SUFFIX)
    if _key(path) in _HELD:
        raise _busy(path, _HELD[_key(path)])
    record = {"host": socket.gethostname(), "pid": os.getpid(), "started": round(time.time(), 3),
              "task": list(task), "shards": [shards.start, shards.stop]}
    fd, previous, locks_work = _open_locked(path)
    try:
        _write_record(fd, record)
        _HELD[_key(path)] = record
        for other in sorted(path.parent.glob("manifest*" + LOCK_SUFFIX)):
            if _key(other) == _key(path):
                continue
            holder = _holder_of(other)
            if holder is not None and _overlaps(holder.get("shards", [0, sys.maxsize]), record["shards"]):
                raise _busy(other, holder, "its shards overlap this task's; wait for it or use another --out")
        if previous and previous.get("pid") != os.getpid():
            print(f"{path}: taking over from {describe(previous)}, which is no longer running", file=sys.stderr)
        if not locks_work:
            print(f"{path}: this filesystem has no file locks; only runs on this host are kept apart", file=sys.stderr)
        yield record
    finally:
        _HELD.pop(_key(path), None)
        path.unlink(missing_ok=True)  # while still locked, so no newcomer locks a file being removed
        os.close(fd)
