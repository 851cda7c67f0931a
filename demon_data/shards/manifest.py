"""``manifest.json``: every shard with its units, samples, bytes and sha256, plus the run.

A run of one task writes ``manifest.json``; task ``i`` of a job array of ``n`` writes
``manifest.task-{i}-of-{n}.json``, and :func:`merge` joins those. A manifest is rewritten
atomically after every finished shard, which is what makes a killed run resumable.
"""

from __future__ import annotations

import functools
import json
import platform
from importlib import metadata
from pathlib import Path

from ..errors import EXAMPLES_KEPT, InputError
from .atomic import atomic_file, remove_temporaries

MANIFEST = "manifest.json"
FORMAT_VERSION = 1
_VERSIONED = ("demon-data", "numpy", "torch", "webdataset", "openexr", "pillow", "trimesh", "bpy")


def partial_manifest_name(task_index: int, num_tasks: int) -> str:
    return f"manifest.task-{task_index:04d}-of-{num_tasks:04d}.json"


def package_versions() -> dict[str, str]:
    return dict(_installed_versions())


@functools.cache
def _installed_versions() -> tuple[tuple[str, str], ...]:
    """Looked up once a process: each lookup scans every installed distribution."""
    versions = [("python", platform.python_version())]
    for package in _VERSIONED:
        try:
            versions.append((package, metadata.version(package)))
        except metadata.PackageNotFoundError:
            pass
    return tuple(versions)


JSON_SUFFIX = ".tmp"


def write_json_atomically(path: Path, value) -> None:
    """Write JSON to ``path`` through a temporary file and a rename."""
    with atomic_file(path, JSON_SUFFIX, "w") as file:
        json.dump(value, file, indent=1, sort_keys=True)
        file.write("\n")


def remove_partial_manifests(path: Path) -> None:
    """Delete temporaries of ``path`` that an interrupted rewrite left behind."""
    remove_temporaries(path, JSON_SUFFIX)


def read_manifest(path: Path) -> dict:
    """Load a manifest, naming the file on any problem."""
    try:
        with open(path) as file:
            text = file.read()
    except FileNotFoundError:
        raise InputError(f"{path}: no such manifest") from None
    except OSError as error:
        raise InputError(f"{path}: unreadable manifest ({error})") from None
    return parsed_manifest(text, path)


def parsed_manifest(text, where, error=InputError) -> dict:
    """The manifest in ``text`` (read from ``where``: a path or URL, named in the ``error``
    raised when it is not JSON or not a demon-data manifest)."""
    try:
        manifest = json.loads(text)
    except ValueError as problem:
        raise error(f"{where}: unreadable manifest ({problem})") from None
    if not isinstance(manifest, dict) or "shards" not in manifest or "job" not in manifest:
        raise error(f"{where}: not a demon-data manifest (no 'job' or 'shards')")
    return manifest


#: The unit functions' import paths that manifests written before work units had stable ids
#: name (``job['unit_fn']``), each with the id of the writer it stood for (its registration in
#: demon_data/writers.py). Only old manifests name a path: a new writer has a stable id from the
#: start and adds none.
LEGACY_UNITS = {
    "demon_data.synth.pairs.synth_unit": "synth",
    "render.worker.scenes11_unit": "scenes11",
    "render.blendswap.blendswap_unit": "blendswap",
    "demon_data.pairs.video_job.filter_unit": "video-filter",
    "demon_data.commands.filter_colmap.colmap_unit": "colmap",
    "demon_data.commands.select_nyu.select_unit": "nyu",
    "demon_data.commands.import_h5.import_unit": "h5-import",
}


def unit_id_of_legacy(path: str) -> str:
    """The stable id an old manifest's unit function path stood for (the path if none)."""
    return LEGACY_UNITS.get(path, path)


def job_signature(manifest: dict) -> dict:
    """The part of a manifest that must agree for two runs to share an output directory.

    Manifests written before work units had stable ids name the unit by its function's
    import path (``unit_fn``); that becomes the id it stood for (:data:`LEGACY_UNITS`), so
    they still resume.
    """
    job = manifest["job"]
    if "unit_fn" not in job:
        return job
    job = dict(job)
    path = job.pop("unit_fn")
    job["unit"] = unit_id_of_legacy(path)
    return job


