"""The lines of a pair index: one JSON object per sample, enough to make it again.

Every line holds ``key``, ``source``, ``scene``, ``frames``, the set's ``name`` and
``split``, the ``writer`` (the job's unit id), the ``codec`` and ``content_sha256`` (the
decoded sample: every image and depth, K and motion; equal samples hash equal whichever
lossless codec stored them). Then, by writer:

- a video filter (``video-filter``): ``sequence`` (the folder inside the source's root, as
  the writer's job listed it), ``reader`` (the reader's options), ``settings`` (the filter's),
  ``size``, ``seed``, ``scores`` and ``source_files`` (relative path -> sha256 of every file
  the sample was made from), and for an N-view sample ``view_scores`` (each source view's
  scores against the key frame, in view order) and ``depth_all`` where the set stores every
  view's depth, and for a scene (``--scene-views``) ``scene_views``, ``scene_min_rotation``
  and ``untrusted`` (the scene's own, as its ``meta.json`` holds them); never the writer's root;
- a generated set (synth, Scenes11, Blendswap): ``command``, ``params`` (the job's options
  and seed) and ``unit`` (the work unit that made the sample), so ``rebuild`` re-renders
  exactly the units of the lines it is given. Paths in the options (Blendswap's scenes,
  Scenes11's assets) are written ``{"$path": "relative/to/their/common/folder"}``, joined to
  ``rebuild --root`` on the receiver's machine.
"""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np

from ..shards.reader import decode_record
from ..sources.files import SOURCE_FILES
from ..writers import FROM_OPTIONS, FROM_SOURCES, find_writer, rebuilt

def content_sha256(decoded: dict) -> str:
    """The sha256 of a decoded record's content: every array member (images, depth, normals)
    by name, shape and bytes, and the geometry of ``meta.json`` (K, R, t, poses, views)."""
    digest = hashlib.sha256()
    for name in sorted(key for key in decoded if not key.startswith("__") and key != "meta.json"):
        value = decoded[name]
        if isinstance(value, np.ndarray):
            digest.update(f"{name.split('.')[0]}{value.shape}{value.dtype}".encode())
            digest.update(np.ascontiguousarray(value).tobytes())
    meta = decoded["meta.json"]
    geometry = {key: meta.get(key) for key in ("K", "R", "t", "pose1", "pose2", "views", "keyview", "motion_known",
                                                "metric_scale")}
    digest.update(json.dumps(geometry, sort_keys=True).encode())
    return digest.hexdigest()


#: How a path of a generated set's options is written in the index: relative, to be rooted.
PATH = "$path"


def _absolute_paths(value) -> list[str]:
    if isinstance(value, dict):
        return [path for item in value.values() for path in _absolute_paths(item)]
    if isinstance(value, list):
        return [path for item in value for path in _absolute_paths(item)]
    return [value] if isinstance(value, str) and os.path.isabs(value) else []


def _map_strings(value, change):
    if isinstance(value, dict):
        if set(value) == {PATH}:
            return change(value)
        return {key: _map_strings(item, change) for key, item in value.items()}
    if isinstance(value, list):
        return [_map_strings(item, change) for item in value]
    return change(value) if isinstance(value, str) else value


def portable_params(params: dict) -> dict:
    """A job's options with each absolute path made ``{"$path": relative}`` to the folder
    that holds them all (the writer's machine's paths never reach the index)."""
    paths = _absolute_paths(params)
    if not paths:
        return params
    base = os.path.commonpath([path if os.path.isdir(path) else os.path.dirname(path) for path in paths])
    return _map_strings(params, lambda text: {PATH: os.path.relpath(text, base).replace(os.sep, "/")}
                        if isinstance(text, str) and os.path.isabs(text) else text)


def rooted_params(params: dict, root: str | None, where: str) -> dict:
    """Options of an index line with its ``{"$path": ...}`` entries joined to ``root``."""
    def join(value):
        if not isinstance(value, dict):
            return value
        if root is None:
            raise ValueError(f"{where}: its options name files ({value[PATH]}); give --root, the folder holding them")
        return os.path.join(root, value[PATH])

    return _map_strings(params, join)


def _unit_of(writer: str, meta: dict, shard: dict, job: dict) -> int:
    """The work unit a sample came from: its generator's record, else the shard's only unit."""
    registered = find_writer(writer)
    field = registered.unit_field if registered else None
    if field and field in meta.get("generator", {}):
        return int(meta["generator"][field])
    start, stop = shard["units"]
    if stop - start != 1:
        raise ValueError(f"{shard['file']} [{meta.get('scene')}]: its unit is not recorded")
    return start


def index_line(record: dict, shard: dict, manifest: dict) -> dict:
    """The index line of one raw record of ``shard`` of a set with ``manifest``."""
    from ..inspection.card import portable

    decoded = decode_record(record)
    meta = decoded["meta.json"]
    job = manifest["job"]
    writer = job.get("unit")
    line = {"key": record["__key__"], "source": meta["source"], "scene": meta["scene"], "frames": meta["frames"],
            "name": job["name"], "split": job["split"], "writer": writer, "codec": manifest.get("codec"),
            "content_sha256": content_sha256(decoded)}
    params = job["params"]
    how = rebuilt(writer)
    if how == FROM_SOURCES:
        unit = _unit_of(writer, meta, shard, job)
        line.update(sequence=params["sequences"][unit], reader=params["reader"], settings=params["settings"],
                    size=params["size"], seed=params["seed"], scores=meta.get("scores", {}),
                    source_files=(meta.get("extra") or {}).get(SOURCE_FILES))
        if len(meta["frames"]) > 2:
            line["view_scores"] = [view.get("scores", {}) for view in meta["views"][1:]]
        if params.get("depth_all"):
            line["depth_all"] = True
        if params.get("scene_views"):
            line.update(scene_views=params["scene_views"],
                        scene_min_rotation=meta["generator"]["scene_min_rotation"],
                        untrusted=meta.get("untrusted", []))
    elif how == FROM_OPTIONS:
        line.update(command=portable(manifest.get("command", [])), params=portable_params(params),
                    unit=_unit_of(writer, meta, shard, job))
    return line
