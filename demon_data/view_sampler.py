"""Views drawn from scene records at training time: a key view and N - 1 source views per item.

The plain iterator under the trainer's scene stream (:mod:`demon_model.scene_stream`); docs/scenes.md,
"Views drawn at training time". A sampler holds every scene of its shards undecoded (a scene
is a few MB: the bytes of the shards, shared by forked loader workers until written to) and
the ``[K, K]`` matrix of the pairs its :class:`~demon_data.view_limits.ViewLimits` admit. An
item is drawn from its own generator, seeded by (seed, stream, position): N uniformly from
the range, then a key view uniformly among the views of every scene with at least N - 1
admitted partners (so each such view is equally likely, whatever its scene's size), then
N - 1 of its admitted partners without replacement, in the order drawn. Only the drawn
views' members are decoded. Every source view satisfies the limits with the key view; two
source views are not compared with each other (the key-view convention of an N-view sample).

Because an item depends on nothing but its seed, stream and position, a stream resumed at
position P gives exactly the items after P, and streams (a rank's DataLoader workers, the
ranks) draw independently.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Iterator

import numpy as np

from demon_data.errors import InputError
from demon_data.sample import MEMBER_NAME, Sample
from demon_data.scene_record import SceneRecord
from demon_data.shards import reader
from demon_data.view_limits import ViewLimits

#: Entries of a scene's meta.json that a drawn item does not carry (they describe all K views).
_SCENE_ONLY = ("measurements", "untrusted", "extra")


@dataclasses.dataclass
class Scene:
    """One scene record: its undecoded members, its decoded meta.json and what the limits admit."""

    raw: dict
    meta: dict
    admits: np.ndarray


def read_scenes(urls: list[str]) -> list[tuple[dict, dict]]:
    """Every record of the shards ``urls`` as ``(raw members, meta)``; a record that is no scene
    is a one-line error naming it."""
    scenes = []
    for raw in reader.raw_dataset(urls):
        meta = json.loads(raw["meta.json"])
        if "measurements" not in meta:
            raise InputError(f"{raw.get('__url__', '?')} [{raw['__key__']}]: not a scene record (no measurements); "
                             "views are drawn from scenes (--scene-views)")
        scenes.append(({k: v for k, v in raw.items() if not k.startswith("__") or k in ("__key__", "__url__")}, meta))
    return scenes


def is_scene_set(urls: list[str]) -> bool:
    """Whether the first record of the shards ``urls`` is a scene record; False where that
    shard cannot be read, so the stream that reads it names the fault (once, in a distributed
    run: the trainer's ranks agree on a failing loader, where every rank would fail here)."""
    try:
        first = next(iter(reader.raw_dataset(urls[:1])), None)
    except InputError:
        return False
    return first is not None and "measurements" in json.loads(first["meta.json"])


def _range(views: int | tuple[int, int]) -> tuple[int, int]:
    low, high = (views, views) if isinstance(views, int) else views
    if not 2 <= low <= high:
        raise InputError(f"views {low}..{high}: an item has at least 2 views (a key view and a source view)")
    return low, high


class ViewSampler:
    """Items of ``views`` views (a count, or an inclusive ``(low, high)`` range) drawn from
    ``scenes`` (:func:`read_scenes`) under ``limits``."""

    def __init__(self, scenes: list[tuple[dict, dict]], limits: ViewLimits, views: int | tuple[int, int] = 2):
        self.low, self.high = _range(views)
        records = [SceneRecord.from_meta(meta) for _, meta in scenes]
        self.scenes = [Scene(raw, meta, limits.admitted(record)) for (raw, meta), record in zip(scenes, records)]
        if not any(scene.admits.any() for scene in self.scenes):
            raise InputError(f"view limits: {limits.shortfall(records)}" if records else "no scene records")
        partners = [(s, i, int(row.sum())) for s, scene in enumerate(self.scenes) for i, row in enumerate(scene.admits)]
        self.keys = {n: [(s, i) for s, i, count in partners if count >= n - 1] for n in range(self.low, self.high + 1)}
        short = [n for n, keys in self.keys.items() if not keys]
        if short:
            most = max(count for _, _, count in partners)
            raise InputError(f"views {short[0]}: no key view has {short[0] - 1} admitted partners under the view "
                             f"limits (the most: {most})")

    def draw(self, rng: np.random.Generator) -> tuple[int, list[int]]:
        """A scene (its index) and the 0-based views of one item, key view first."""
        n = int(rng.integers(self.low, self.high + 1))
        keys = self.keys[n]
        s, key = keys[int(rng.integers(len(keys)))]
        partners = np.flatnonzero(self.scenes[s].admits[key])
        return s, [key, *(int(j) for j in rng.choice(partners, n - 1, replace=False))]

    def item(self, s: int, views: list[int]) -> Sample:
        """Views ``views`` of scene ``s`` as an N-view sample, key view first, only they decoded."""
        record = reader.decode_record(subset(self.scenes[s].raw, self.scenes[s].meta, views))
        return reader.record_views(record)

    def items(self, seed: int, stream: int = 0, start: int = 0) -> Iterator[tuple[int, np.random.Generator, Sample]]:
        """Endlessly ``(position, generator, item)`` of stream ``stream`` after its first ``start``
        items; the item's generator, past its draws, is there for what follows (augmentation)."""
        position = start
        while True:
            position += 1
            rng = np.random.default_rng([seed, stream, position])
            yield position, rng, self.item(*self.draw(rng))


def subset(raw: dict, meta: dict, views: list[int]) -> dict:
    """An undecoded N-view record of the 0-based ``views`` of a scene, renumbered from 1 in that
    order (the first is the key view), its key naming the scene's key and the views' frames."""
    numbers = {view + 1: position for position, view in enumerate(views, 1)}
    members = {}
    for name, value in raw.items():
        match = MEMBER_NAME.match(name)
        if match and int(match[2]) in numbers:
            members[f"{match[1]}{numbers[int(match[2])]}.{match[3]}"] = value
    chosen = {k: v for k, v in meta.items() if k not in _SCENE_ONLY}
    chosen.update(views=[meta["views"][v] for v in views], keyview=1)
    if isinstance(meta.get("frames"), list):
        chosen["frames"] = [meta["frames"][v] for v in views]
    key = f"{raw['__key__']}-" + "-".join(str(v + 1) for v in views)
    return {**members, "meta.json": json.dumps(chosen).encode(), "__key__": key, "__url__": raw.get("__url__", "?")}
