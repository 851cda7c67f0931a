"""Shard sets read where they live: ``http(s)://`` folders, object stores and any other
``fsspec`` protocol (``s3://``, ``gs://``, ``hf://``, ...), and WebDataset ``pipe:`` commands.

A remote set is the URL of its folder, with ``manifest.json`` beside the shards
(``https://host/sets/rgbd-train/``, ``s3://bucket/sets/rgbd-train``), a shard URL, brace
pattern or (on an object store) glob
(``https://host/sets/rgbd-train/rgbd-train-{000000..000009}.tar``, ``s3://bucket/set/*.tar``),
or a ``pipe:`` command writing one shard to stdout
(``pipe:gsutil cat gs://bucket/set/rgbd-train-{000000..000009}.tar``). An object store's
credentials come from where its ``fsspec`` file system looks for them (for S3: the
``AWS_*`` variables, ``~/.aws``, an instance role; ``AWS_ENDPOINT_URL`` for another S3
server); they are never printed and never written into a manifest.

Every shard is fetched whole before any of its samples is used, its sha256 and size checked
against the manifest beside it while it streams (for a ``pipe:`` command, the manifest is
what the same command gives for ``manifest.json`` in place of the shard's name); a shard that
differs or comes short is a one-line error naming its URL, never read. A connection dropped
mid-shard is resumed where it stopped (an HTTP ``Range`` request, a seek on an object store;
an HTTP server without ranges sends the shard again and the part already read is skipped),
up to :data:`ATTEMPTS` tries.
Importing :mod:`demon_data.shards.reader` installs these openers in WebDataset's URL
table, so plain ``webdataset.WebDataset`` pipelines over such URLs (the trainer's, the
recipe of docs/reading.md) are checked the same way.
"""

from __future__ import annotations

import functools
import hashlib
import http.client
import re
import shlex
import subprocess
import tempfile
import time
import urllib.error
import urllib.request

from ..errors import InputError
from .manifest import parsed_manifest

ATTEMPTS = 4
TIMEOUT_S = 60
CHUNK = 1 << 20
#: Shards larger than this are spooled to a temporary file while they are checked.
IN_MEMORY = 256 << 20
SCHEMES = ("http://", "https://", "pipe:")
#: ``fsspec`` protocols that are local files, read as paths rather than fetched.
LOCAL_PROTOCOLS = ("file", "local")
_PROTOCOL = re.compile(r"^([a-z][a-z0-9+.-]*)://")
_PASSWORD = re.compile(r"(://[^/:@]*):[^/@]*@")


class RemoteShardError(InputError):
    """A shard or manifest that could not be fetched, or differs from its manifest; the
    message names the URL (WebDataset appends the URL to an error's arguments: not shown)."""

    def __init__(self, message: str, missing: bool = False):
        super().__init__(message)
        self.missing = missing  # the server or command says there is no such file

    def __str__(self) -> str:
        return str(self.args[0])


def redact(text: str) -> str:
    """``text`` with the password of any URL in it (``ftp://user:secret@host``) replaced by
    ``***``: what is shown and recorded of a command line or an output's URL."""
    return _PASSWORD.sub(r"\1:***@", text)


def store_protocol(spec) -> str | None:
    """The ``fsspec`` protocol of an object-store URL (``s3`` of ``s3://bucket/set``); None for
    paths, ``http(s)``, ``pipe:`` and local ``file://`` URLs."""
    match = _PROTOCOL.match(spec) if isinstance(spec, str) else None
    if match is None or match.group(1) in ("http", "https", *LOCAL_PROTOCOLS):
        return None
    import fsspec

    return match.group(1) if match.group(1) in fsspec.available_protocols() else None


def is_remote(spec) -> bool:
    return isinstance(spec, str) and (spec.startswith(SCHEMES) or store_protocol(spec) is not None)


def _http_get(url: str, start: int = 0):
    request = urllib.request.Request(url, headers={"Range": f"bytes={start}-"} if start else {})
    return urllib.request.urlopen(request, timeout=TIMEOUT_S)


def _expected_length(response, start: int) -> int | None:
    length = response.headers.get("Content-Length")
    return None if length is None else int(length) + (start if response.status == 206 else 0)


