"""Files that appear under their final name only once they are complete."""

from __future__ import annotations

import glob
import os
import secrets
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
