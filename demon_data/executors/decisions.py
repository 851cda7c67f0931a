"""The decision record (``--decisions FILE.jsonl``): one JSON line per candidate a writer judged.

A candidate's line is made where it is judged (:mod:`demon_data.decision_lines`: ``kept``,
``rejected``); this module stamps it with its unit and writes and joins the files.

A unit that records (its function called with ``record=True``) returns its lines in
:attr:`UnitResult.decisions <demon_data.executors.job.UnitResult>`, in the order it decided.
Each shard's lines are written beside the shard, atomically, before the manifest lists the
shard (``<shard>.decisions.jsonl``; the shard's manifest entry names it under ``decisions``),
so a killed run leaves no half-written record and a resumed one finds what its earlier run
decided. At the end of a run the task's shards' lines are joined, in shard and unit order,
into the file the user named, again through a temporary file and a rename.

Every line starts with the record's ``schema`` version and the ``unit`` that decided;
``measurements`` hold every name measured for any line of the file, null where a candidate
was not measured (or the value is not a finite number). ``docs/conventions.md`` (Decisions)
describes the fields.
"""

from __future__ import annotations

import collections
import json
import math
from pathlib import Path

from ..decision_lines import line_key
from ..errors import InputError
from ..shards.atomic import atomic_file, remove_temporaries

#: The version of the lines' fields (docs/conventions.md, Decisions).
SCHEMA = 1
#: The manifest key of a shard entry that names its decision lines.
ENTRY = "decisions"
PART_SUFFIX = ".part"


def plain(value):
    """``value`` as JSON holds it: numpy scalars and arrays as numbers and lists, NaN and
    infinities as null."""
    if isinstance(value, dict):
        return {str(key): plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(item) for item in value]
    if hasattr(value, "tolist"):  # numpy and torch values
        return plain(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def unit_lines(unit: int, decisions: list[dict]) -> list[dict]:
    """A unit's lines, each led by the schema version and the unit."""
    return [{"schema": SCHEMA, "unit": unit, **plain(line)} for line in decisions]


def sidecar_name(shard_file: str) -> str:
    """The name of a shard's decision lines: ``synth-train-000003.decisions.jsonl``."""
    return f"{shard_file.removesuffix('.tar')}.decisions.jsonl"


def write_sidecar(directory: Path, shard_file: str, lines: list[dict]) -> dict:
    """Write one shard's ``lines`` beside it (atomically); return its manifest entry."""
    name = sidecar_name(shard_file)
    path = Path(directory) / name
    with atomic_file(path, PART_SUFFIX, "w") as file:
        for line in lines:
            file.write(json.dumps(line, sort_keys=False, allow_nan=False) + "\n")
    return {"file": name, "lines": len(lines), "bytes": path.stat().st_size}


def remove_partial_sidecars(directory: Path, shard_files: list[str]) -> None:
    """Delete what interrupted :func:`write_sidecar` calls left."""
    for shard_file in shard_files:
        remove_temporaries(Path(directory) / sidecar_name(shard_file), PART_SUFFIX)


def has_sidecar(directory: Path, entry: dict) -> bool:
    """Whether a shard entry names decision lines that are on disk with their recorded size."""
    recorded = entry.get(ENTRY)
    if not recorded:
        return False
    path = Path(directory) / recorded["file"]
    return path.is_file() and path.stat().st_size == recorded["bytes"]


def task_part(path: Path, task_index: int, num_tasks: int) -> Path:
    """Where task ``task_index`` of a job array writes its part of ``path``:
    ``decisions.task-0001-of-0004.jsonl`` (``demon-data merge --decisions`` joins them)."""
    path = Path(path)
    if num_tasks == 1:
        return path
    return path.with_name(f"{path.stem}.task-{task_index:04d}-of-{num_tasks:04d}{path.suffix}")


def _read(directory: Path, entry: dict):
    path = Path(directory) / entry[ENTRY]["file"]
    try:
        with open(path) as file:
            for text in file:
                yield json.loads(text)
    except (OSError, ValueError) as error:
        raise InputError(f"{path}: unreadable decision lines ({error})") from None


def assemble(directory: Path, entries: list[dict], target: Path) -> collections.Counter:
    """Join the decision lines of shard ``entries`` (in their index order) into ``target``,
    each line's ``measurements`` holding every name any line measured (null where it was not);
    return the number of lines per decision (``kept``) and per reason (``rejected: <reason>``)."""
    entries = sorted(entries, key=lambda entry: entry["index"])
    missing = [entry["file"] for entry in entries if not has_sidecar(directory, entry)]
    if missing:
        raise InputError(f"{Path(directory) / missing[0]}: shard written without its decision lines "
                         f"(rerun the writer with --decisions)")
    names: dict[str, None] = {}
    for entry in entries:
        for line in _read(directory, entry):
            names.update(dict.fromkeys(line.get("measurements") or {}))
    counts = collections.Counter()
    target = Path(target)
    if target.parent != Path("."):
        target.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(target, PART_SUFFIX, "w") as file:
        for entry in entries:
            for line in _read(directory, entry):
                if "measurements" in line:
                    measured = line["measurements"] or {}
                    line["measurements"] = {name: measured.get(name) for name in names}
                counts[line_key(line)] += 1
                file.write(json.dumps(line, allow_nan=False) + "\n")
    return counts