def merge(directory: Path) -> dict:
    """Join the partial manifests of a job array into ``manifest.json`` (:func:`merge_parts`),
    then delete them; refuses while a task that writes into ``directory`` is running (a rerun
    rewrites its partial manifest)."""
    from .lock import refuse_if_running

    directory = Path(directory)
    refuse_if_running(directory, "merge")
    parts = sorted(directory.glob("manifest.task-*-of-*.json"))
    merged = merge_parts(directory, {path.name: read_manifest(path) for path in parts}, directory.joinpath,
                         lambda name: (directory / name).is_file(), (directory / MANIFEST).is_file())
    write_json_atomically(directory / MANIFEST, merged)
    for path in parts:
        path.unlink()
    return merged


def merge_parts(where, parts: dict[str, dict], locate, exists, merged_there: bool) -> dict:
    """The manifest joining a job array's partial manifests ``parts`` (by file name, sorted)
    of the set at ``where``; ``locate(name)`` names a file of the set in messages,
    ``exists(name)`` tells whether it is there, ``merged_there`` whether ``manifest.json`` is.

    Refuses, naming them, partial manifests of different jobs, missing tasks, shards written
    by two tasks, incomplete tasks, shards that are missing and missing shard files.
    """
    if not parts:
        done = " (manifest.json is there already: nothing to merge)" if merged_there else ""
        raise InputError(f"{where}: no partial manifests (manifest.task-*-of-*.json) to merge{done}")
    names = list(parts)
    manifests = list(parts.values())
    first = manifests[0]
    for name, manifest in parts.items():
        if job_signature(manifest) != job_signature(first):
            raise InputError(f"{locate(name)}: belongs to a different job than {names[0]}")
        if not manifest.get("complete"):
            raise InputError(f"{locate(name)}: task {manifest['task']['index']} has not finished")
    num_tasks = first["task"]["count"]
    present = {manifest["task"]["index"] for manifest in manifests}
    missing_tasks = sorted(set(range(num_tasks)) - present)
    if missing_tasks or any(manifest["task"]["count"] != num_tasks for manifest in manifests):
        raise InputError(f"{where}: partial manifests for tasks {missing_tasks} of {num_tasks} are missing")
    shards, owner = {}, {}
    for name, manifest in parts.items():
        for shard in manifest["shards"]:
            if shard["index"] in shards:
                raise InputError(f"{locate(name)}: shard {shard['file']} was also written by {owner[shard['index']]}")
            shards[shard["index"]], owner[shard["index"]] = shard, name
    expected = set(range(first["job"]["num_shards"]))
    gaps = sorted(expected - set(shards))
    if gaps:
        raise InputError(f"{where}: shards {gaps} are in no partial manifest")
    for shard in shards.values():
        if not exists(shard["file"]):
            raise InputError(f"{locate(shard['file'])}: listed in {owner[shard['index']]} but missing")
    merged = {key: value for key, value in first.items()
              if key not in ("task", "shards", "counters", "timings", SKIP_EXAMPLES)}
    merged["shards"] = [shards[index] for index in sorted(shards)]
    merged["counters"] = sum_counters(manifest.get("counters", {}) for manifest in manifests)
    merged["timings"] = sum_counters(manifest.get("timings", {}) for manifest in manifests)
    examples = merge_examples(shard.get(SKIP_EXAMPLES, {}) for shard in merged["shards"])
    if examples:
        merged[SKIP_EXAMPLES] = examples
    merged["complete"] = True
    return merged


#: Counters whose name starts so are merged by their maximum, not summed.
MAXIMUM_PREFIX = "largest "


def sum_counters(dicts) -> dict:
    """Counters of many units or tasks added up (``largest ...`` ones: their maximum)."""
    total: dict = {}
    for counters in dicts:
        for key, value in counters.items():
            if key.startswith(MAXIMUM_PREFIX):
                total[key] = max(total.get(key, value), value)
            else:
                total[key] = total.get(key, 0) + value
    return dict(sorted(total.items()))


#: The manifest key (of the run and of each shard) that names the first skipped files of each
#: ``... skipped: <reason>`` counter.
SKIP_EXAMPLES = "skip_examples"


def merge_examples(dicts) -> dict[str, list[str]]:
    """Skip examples of many units or shards, in their order: the first :data:`EXAMPLES_KEPT`
    distinct ones of each counter (the blocks of one bad scene all name its file). Merging
    shards in index order gives what one task running them all would have kept, so a job
    array's merged manifest equals a single run's."""
    merged: dict[str, list[str]] = {}
    for examples in dicts:
        for key, messages in examples.items():
            kept = merged.setdefault(key, [])
            kept.extend([m for m in dict.fromkeys(messages) if m not in kept][:EXAMPLES_KEPT - len(kept)])
    return dict(sorted(merged.items()))
