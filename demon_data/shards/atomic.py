"""Files that appear under their final name only once they are complete."""

from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path

from ..errors import InputError


@contextmanager
def atomic_file(path: Path, suffix: str, mode: str):
    """An open file that appears under ``path`` only once complete.

    It is written as ``path + suffix``, flushed to disk and renamed; an ``OSError`` (full
    disk, read-only folder) removes the partial file and becomes a one-line
    :class:`InputError` naming ``path``.
    """
    temporary = path.with_name(path.name + suffix)
    try:
        with open(temporary, mode) as file:
            yield file
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    except OSError as error:
        temporary.unlink(missing_ok=True)
        raise InputError(f"{path}: cannot write ({error.strerror or error})") from error
