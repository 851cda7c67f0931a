"""Torch datasets over scene records: views drawn at training time (:mod:`demon_data.view_sampler`).

:class:`SceneViews` gives N-view items (for a multi-view trainer); :class:`ScenePairStream`
gives the trainer's batches of pairs drawn under the view limits, the batches
:class:`~demon_model.data.TrainStream` gives for pair shards. Both number their streams as the
trainer's stream does (``rank * 1000 + worker``) and resume each at the position a
checkpoint stored (items consumed), so ``python -m demon_model.train --shards SCENES`` resumes
exactly. The scenes are read once, in the process that builds the dataset; forked loader
workers share them.
"""

from __future__ import annotations

from typing import Iterator

import torch
from webdataset import filters

from demon_data.errors import InputError
from demon_data.view_limits import ViewLimits
from demon_data.view_sampler import ViewSampler, is_scene_set, read_scenes

from .data import ShardSet, augment, batched, each, reported, stream_batch, to_size, usable
from .stream import Positioned


def _stream_id(rank: int) -> int:
    info = torch.utils.data.get_worker_info()
    return rank * 1000 + (0 if info is None else info.id)


class SceneViews(torch.utils.data.IterableDataset):
    """Endless ``(stream, position, sample)`` items of a :class:`ViewSampler` for one rank;
    ``positions`` maps stream id -> items already consumed."""

    def __init__(self, sampler: ViewSampler, seed: int = 0, rank: int = 0, positions: dict[int, int] | None = None):
        super().__init__()
        self.sampler, self.seed, self.rank = sampler, seed, rank
        self.positions = dict(positions or {})

    def positioned(self) -> tuple[int, Iterator[Positioned]]:
        """This stream's id and its items as :class:`~demon_model.stream.Positioned` samples."""
        sid = _stream_id(self.rank)
        items = self.sampler.items(self.seed, sid, self.positions.get(sid, 0))
        return sid, (Positioned(position, rng, sample) for position, rng, sample in items)

    def __iter__(self):
        sid, items = self.positioned()
        return ((sid, item.position, item.value) for item in items)


class ScenePairStream(SceneViews):
    """The trainer's batches of pairs (a key view and one source view the limits admit with
    it), at ``size``, augmented as :class:`~demon_model.data.TrainStream` augments."""

    def __init__(self, sampler: ViewSampler, batch_size: int, size: tuple[int, int], augmentation: bool = True,
                 **stream):
        super().__init__(sampler, **stream)
        self.batch_size, self.size, self.augmentation = batch_size, tuple(size), augmentation

    def __iter__(self):
        sid, items = self.positioned()
        augmentation = [each(augment)] if self.augmentation else []
        batches = filters.pipeline(
            items,
            filters.select(lambda item: usable(item.value)),
            each(lambda sample, _: to_size(sample, self.size)),
            *augmentation,
            lambda positioned: batched(positioned, self.batch_size),
            filters.map(lambda positioned: stream_batch(positioned, sid)),
        )
        return batches if torch.utils.data.get_worker_info() is None else reported(batches)


def holds_scenes(sets: list[ShardSet]) -> bool:
    """Whether the shard sets hold scene records (their first records tell); a mixture of
    scene and pair sets is a one-line error."""
    kinds = {is_scene_set(s.urls) for s in sets}
    if len(kinds) > 1:
        raise InputError("--shards: scene sets and pair sets do not mix; train on one kind")
    if True in kinds and len(sets) > 1:
        raise InputError("--shards: views are drawn from one scene set; give its shards as one SPEC")
    return kinds == {True}


def pair_stream(sets: list[ShardSet], limits: ViewLimits, batch_size: int, size: tuple[int, int], seed: int,
                rank: int, augmentation: bool, positions: dict[int, int] | None) -> ScenePairStream:
    """The trainer's stream of pairs drawn from the scene set ``sets[0]`` under ``limits``."""
    sampler = ViewSampler(read_scenes(sets[0].urls), limits, 2)
    return ScenePairStream(sampler, batch_size, size, augmentation, seed=seed, rank=rank, positions=positions)
