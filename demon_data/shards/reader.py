"""Reading shards with the plain ``webdataset`` library and this project's decoders.

Every command that reads shards takes a *spec*: a directory (resolved through its
``manifest.json``), a brace pattern (``out/synth-train-{000000..000009}.tar``) or a glob
(``out/*.tar``), the URL of a set's folder (its ``manifest.json`` beside the shards) or of
shards (a brace pattern; on an object store also a glob) over ``http(s)://`` or an object
store's ``fsspec`` protocol (``s3://``, ``gs://``, ``hf://``, ...), a WebDataset ``pipe:``
command, or a list of those. Remote shards are fetched whole and checked against their
manifest before any sample is used (:mod:`.remote`).
"""

from __future__ import annotations

import glob
from pathlib import Path

import braceexpand
import webdataset as wds

from .. import codecs
from ..errors import InputError
from ..sample import IMAGE_EXTENSIONS, Sample, member_of
from . import remote
from .manifest import MANIFEST, read_manifest

remote.install()

#: Decoders of members the sample format does not declare (:data:`demon_data.sample.MEMBERS`), by extension.
_UNDECLARED_DECODERS = {
    **{extension: codecs.decode_image for extension in IMAGE_EXTENSIONS},
    "exr": codecs.decode_depth,
    "json": codecs.decode_json,
}


def decode_member(key: str, data: bytes):
    """A WebDataset decoder (``.decode(decode_member)``) for the members of a sample.

    Each member the sample format declares (:data:`demon_data.sample.MEMBERS`) is decoded as
    declared: images as ``[H, W, 3]`` uint8, depth as exact float32 ``[H, W]``, normals as
    ``[H, W, 3]`` float32. ``meta.json`` comes back as a dict, other images and EXRs as an
    image and a ``Z`` channel; other members are left as bytes.
    """
    name = key.lstrip(".").lower()  # webdataset passes ".normals1.exr"
    member = member_of(name)
    if member is not None:
        return member.decode(data)
    decoder = _UNDECLARED_DECODERS.get(name.rsplit(".", 1)[-1])
    return None if decoder is None else decoder(data)


def decode_record(record: dict) -> dict:
    """Decode every member of a raw WebDataset record; a member that fails to decode is an
    :class:`InputError` naming the shard, the sample key and the member."""
    decoded = {}
    for name, value in record.items():
        if name.startswith("__"):
            decoded[name] = value
            continue
        try:
            result = decode_member(name, value)
        except Exception as error:
            raise InputError(
                f"{record.get('__url__', '?')} [{record.get('__key__', '?')}]: cannot decode {name} ({error})"
            ) from None
        decoded[name] = value if result is None else result
    return decoded


def _corrupt_shard(error: Exception) -> bool:
    """WebDataset's handler for tar-level errors (it appends the stream and URL to the args);
    a remote shard's own error (:mod:`.remote`) already names its URL."""
    if isinstance(error, InputError):
        raise InputError(str(error.args[0])) from None
    url = error.args[-1] if len(error.args) >= 2 else "?"
    detail = error.args[0] if error.args else type(error).__name__
    raise InputError(f"{url}: truncated or corrupt shard ({detail})") from None


def resolve_shards(spec) -> list[str]:
    """The shard files a spec names, in order; an error naming the spec when there are none."""
    if isinstance(spec, (list, tuple)):
        return [path for item in spec for path in resolve_shards(item)]
    text = str(spec)
    if remote.is_remote(text):
        files = _remote_shards(text)
        if not files:
            raise InputError(f"{text}: names no shards")
        return files
    path = Path(text)
    if path.is_dir():
        manifest_path = path / MANIFEST
        if not manifest_path.exists():
            partial = sorted(path.glob("manifest.task-*.json"))
            hint = " (run 'demon-data merge' to join the partial manifests)" if partial else ""
            raise InputError(f"{manifest_path}: no manifest in this directory{hint}")
        manifest = read_manifest(manifest_path)
        files = [str(path / shard["file"]) for shard in manifest["shards"]]
    elif "{" in text:
        files = list(braceexpand.braceexpand(text))
    elif _is_glob(text):
        files = sorted(glob.glob(text))
    else:
        if not path.exists():
            raise InputError(f"{text}: no such file or directory")
        files = [text]
    if not files:
        raise InputError(f"{text}: names no shards")
    return files


