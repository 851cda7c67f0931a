"""The training loader: shard mixtures, shuffling, worker/rank streams, augmentation.

Each (rank, worker) pair is one stream: it draws shards with replacement from every shard
set (resampling, so every rank sees an endless, even supply), mixes the sets by weight,
shuffles undecoded records in a buffer, and only then decodes. Every stream is seeded by
(seed, rank, worker), so its sequence is reproducible; a batch carries how many records
its stream had consumed, and a resumed run fast-forwards each stream past that many
records without decoding them. :meth:`TrainStream.__iter__` chains the stages of
:mod:`.stream` (which says which are webdataset's) with this module's per-record steps.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Iterator

import numpy as np
import torch
from webdataset import filters, tariterators

from demon_data.crops import to_intrinsics
from demon_data.errors import InputError
from demon_data.sample import MEMBERS, Sample
from demon_data.setting_fields import parse_size
from demon_data.shards import reader

from .stream import batched, each, mixed, positioned, resampled_shards, shuffled

_MIRROR = np.diag([-1.0, 1.0, 1.0])
_ROTATE = np.diag([-1.0, -1.0, 1.0])
#: ``(member, view number, name)`` of each map a training batch holds: every row of
#: :data:`demon_data.sample.MEMBERS` for each of its ``trained_views``, named ``{stem}{n}``.
TRAINED_MAPS = tuple((member, number, f"{member.stem}{number}") for member in MEMBERS
                     for number in member.trained_views)


@dataclass
class ShardSet:
    urls: list[str]
    weight: float = 1.0


def shard_sets(specs: list[list[str]]) -> list[ShardSet]:
    """``--shards SPEC [WEIGHT]`` arguments to shard sets (directory, brace pattern or glob)."""
    sets = []
    for spec in specs:
        try:
            if len(spec) > 2:
                raise ValueError
            weight = float(spec[1]) if len(spec) > 1 else 1.0
        except ValueError:
            raise InputError(f"--shards {' '.join(spec)}: expected SPEC [WEIGHT]") from None
        if weight < 0:
            raise InputError(f"--shards {' '.join(spec)}: the weight must not be negative")
        sets.append(ShardSet(reader.resolve_shards(spec[0]), weight))
    if not sum(s.weight for s in sets) > 0:
        raise InputError("--shards: all mixture weights are 0")
    return sets


def training_pair(record: dict, size: tuple[int, int], rng: np.random.Generator) -> Sample | None:
    """A decoded record as the pair to train on: a format-1 sample as itself; a scene as one of
    the pairs its verdicts keep, drawn by ``rng`` (None where it keeps none); an N-view sample
    as its key view with one source view drawn by ``rng``, its views first resampled to
    DeMoN's K at ``size`` where the two differ in size or K (docs/conventions.md, "A sample")."""
    sample = reader.record_views(record)
    if "views" not in record["meta.json"]:
        return sample
    if sample.scene_record is not None:
        pairs = sample.pairs()
        return pairs[int(rng.integers(len(pairs)))] if pairs else None
    number = int(rng.choice(sample.source_numbers))
    key, source = sample.key_view, sample.views[number - 1]
    if key.size != source.size or not np.array_equal(key.K, source.K):
        sample = to_intrinsics(sample, size)
    return sample.pair(number)


def usable(pair: Sample | None) -> bool:
    """Training needs a pair (a scene may keep none) with known motion of a defined scale
    (docs/conventions.md, Cameras)."""
    if pair is None:
        return False
    t = pair.motion().t
    return bool(pair.motion_known) and t is not None and float(np.linalg.norm(t)) >= 1e-6


def _maybe(value):
    return None if value is None else np.asarray(value, np.float64)


def to_size(pair: Sample, size: tuple[int, int]) -> dict:
    """The arrays a pair trains on at ``size = (W, H)`` (:data:`TRAINED_MAPS`, ``K``, the
    motion ``R``, ``t``, ``key``); a pair of another size is resampled to DeMoN's K first."""
    if pair.key_view.size != tuple(size):
        pair = to_intrinsics(pair, size)
    motion = pair.motion()
    arrays = {name: getattr(pair.views[number - 1], member.stem) for member, number, name in TRAINED_MAPS}
    return {**arrays, "K": np.asarray(pair.key_view.K, np.float64), "R": _maybe(motion.R), "t": _maybe(motion.t),
            "key": pair.key}


def _flip(arrays: dict, S: np.ndarray, flip_rows: bool) -> dict:
    """Flip every trained map about the principal axis (a camera vector's components change
    sign with the frame); the camera frames change by S = diag(-1, +-1, 1), so R -> S R S,
    t -> S t, and the principal point mirrors."""
    h, w = arrays["image1"].shape[:2]
    index = (slice(None, None, -1) if flip_rows else slice(None), slice(None, None, -1))
    out = dict(arrays)
    for member, _, name in TRAINED_MAPS:
        if arrays.get(name) is not None:
            flipped = arrays[name][index] * np.diag(S) if member.camera_vector else arrays[name][index]
            out[name] = np.ascontiguousarray(flipped)
    K = arrays["K"].copy()
    K[0, 2] = w - K[0, 2]
    if flip_rows:
        K[1, 2] = h - K[1, 2]
    out["K"], out["R"], out["t"] = K, S @ arrays["R"] @ S, S @ arrays["t"]
    return out


