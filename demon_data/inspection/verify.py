"""``verify``: every shard against its manifest, every sample against the format."""

from __future__ import annotations

import dataclasses
import tarfile
from pathlib import Path

from tqdm import tqdm

from ..codecs import CODECS
from ..errors import InputError
from ..hashing import sha256_of
from ..sample import IMAGE_STEMS
from ..shards import remote
from ..shards.manifest import MANIFEST
from ..shards.reader import decode_member, manifest_of, resolve_shards, set_folder
from ..shards.remote import shard_problem
from .validate import sample_problems


@dataclasses.dataclass
class VerifyReport:
    shards: int = 0
    samples: int = 0
    problems: list[str] = dataclasses.field(default_factory=list)


def _records(path: Path | None, fileobj=None):
    """Raw records of a tar (a path, or an open ``fileobj``) in member order, grouped by key
    (the part before the first dot)."""
    record: dict = {}
    with tarfile.open(path, "r:", fileobj=fileobj) as archive:
        for member in archive:
            if not member.isfile():
                continue
            key, _, extension = member.name.partition(".")
            if record and key != record["__key__"]:
                yield record
                record = {}
            record["__key__"] = key
            record[extension] = archive.extractfile(member).read()
    if record:
        yield record


def _decode(record: dict) -> dict:
    return {name: value if name == "__key__" else decode_member(name, value) for name, value in record.items()}


def _codec_problems(record: dict, codec: str | None) -> list[str]:
    """Image members in another format than the manifest's codec stores (None: not recorded)."""
    if codec is None:
        return []
    if codec not in CODECS:
        return [f"the manifest's codec {codec!r} is unknown (known: {', '.join(CODECS)})"]
    extension = CODECS[codec].image_format
    stems = sorted({name.split(".")[0] for name in record if name.startswith(IMAGE_STEMS)}, key=lambda s: (len(s), s))
    wrong = [name for name in stems if f"{name}.{extension}" not in record]
    return [f"{', '.join(wrong)} not stored as .{extension}, as the manifest's codec {codec} says"] if wrong else []


def _local_shard(path: Path, expected: dict | None, report: VerifyReport):
    """``(path, None)`` to read a local shard, after its size and sha256 are checked; None when missing."""
    if not path.is_file():
        report.problems.append(f"{path}: shard listed in the manifest is missing")
        return None
    if expected is not None:
        problem = shard_problem(path.stat().st_size, sha256_of(path), expected)
        if problem:
            report.problems.append(f"{path}: {problem}")
    return path, None


def _remote_shard(url: str, expected: dict | None, report: VerifyReport):
    """``(None, file)`` of a remote shard, fetched whole and checked; None when it cannot be fetched."""
    try:
        file, size, sha256 = remote.fetch(url, check=False)
    except InputError as error:
        report.problems.append(str(error))
        return None
    problem = None if expected is None else shard_problem(size, sha256, expected)
    if problem:
        report.problems.append(f"{url}: {problem}")
    return None, file


def _verify_shard(location: str, expected: dict | None, seen: set, report: VerifyReport, bar,
                  codec: str | None = None) -> None:
    opened = (_remote_shard(location, expected, report) if remote.is_remote(location)
              else _local_shard(Path(location), expected, report))
    if opened is None:
        return
    count = 0
    key = None
    try:
        for record in _records(*opened):
            key = record["__key__"]
            count += 1
            bar.update(1)
            if key in seen:
                report.problems.append(f"{location} [{key}]: duplicate key")
            seen.add(key)
            try:
                problems = _codec_problems(record, codec) + sample_problems(_decode(record))
            except Exception as error:  # any undecodable member
                problems = [f"undecodable member ({type(error).__name__}: {error})"]
            report.problems.extend(f"{location} [{key}]: {problem}" for problem in problems)
    except (tarfile.TarError, OSError, EOFError) as error:
        where = f" after [{key}]" if key else ""
        report.problems.append(f"{location}: truncated or corrupt tar{where} ({error})")
    finally:
        if opened[1] is not None:
            opened[1].close()
    report.samples += count
    report.shards += 1
    if expected is not None and count != expected["samples"]:
        report.problems.append(f"{location}: {count} samples, manifest says {expected['samples']}")


def verify(spec: str, progress: bool = True) -> VerifyReport:
    report = VerifyReport()
    manifest = manifest_of(spec)
    if manifest is not None:
        folder = set_folder(spec)
        if not manifest.get("complete", False):
            report.problems.append(f"{folder}{MANIFEST}: the run has not finished (complete is false)")
        shards = [(folder + shard["file"], shard) for shard in manifest["shards"]]
        codec = manifest.get("codec")
        total = sum(shard["samples"] for shard in manifest["shards"])
        expected_shards = manifest["job"]["num_shards"]
        listed = {shard["index"] for shard in manifest["shards"]}
        missing = sorted(set(range(expected_shards)) - listed)
        if missing:
            report.problems.append(f"{folder}{MANIFEST}: shards {missing} of {expected_shards} are not listed")
    else:  # shard files or URLs; a directory without a manifest is the resolver's one-line error
        files = resolve_shards(spec)
        shards = [(file, remote.expected_entry(file) if remote.is_remote(file) else None) for file in files]
        total, codec = None, None
    if not shards:
        raise InputError(f"{spec}: no shards to verify")
    seen: set = set()
    with tqdm(total=total, unit="sample", desc="verify", disable=not progress, dynamic_ncols=True) as bar:
        for location, expected in shards:
            _verify_shard(location, expected, seen, report, bar, codec)
    return report