def _is_glob(text: str) -> bool:
    return any(character in text for character in "*?[")


def _is_folder_url(text: str) -> bool:
    return (not text.startswith("pipe:") and "{" not in text and not _is_glob(text)
            and not text.endswith(".tar"))


def _remote_shards(text: str) -> list[str]:
    """The shard URLs of a remote spec: a folder's from the manifest beside them, an object
    store's glob from its listing, else the URL or command with its braces expanded."""
    if _is_folder_url(text):
        folder = remote.folder_url(text)
        return [folder + shard["file"] for shard in remote.read_remote_manifest(folder + MANIFEST)["shards"]]
    if _is_glob(text) and remote.store_protocol(text):
        return remote.store_glob(text)
    return list(braceexpand.braceexpand(text))


def set_folder(spec) -> str:
    """Where a set's shards lie, ending in ``/``: its directory, or its folder URL."""
    text = str(spec)
    return remote.folder_url(text) if remote.is_remote(text) else str(Path(text)) + "/"


def manifest_of(spec) -> dict | None:
    """The manifest of a spec that names a set's folder (a directory or an ``http(s)`` folder
    URL); None for shard files, patterns and ``pipe:`` commands."""
    text = str(spec)
    if remote.is_remote(text):
        return remote.read_remote_manifest(remote.folder_url(text) + MANIFEST) if _is_folder_url(text) else None
    path = Path(text) / MANIFEST
    return read_manifest(path) if path.is_file() else None


def raw_dataset(spec, **webdataset_options) -> wds.WebDataset:
    """A plain ``webdataset.WebDataset`` over the spec's shards, its members left as bytes.

    Options go to ``WebDataset`` (e.g. ``shardshuffle``, ``nodesplitter``, ``resampled``);
    by default shards are read in order, once, every one of them in every process (no split
    among the ranks of a distributed run: a rank reading a whole set, as the trainer's set-up
    does, reads it all), and shards without samples (every unit of a block skipped) are allowed.
    """
    webdataset_options.setdefault("shardshuffle", False)
    webdataset_options.setdefault("nodesplitter", None)
    webdataset_options.setdefault("empty_check", False)
    webdataset_options.setdefault("handler", _corrupt_shard)
    return wds.WebDataset(resolve_shards(spec), **webdataset_options)


def pair_dataset(spec, **webdataset_options) -> wds.WebDataset:
    """:func:`raw_dataset` decoding samples of either format (:func:`decode_record`)."""
    return raw_dataset(spec, **webdataset_options).map(decode_record)


def _named(record: dict, error: Exception) -> InputError:
    return InputError(f"{record.get('__url__', '?')} [{record.get('__key__', '?')}]: {error}")


def record_views(record: dict) -> Sample:
    """A decoded record of either format as a :class:`Sample` (format 1: 2 views)."""
    try:
        return Sample.from_decoded(record)
    except (KeyError, TypeError, ValueError) as error:
        raise _named(record, f"not a valid sample ({type(error).__name__}: {error})") from None


def record_pairs(record: dict) -> list[Sample]:
    """A decoded record as pairs, each a 2-view :class:`Sample`: a format-1 sample as itself, an
    N-view sample as its key view with each source view (docs/conventions.md, "A sample",
    reading as pairs)."""
    sample = record_views(record)
    try:
        return sample.pairs()
    except ValueError as error:
        raise _named(record, error) from None


def iter_samples(spec):
    """Every sample of the spec as a :class:`Sample` (N views), in shard order."""
    for record in pair_dataset(spec):
        yield record_views(record)


def iter_pair_samples(spec):
    """Every pair of the spec as a 2-view :class:`Sample` (:meth:`Sample.pair`), in shard
    order: each format-1 sample, and each N-view sample's key view with each of its source views."""
    for record in pair_dataset(spec):
        yield from record_pairs(record)
