"""Writing a set to an object store (``--out s3://bucket/set``, ``gs://``, ``hf://``, any
``fsspec`` protocol): each file is made in a local staging folder, then published whole.

A run writes exactly what it writes into a folder, into the staging folder
(:func:`staging_folder`: ``--staging DIR``, else under the user's cache directory keyed by the
URL), and publishes each file as soon as it is complete, in the order that keeps the store
consistent: a shard's decision lines, then the shard, then the manifest that lists them. Each
file is one whole-object upload (an S3 PUT, or a multipart upload that the store makes visible
only when it is completed), so an object is complete or absent; for protocols without atomic
writes (:data:`ATOMIC_PROTOCOLS` lists those that have them) the file is uploaded under a
temporary name (``<name>.<pid>-<random>.part``) and moved. The staged copy of a shard or
manifest is deleted once uploaded; decision lines stay staged until the run has joined them
into its record. The manifest is published first, before any work, so a bucket or prefix that
cannot be written stops the run at once with a line naming it.

Resume reads the store: one listing of the prefix gives every object's size, the manifests
found there the shards an earlier run completed; a shard listed with its size is not made
again, and the decision lines those shards name are fetched into the staging folder for the
record. Leftover temporaries of this task's files are deleted from the store.

What is protected where. The output lock (:mod:`.lock`) is taken on the staging folder, so two
runs of one task (or of overlapping tasks) on one machine exclude each other. Nothing locks
the store itself: runs on different machines must be the tasks of one job array (disjoint
shards, each its own partial manifest, as on disk) or run one after the other.

Credentials come from where the store's client looks for them and never pass through here;
a URL's password (``ftp://user:secret@host/...``) is shown and recorded as ``***``.
"""

from __future__ import annotations

import fnmatch
import hashlib
import os
import re
import secrets
import shutil
import tempfile
import time
from pathlib import Path

from ..errors import InputError
from . import manifest as manifests
from . import remote

#: Protocols whose uploads are atomic: an object appears only once its upload completed.
ATOMIC_PROTOCOLS = frozenset({"s3", "s3a", "gs", "gcs", "az", "abfs", "abfss", "adl", "oss", "hf"})
PART_SUFFIX = ".part"
PARTIAL_MANIFESTS = "manifest.task-*-of-*.json"


def staging_folder(url: str, staging: Path | None = None) -> Path:
    """Where a run to ``url`` stages its files: ``staging`` if given, else
    ``$XDG_CACHE_HOME/demon-data/staging/<url as a name>-<hash>`` (``~/.cache`` by default)."""
    if staging is not None:
        return Path(staging)
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    readable = re.sub(r"[^A-Za-z0-9._-]+", "_", remote.redact(url))[:80]
    return cache / "demon-data" / "staging" / f"{readable}-{hashlib.sha256(url.encode()).hexdigest()[:12]}"


def _reason(error: BaseException) -> str:
    return (getattr(error, "strerror", None) or str(error) or type(error).__name__).splitlines()[0]


