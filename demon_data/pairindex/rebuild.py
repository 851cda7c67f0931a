"""``demon-data rebuild``: the samples of a pair index made again from a user's own copy.

The index's lines are grouped into work units (a video sequence with one reader, filter and
size; a generated set's work unit), so the executor writes them as shards with a manifest,
resumable like any writer. A video unit checks every source file the index names against its
sha256 under ``--root`` (a missing or different file skips the samples made from it, named
in the summary; ``strict`` stops at the first), reads the sequence with the source's own
reader and makes the listed pairs as the filter did (no filtering again: the index says which
pairs). A generated unit runs the writer's unit with the stored options and keeps the listed
samples. Every sample made is compared with the index's ``content_sha256``.
"""

from __future__ import annotations

import collections
import functools
import json
import os

from ..errors import InputError, Skip, count_skip
from ..executors import Job, UnitResult
from ..shards.reader import decode_member
from ..sources.files import file_sha256
from ..writers import FROM_OPTIONS, FROM_SOURCES, find_writer, rebuilt
from .lines import content_sha256, rooted_params

#: What a rebuild skips and counts (``samples skipped: <reason>``; a re-rendered Blendswap
#: block whose scene changed: ``blocks skipped: <reason>``).
SKIPPED_UNITS = ("samples", "blocks")
#: The counter of rebuilt samples whose content is not the index's (the rebuild then fails).
DIFFER = "samples differ from the index"


def read_index(path: str) -> list[dict]:
    """The lines of a pair index; a line that is not a JSON object with a key names the file and line."""
    lines = []
    try:
        with open(path) as file:
            for number, text in enumerate(file, 1):
                if not text.strip():
                    continue
                try:
                    line = json.loads(text)
                except ValueError as error:
                    raise InputError(f"{path}:{number}: not a JSON line ({error})") from None
                if not isinstance(line, dict) or "key" not in line or "writer" not in line:
                    raise InputError(f"{path}:{number}: not a pair-index line (no 'key' or 'writer')")
                lines.append(line)
    except OSError as error:
        raise InputError(f"{path}: cannot read the pair index ({error.strerror or error})") from None
    if not lines:
        raise InputError(f"{path}: the pair index has no lines")
    return lines


def group_of(line: dict) -> str:
    """The work unit a line belongs to, as canonical JSON (equal for lines of one unit)."""
    how = rebuilt(line["writer"])
    if how == FROM_SOURCES:
        fields = ("source", "sequence", "reader", "settings", "size", "split", "seed", "codec")
    elif how == FROM_OPTIONS:
        fields = ("writer", "params", "unit")
    else:
        fields = ("writer",)
    return json.dumps({"writer": line["writer"], **{field: line.get(field) for field in fields}}, sort_keys=True)


def groups(lines: list[dict]) -> list[str]:
    """The index's work units in the order of their first line."""
    return list(dict.fromkeys(group_of(line) for line in lines))


@functools.lru_cache(maxsize=4)
def _index(path: str, sha256: str) -> dict[str, list[dict]]:
    by_group = collections.defaultdict(list)
    for line in read_index(path):
        by_group[group_of(line)].append(line)
    return dict(by_group)


def job(index: str, root: str | None, strict: bool) -> Job:
    """The rebuild of ``index`` (its lines read in every unit, keyed by the index's sha256)."""
    lines = read_index(index)
    units = groups(lines)
    first = lines[0]
    params = {"index": os.path.abspath(index), "index_sha256": file_sha256(index),
              "root": None if root is None else os.path.abspath(root), "strict": strict}
    return Job(name=first["name"], split=first["split"], num_units=len(units), units_per_shard=1, unit_fn=rebuild_unit,
               unit_id="rebuild", params=params, unit_names=[json.loads(unit).get("sequence") or
                                                              json.loads(unit)["writer"] for unit in units],
               progress_counters=("samples",))


def rebuild_unit(params: dict, unit: int, *, record: bool = False) -> UnitResult:
    """Work unit ``unit``: the samples of one group of index lines, compared with the index (a
    rebuild judges nothing, so ``record`` adds no lines)."""
    by_group = _index(params["index"], params["index_sha256"])
    name = groups([line for lines in by_group.values() for line in lines])[unit]
    lines = by_group[name]
    result = UnitResult(counters=collections.Counter({"index lines": len(lines)}))
    writer = lines[0]["writer"]
    how = rebuilt(writer)
    if how == FROM_SOURCES:
        made = _video_samples(params, lines, result)
    elif how == FROM_OPTIONS:
        made = _generated_samples(params, lines, result)
    else:
        for line in lines:
            count_skip(result.counters, result.examples, f"samples skipped: writer {writer} reads files you keep",
                       f"{line['key']}: made by {writer}; rerun it on your copy of its input")
        made = {}
    for line in lines:
        record = made.get(line["key"])
        if record is None:
            continue
        decoded = {name: value if name == "__key__" else decode_member(name, value) for name, value in record.items()}
        if content_sha256(decoded) == line["content_sha256"]:
            result.count("samples equal to the index")
        else:
            count_skip(result.counters, result.examples, DIFFER, f"{line['key']}: its content differs from the index")
        result.records.append(record)
        result.count("samples")
    return result