def _fetch_http(url: str, sink) -> tuple[int, str]:
    """Stream ``url`` into ``sink``, resuming a dropped connection; its size and sha256."""
    digest, done, failures = hashlib.sha256(), 0, 0
    while True:
        try:
            with _http_get(url, done) as response:
                total = _expected_length(response, done)
                skip = done if (done and response.status != 206) else 0  # no ranges: skip what we have
                while block := response.read(CHUNK):
                    if skip:
                        block, skip = block[skip:], max(0, skip - len(block))
                    sink.write(block)
                    digest.update(block)
                    done += len(block)
                if total is not None and done < total:
                    raise http.client.IncompleteRead(b"", total - done)
                return done, digest.hexdigest()
        except urllib.error.HTTPError as error:
            raise RemoteShardError(f"{url}: HTTP {error.code} {error.reason}", missing=error.code == 404) from None
        except (OSError, http.client.HTTPException) as error:
            failures += 1
            if failures >= ATTEMPTS:
                raise RemoteShardError(f"{url}: connection failed {ATTEMPTS} times, {done} bytes read "
                                       f"({type(error).__name__}: {error})") from None
            time.sleep(0.1 * 2 ** failures)


def _fetch_store(url: str, sink) -> tuple[int, str]:
    """Stream an object-store ``url`` into ``sink`` through ``fsspec``, reopening it where it
    stopped when a read fails or comes short; its size and sha256."""
    import fsspec

    digest, done, failures = hashlib.sha256(), 0, 0
    while True:
        try:
            with fsspec.open(url, "rb") as file:
                total = getattr(file, "size", None)
                file.seek(done)
                while block := file.read(CHUNK):
                    sink.write(block)
                    digest.update(block)
                    done += len(block)
            if total is not None and done < total:
                raise EOFError(f"{total - done} bytes short")
            return done, digest.hexdigest()
        except FileNotFoundError:
            raise RemoteShardError(f"{url}: no such object", missing=True) from None
        except ImportError as error:  # fsspec names the package that reads this protocol
            raise RemoteShardError(f"{url}: {error}") from None
        except PermissionError as error:
            raise RemoteShardError(f"{url}: access denied ({error})") from None
        except Exception as error:  # the store's client errors (connection, throttling, credentials)
            failures += 1
            if failures >= ATTEMPTS:
                raise RemoteShardError(f"{url}: reading failed {ATTEMPTS} times, {done} bytes read "
                                       f"({type(error).__name__}: {error})") from None
            time.sleep(0.1 * 2 ** failures)


def store_glob(pattern: str) -> list[str]:
    """The object URLs an object-store glob names (``s3://bucket/set/*.tar``), sorted."""
    import fsspec

    protocol = store_protocol(pattern)
    try:
        return sorted(f"{protocol}://{path}" for path in fsspec.filesystem(protocol).glob(pattern))
    except ImportError as error:
        raise RemoteShardError(f"{pattern}: {error}") from None


def pipe_command(url: str) -> str:
    return url[len("pipe:"):]


def _fetch_pipe(url: str, sink) -> tuple[int, str]:
    """Run a ``pipe:`` command into ``sink``, again where it fails; its output's size and sha256."""
    for attempt in range(1, ATTEMPTS + 1):
        sink.seek(0)
        sink.truncate()
        digest, done = hashlib.sha256(), 0
        with tempfile.TemporaryFile() as stderr:
            process = subprocess.Popen(pipe_command(url), shell=True, stdout=subprocess.PIPE, stderr=stderr)
            while block := process.stdout.read(CHUNK):
                sink.write(block)
                digest.update(block)
                done += len(block)
            process.wait()
            stderr.seek(0)
            error = stderr.read().decode(errors="replace").strip().splitlines()
        if process.returncode == 0:
            return done, digest.hexdigest()
        if attempt == ATTEMPTS:
            raise RemoteShardError(f"{url}: the command failed {ATTEMPTS} times (exit status {process.returncode}"
                                   + (f": {error[-1]}" if error else "") + ")", missing=True)
        time.sleep(0.1 * 2 ** attempt)
    raise AssertionError("unreachable")


def _fetcher(url: str):
    if url.startswith("pipe:"):
        return _fetch_pipe
    return _fetch_http if url.startswith(("http://", "https://")) else _fetch_store


def fetch(url: str, expected: dict | None = None, check: bool = True):
    """The shard at ``url`` as a file object positioned at its start, fetched whole; with
    ``check`` and a manifest entry (``bytes``, ``sha256``), one that differs is a
    :class:`RemoteShardError` naming the URL. Returns ``(file, size, sha256)``."""
    sink = tempfile.SpooledTemporaryFile(max_size=IN_MEMORY)
    try:
        size, sha256 = _fetcher(url)(url, sink)
    except BaseException:
        sink.close()
        raise
    if check and expected is not None:
        problem = shard_problem(size, sha256, expected)
        if problem:
            sink.close()
            raise RemoteShardError(f"{url}: {problem}; not used")
    sink.seek(0)
    return sink, size, sha256


