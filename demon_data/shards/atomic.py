"""Files and folders that appear under their final name only once they are complete."""

from __future__ import annotations

import glob
import os
import secrets
import shutil
from contextlib import contextmanager
from pathlib import Path

from ..errors import InputError


def temporary_path(path: Path, suffix: str) -> Path:
    """A name beside ``path`` that no other writer uses: ``<name>.<pid>-<random><suffix>``."""
    return path.with_name(f"{path.name}.{os.getpid()}-{secrets.token_hex(4)}{suffix}")


@contextmanager
def atomic_file(path: Path, suffix: str, mode: str):
    """An open file that appears under ``path`` only once complete.

    It is written under a temporary name unique to this process and call
    (``<name>.<pid>-<random><suffix>``, so writers never share one), flushed to disk and
    renamed; an ``OSError`` (full disk, read-only folder) removes the partial file and becomes
    a one-line :class:`InputError` naming ``path``.
    """
    temporary = temporary_path(path, suffix)
    try:
        with open(temporary, mode) as file:
            yield file
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    except OSError as error:
        temporary.unlink(missing_ok=True)
        raise InputError(f"{path}: cannot write ({error.strerror or error})") from error


def remove_temporaries(path: Path, suffix: str) -> None:
    """Delete what interrupted :func:`atomic_file` writes of ``path`` left behind."""
    for leftover in glob.glob(glob.escape(str(path)) + "*" + suffix):
        Path(leftover).unlink(missing_ok=True)


def _is_running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _remove_abandoned(path: Path, suffix: str) -> None:
    """Delete the temporaries of ``path`` (:func:`temporary_path` names) whose process has ended:
    what a killed run left; a running writer's own are kept."""
    for leftover in glob.glob(glob.escape(str(path)) + ".*-*" + suffix):
        pid = Path(leftover).name[len(path.name) + 1:].split("-", 1)[0]
        if pid.isdigit() and not _is_running(int(pid)):
            shutil.rmtree(leftover, ignore_errors=True)


@contextmanager
def atomic_folder(path: Path):
    """A folder, yielded under a temporary name beside ``path``, that appears under ``path``
    only once complete, replacing a folder there (moved aside, then deleted). On any error,
    or a kill, nothing appears at ``path``: the partial folder is removed (one a killed run left
    is removed by the next run); an ``OSError`` becomes a one-line :class:`InputError` naming
    ``path``."""
    path = Path(path)
    for suffix in (".part", ".old"):
        _remove_abandoned(path, suffix)
    temporary = temporary_path(path, ".part")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary.mkdir()
        yield temporary
        _replace_folder(temporary, path)
    except BaseException as error:
        shutil.rmtree(temporary, ignore_errors=True)
        if isinstance(error, OSError):
            raise InputError(f"{path}: cannot write ({error.strerror or error})") from error
        raise


def _replace_folder(new: Path, path: Path) -> None:
    """Rename ``new`` to ``path``; a folder already there is renamed aside first and deleted after."""
    if not path.exists():
        os.replace(new, path)
        return
    old = temporary_path(path, ".old")
    os.replace(path, old)
    os.replace(new, path)
    shutil.rmtree(old, ignore_errors=True)