class StoreOutput:
    """A set's folder on an object store, written through a local staging folder."""

    remote = True

    def __init__(self, url: str, staging: Path | None = None):
        import fsspec

        self.url = str(url).rstrip("/")
        self.shown = remote.redact(self.url)
        self.protocol = remote.store_protocol(self.url)
        try:
            self.fs, self.root = fsspec.core.url_to_fs(self.url)
        except ImportError as error:  # fsspec names the package this protocol needs
            raise InputError(f"{self.shown}: {error}") from None
        self.directory = staging_folder(self.url, staging)
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            reason = error.strerror or error
            raise InputError(f"{self.directory}: cannot create the staging folder ({reason})") from None
        self.sizes: dict[str, int] = {}

    def label(self, name: str) -> str:
        return f"{self.shown}/{name}"

    def _path(self, name: str) -> str:
        return f"{self.root.rstrip('/')}/{name}"

    def _call(self, name: str, doing: str, action):
        """Run a store ``action`` on ``name``, again on a transient error; a missing bucket,
        denied access, a missing package or repeated failure is one line naming the URL."""
        for attempt in range(1, remote.ATTEMPTS + 1):
            try:
                return action()
            except (FileNotFoundError, PermissionError, ImportError) as error:
                raise InputError(f"{self.label(name)}: cannot {doing} ({_reason(error)})") from None
            except Exception as error:  # the client's errors: connection, throttling
                if attempt == remote.ATTEMPTS:
                    raise InputError(f"{self.label(name)}: {doing} failed {remote.ATTEMPTS} times "
                                     f"({type(error).__name__}: {_reason(error)})") from None
                time.sleep(0.1 * 2 ** attempt)

    def prepare(self, names: list[str]) -> None:
        """List the store's objects with their sizes (one listing) and delete the leftover
        temporaries of ``names`` (this task's files) that an interrupted run left there."""
        self.fs.invalidate_cache(self.root)
        listing = self._call("", "list", self._listing)
        self.sizes = {entry["name"].rstrip("/").rsplit("/", 1)[-1]: entry["size"]
                      for entry in listing if entry.get("type") == "file"}
        for leftover in [key for key in self.sizes for name in names
                         if key.startswith(name + ".") and key.endswith(PART_SUFFIX)]:
            self.delete(leftover)

    def _listing(self) -> list[dict]:
        try:
            return self.fs.ls(self.root, detail=True)
        except FileNotFoundError:  # nothing there yet; a missing bucket shows at the first upload
            return []

    def size_of(self, name: str) -> int | None:
        return self.sizes.get(name)

    def previous_manifest(self, name: str) -> dict | None:
        """The manifest ``name`` in the store, if the listing holds it."""
        if name not in self.sizes:
            return None
        data = self._call(name, "read", lambda: self.fs.cat_file(self._path(name)))
        return manifests.parsed_manifest(data, self.label(name))

    def restore(self, name: str, size: int) -> None:
        """Make the staged copy of ``name`` the store's: fetched where the store holds it with
        ``size`` bytes and the staged one differs, removed where the store lacks it."""
        path = self.directory / name
        if self.sizes.get(name) != size:
            path.unlink(missing_ok=True)
        elif not path.is_file() or path.stat().st_size != size:
            self.fetch(name, path)

    def fetch(self, name: str, path: Path) -> None:
        """Download the object ``name`` to ``path``."""
        self._call(name, "read", lambda: self.fs.get_file(self._path(name), str(path)))

    def delete(self, name: str) -> None:
        self._call(name, "delete", lambda: self.fs.rm_file(self._path(name)))
        self.sizes.pop(name, None)

    def publish(self, path: Path, keep: bool = False) -> None:
        """Upload the complete file ``path`` under its name, whole; delete the staged copy
        unless ``keep``."""
        path = Path(path)
        try:
            self._upload(path)
            self.sizes[path.name] = path.stat().st_size
        finally:
            if not keep:
                path.unlink(missing_ok=True)
        if path.name.startswith("manifest"):
            remote.read_remote_manifest.cache_clear()  # this process's readers see the new one

    def _upload(self, path: Path) -> None:
        target = self._path(path.name)
        if self.protocol in ATOMIC_PROTOCOLS:
            self._call(path.name, "write", lambda: self.fs.put_file(str(path), target))
        else:
            temporary = f"{target}.{os.getpid()}-{secrets.token_hex(4)}{PART_SUFFIX}"
            self._call(path.name, "write", lambda: self.fs.put_file(str(path), temporary))
            self._call(path.name, "write", lambda: self.fs.mv(temporary, target))

    def finish(self, names: list[str]) -> None:
        """Delete the staged files of ``names`` once the run has used them."""
        for name in names:
            (self.directory / name).unlink(missing_ok=True)


def merge(url: str) -> dict:
    """:func:`.manifest.merge` of a job array's partial manifests in the store at ``url``:
    ``manifest.json`` published, then the partial manifests deleted. Refuses while a task
    stages its files for ``url`` on this machine (runs elsewhere cannot be seen from here)."""
    from .lock import refuse_if_running

    store = StoreOutput(url, Path(tempfile.mkdtemp(prefix="demon-data-merge-")))
    try:
        default_staging = staging_folder(store.url)
        if default_staging.is_dir():
            refuse_if_running(default_staging, "merge")
        store.prepare([])
        parts = sorted(name for name in store.sizes if fnmatch.fnmatch(name, PARTIAL_MANIFESTS))
        merged = manifests.merge_parts(store.shown, {name: store.previous_manifest(name) for name in parts},
                                       store.label, lambda name: name in store.sizes,
                                       manifests.MANIFEST in store.sizes)
        manifests.write_json_atomically(store.directory / manifests.MANIFEST, merged)
        store.publish(store.directory / manifests.MANIFEST)
        for name in parts:
            store.delete(name)
        return merged
    finally:
        shutil.rmtree(store.directory, ignore_errors=True)


def fetch_files(url: str, names: list[str], directory: Path) -> None:
    """Download the objects ``names`` of the set at ``url`` into ``directory``."""
    store = StoreOutput(url, directory)
    for name in names:
        store.fetch(name, Path(directory) / name)