def shard_problem(size: int, sha256: str, expected: dict) -> str | None:
    """What is wrong with a shard of ``size`` bytes and ``sha256`` against its manifest entry."""
    if size < expected["bytes"]:
        return f"truncated: {size} bytes, manifest says {expected['bytes']}"
    if size != expected["bytes"]:
        return f"{size} bytes, manifest says {expected['bytes']}"
    if sha256 != expected["sha256"]:
        return "sha256 differs from the manifest (corrupted)"
    return None


# -- manifests beside remote shards --------------------------------------------------------------

def folder_url(spec: str) -> str:
    return spec if spec.endswith("/") else spec + "/"


def manifest_url(shard_url: str) -> str:
    """The manifest beside a shard: its URL, or for ``pipe:`` the command with the shard's
    name (the word ending in ``.tar``) replaced by ``manifest.json``."""
    if shard_url.startswith("pipe:"):
        words = shlex.split(pipe_command(shard_url))
        for index, word in enumerate(words):
            if word.endswith(".tar"):
                words[index] = word.rsplit("/", 1)[0] + "/manifest.json" if "/" in word else "manifest.json"
                return "pipe:" + shlex.join(words)
        return ""
    return shard_url.rsplit("/", 1)[0] + "/manifest.json"


def shard_name(shard_url: str) -> str:
    if shard_url.startswith("pipe:"):
        names = [word for word in shlex.split(pipe_command(shard_url)) if word.endswith(".tar")]
        return names[-1].rsplit("/", 1)[-1] if names else ""
    return shard_url.rsplit("/", 1)[-1]


@functools.lru_cache(maxsize=64)
def read_remote_manifest(url: str, required: bool = True) -> dict | None:
    """The manifest at ``url``; None where it is not there (HTTP 404, a failing ``pipe:``
    command) and not ``required``. A manifest that cannot be fetched otherwise is an error:
    shards are never read unchecked because their manifest's server was down."""
    if not url:
        return None
    try:
        file, _, _ = fetch(url)
    except RemoteShardError as error:
        if required or not error.missing:
            raise
        return None
    with file:
        return parsed_manifest(file.read(), url, RemoteShardError)


def expected_entry(shard_url: str) -> dict | None:
    """The manifest entry of a remote shard, from the manifest beside it (None: no manifest)."""
    manifest = read_remote_manifest(manifest_url(shard_url), required=False)
    if manifest is None:
        return None
    name = shard_name(shard_url)
    entry = next((shard for shard in manifest["shards"] if shard["file"] == name), None)
    if entry is None:
        raise RemoteShardError(f"{shard_url}: not listed in {manifest_url(shard_url)}")
    return entry


#: WebDataset's own openers of the schemes :func:`install` takes over, for writing.
_WEBDATASET_OPENERS: dict = {}


def open_checked(url: str, mode: str = "rb", bufsize: int = 8192, **kw):
    """A WebDataset opener (``gopen_schemes``): a shard read is fetched whole and checked;
    writing goes to WebDataset's own opener (``pipe:`` output), or to ``fsspec`` for an
    object store."""
    if mode != "rb":
        scheme = url.split(":", 1)[0]
        if scheme in _WEBDATASET_OPENERS:
            return _WEBDATASET_OPENERS[scheme](url, mode, bufsize, **kw)
        import fsspec

        return fsspec.open(url, mode).open()
    file, _, _ = fetch(url, expected_entry(url))
    return file


def install() -> None:
    """Read ``http``, ``https``, ``pipe`` and object-store URLs in WebDataset through
    :func:`open_checked` (the object stores: every ``fsspec`` protocol WebDataset has no
    opener of its own for, so its ``sftp``/``scp`` commands stay as they are)."""
    import importlib

    import fsspec

    schemes = importlib.import_module("webdataset.gopen").gopen_schemes  # the package exports gopen() by that name
    for scheme in ("http", "https", "pipe"):
        if schemes[scheme] is not open_checked:
            _WEBDATASET_OPENERS[scheme] = schemes[scheme]
            schemes[scheme] = open_checked
    for protocol in fsspec.available_protocols():
        if protocol not in schemes and protocol not in LOCAL_PROTOCOLS:
            schemes[protocol] = open_checked