def _check_files(root: str, line: dict) -> None:
    """Raise a :class:`Skip` naming the first source file of ``line`` that is missing under
    ``root`` or whose sha256 differs from the index's."""
    for files in (line.get("source_files") or {}).values():
        for relative, sha256 in files.items():
            path = os.path.join(root, relative)
            if not os.path.isfile(path):
                raise Skip("source file missing", f"{path}: missing (the index lists it for {line['key']})")
            if file_sha256(path) != sha256:
                raise Skip("source file differs", f"{path}: sha256 differs from the index (used by {line['key']})")


def _video_samples(params: dict, lines: list[dict], result: UnitResult) -> dict[str, dict]:
    from ..pairs.decoded_frames import Frames
    from ..pairs.presets import FilterSettings
    from ..pairs.samples import filter_generator, make_sample, stores_source_depth
    from ..sources.frames import SequenceError
    from ..sources.registry import get_source

    if params["root"] is None:
        raise InputError(f"{params['index']}: a video set's samples need --root, the folder holding its sources")
    usable = []
    for line in lines:
        try:
            _check_files(params["root"], line)
            usable.append(line)
        except Skip as skip:
            if params["strict"]:
                raise InputError(str(skip)) from None
            count_skip(result.counters, result.examples, f"samples skipped: {skip.reason}", skip)
    if not usable:
        return {}
    first = usable[0]
    try:
        sequence = get_source(first["source"]).read(params["root"], first["sequence"], first["reader"])
    except SequenceError as error:
        if params["strict"]:
            raise InputError(str(error)) from None
        for line in usable:
            count_skip(result.counters, result.examples, f"samples skipped: {error.reason}", error)
        return {}
    frames = {frame.name: index for index, frame in enumerate(sequence.frames)}
    decoded = Frames(sequence, 8, "cpu", result.counters, result.examples, params["strict"])
    settings = FilterSettings.from_dict(first["settings"])
    source_depth = stores_source_depth(settings, bool(first.get("depth_all")))
    made = {}
    for line in usable:
        missing = [frame for frame in line["frames"] if frame not in frames]
        if missing:
            message = f"{os.path.join(params['root'], first['sequence'])}: no frame {missing[0]} (used by {line['key']})"
            if params["strict"]:
                raise InputError(message)
            count_skip(result.counters, result.examples, "samples skipped: frame not in the sequence", message)
            continue
        indices = [frames[frame] for frame in line["frames"]]
        if any(decoded.get(index) is None for index in indices):
            continue  # counted as "frames skipped: <reason>", naming the file
        if line.get("scene_views"):
            from ..jobs.video_scenes import rebuilt_scene

            made[line["key"]] = rebuilt_scene(sequence, indices, line, params["root"]).encode(line.get("codec"))
            continue
        generator = filter_generator(settings, first["size"], first["split"], first["seed"], len(indices))
        made[line["key"]] = make_sample(sequence, _view_group(indices, line), decoded, first["size"], source_depth,
                                        generator, params["root"]).encode(line.get("codec"))
    return made


def _view_group(indices: list[int], line: dict):
    """The key frame and partners of an index line of a video set, with the scores the line
    keeps for each partner (``view_scores``; a pair's ``scores``)."""
    from ..pairs.engine import Pair
    from ..pairs.views import ViewGroup

    key, *partners = indices
    scores = line.get("view_scores") or [line.get("scores", {})]
    return ViewGroup(key, [Pair(key, j, partner) for j, partner in zip(partners, scores)])


def _generated_samples(params: dict, lines: list[dict], result: UnitResult) -> dict[str, dict]:
    unit_fn = find_writer(lines[0]["writer"]).unit
    try:
        options = rooted_params(lines[0]["params"], params["root"], params["index"])
    except ValueError as error:
        raise InputError(str(error)) from None
    made = unit_fn(options, lines[0]["unit"], record=False)
    result.counters.update({key: value for key, value in made.counters.items() if " skipped: " in key})
    result.examples.update(made.examples)
    wanted = {line["key"] for line in lines}
    return {record["__key__"]: record for record in made.records if record["__key__"] in wanted}
