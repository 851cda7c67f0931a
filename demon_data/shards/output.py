"""Where a run's files go: a folder on disk, or an object store (:mod:`.store_output`).

The executor writes every file into :attr:`directory` and then calls :meth:`publish`; for a
folder that is the end of it, for a store the file is uploaded whole. Resume asks the output
which files it already holds (:meth:`size_of`) and which manifests an earlier run left there
(:meth:`previous_manifest`), so the same code resumes a folder and a bucket.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from . import manifest as manifests


class FolderOutput:
    """An output folder on disk: files are written in place and nothing is published."""

    remote = False

    def __init__(self, out):
        self.directory = Path(out)
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except FileExistsError:
            raise InputError(f"{self.directory}: not a directory") from None
        except OSError as error:
            reason = error.strerror or error
            raise InputError(f"{self.directory}: cannot create the output directory ({reason})") from None

    def label(self, name: str) -> Path:
        return self.directory / name

    def prepare(self, names: list[str]) -> None:
        """Nothing to do: the executor removes a folder's leftovers itself."""

    def size_of(self, name: str) -> int | None:
        path = self.directory / name
        return path.stat().st_size if path.is_file() else None

    def previous_manifest(self, name: str) -> dict | None:
        path = self.directory / name
        return manifests.read_manifest(path) if path.exists() else None

    def restore(self, name: str, size: int) -> None:
        """A folder's files are where the executor reads them already."""

    def publish(self, path: Path, keep: bool = True) -> None:
        """A file written in the folder is in place once written."""

    def finish(self, names: list[str]) -> None:
        """Nothing was staged."""


def open_output(out, staging: Path | None = None):
    """The output ``out`` names: an object-store URL (``s3://bucket/set``), staged in
    ``staging`` (default: :func:`.store_output.staging_folder`), or a folder."""
    from .remote import store_protocol

    if store_protocol(out) is not None:  # a URL is text: a Path is always a folder
        from .store_output import StoreOutput

        return StoreOutput(out, staging)
    return FolderOutput(out)