def mirror(arrays: dict) -> dict:
    return _flip(arrays, _MIRROR, flip_rows=False)


def rotate180(arrays: dict) -> dict:
    return _flip(arrays, _ROTATE, flip_rows=True)


def augment(arrays: dict, rng: np.random.Generator) -> dict:
    """The authors' augmentation: 180-degree rotation and horizontal mirroring, each half the time."""
    if rng.random() < 0.5:
        arrays = rotate180(arrays)
    if rng.random() < 0.5:
        arrays = mirror(arrays)
    return arrays


def _stacked(member, values: list) -> torch.Tensor:
    """A batch of one member's maps: images (B, 3, H, W) on [0, 1], one-channel maps (B, H, W),
    maps of C channels (B, C, H, W), float32."""
    if member.is_image:
        return torch.from_numpy(np.stack(values)).permute(0, 3, 1, 2).float() / 255
    stacked = torch.from_numpy(np.stack([np.asarray(value, np.float32) for value in values]))
    return stacked if len(member.channels) == 1 else stacked.permute(0, 3, 1, 2)


def collate(items: list[dict]) -> dict:
    """Stack arrays into a batch: each trained map where every item has it (:func:`_stacked`),
    K, R, t (float32) and the keys."""
    batch = {name: _stacked(member, [item[name] for item in items]) for member, _, name in TRAINED_MAPS
             if all(item.get(name) is not None for item in items)}
    stack = lambda n: torch.from_numpy(np.stack([np.asarray(i[n], np.float32) for i in items]))  # noqa: E731
    return {**batch, "K": stack("K"), "R": stack("R"), "t": stack("t"), "key": [i["key"] for i in items]}


def stream_batch(items: list, stream: int) -> dict:
    """A batch of positioned arrays (:func:`collate`); ``"stream"`` is its stream and how many
    records the stream had consumed with its last one, which a checkpoint stores."""
    return {**collate([item.value for item in items]), "stream": (stream, items[-1].position)}


class TrainStream(torch.utils.data.IterableDataset):
    """Endless batches for one rank; DataLoader workers split it into seeded sub-streams.

    ``positions`` maps stream id -> records already consumed (from a checkpoint).
    """

    def __init__(self, sets: list[ShardSet], batch_size: int, size: tuple[int, int], seed: int = 0,
                 rank: int = 0, shuffle_buffer: int = 64, augmentation: bool = True,
                 positions: dict[int, int] | None = None):
        super().__init__()
        self.sets, self.batch_size, self.size, self.seed, self.rank = sets, batch_size, tuple(size), seed, rank
        self.shuffle_buffer, self.augmentation = shuffle_buffer, augmentation
        self.positions = dict(positions or {})

    def stream_id(self) -> int:
        info = torch.utils.data.get_worker_info()
        worker = info.id if info is not None else 0
        return self.rank * 1000 + worker

    def __iter__(self):
        sid = self.stream_id()
        rng = np.random.default_rng([self.seed, sid])  # resampling, mixing and shuffling draw from it in turn
        sources = [tariterators.tarfile_samples(resampled_shards(s.urls, rng)) for s in self.sets]
        records = shuffled(mixed(sources, [s.weight for s in self.sets], rng), self.shuffle_buffer, rng)
        augmentation = [each(augment)] if self.augmentation else []
        batches = filters.pipeline(
            positioned(records, self.positions.get(sid, 0), seed=(self.seed, sid)),
            each(lambda record, _: reader.decode_record(record)),
            each(lambda record, rng: training_pair(record, self.size, rng)),  # the record's generator draws
            filters.select(lambda item: usable(item.value)),                  # a source view, then augments
            each(lambda sample, _: to_size(sample, self.size)),
            *augmentation,
            lambda items: batched(items, self.batch_size),
            filters.map(lambda items: stream_batch(items, sid)),
        )
        return batches if torch.utils.data.get_worker_info() is None else reported(batches)


@dataclass(frozen=True)
class StreamFailure:
    """A DataLoader worker's :class:`InputError`, sent to the main process as a batch: torch
    re-raises a worker's exception with the worker's traceback as its message, which the
    trainer would print in place of the error's one line (the shard's URL and what is wrong)."""

    message: str


def reported(batches: Iterator[dict]) -> Iterator:
    """A worker's batches, then the :class:`InputError` that ended them as a :class:`StreamFailure`."""
    try:
        yield from batches
    except InputError as error:
        yield StreamFailure(str(error))


class TrainLoader(torch.utils.data.DataLoader):
    """The DataLoader of a :class:`TrainStream`: a worker's :class:`StreamFailure` is raised as
    the :class:`InputError` it was, once, and ends every worker of the loader."""

    def __iter__(self):
        batches = super().__iter__()
        for batch in batches:
            if isinstance(batch, StreamFailure):
                del batches  # its workers end now, not with the traceback that holds this frame
                raise InputError(batch.message)
            yield batch


def train_loader(stream: TrainStream, workers: int) -> TrainLoader:
    return TrainLoader(stream, batch_size=None, num_workers=workers,
                       persistent_workers=False, prefetch_factor=2 if workers else None)


def network_size(text: str) -> tuple[int, int]:
    """The network's input size ``WxH`` (``--size``): both sides multiples of 32, any aspect."""
    try:
        return parse_size(text, four_by_three=False, multiple=32)
    except argparse.ArgumentTypeError as error:
        raise InputError(f"--{error}") from None  # the message begins "size ..."
