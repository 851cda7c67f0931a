"""Stages of an endless, reproducible record stream: plain functions over iterators.

The training loader (:mod:`.data`) chains them: draw shards with replacement
(:func:`resampled_shards`), read the drawn shards' records, mix the shard sets by weight
(:func:`mixed`), shuffle in a buffer (:func:`shuffled`), number the records and give each
its own generator (:func:`positioned`), then map each record (:func:`each`) and batch
(:func:`batched`).

What comes from webdataset and why the rest does not:

- Reading the drawn shards is webdataset's ``tariterators.tarfile_samples`` (opening each
  URL, with this project's remote openers, expanding the tar, grouping members by key). It
  asks for the next URL only once the record after a shard's last is asked for, so each
  shard is drawn in its turn among the mixer's and the shuffle's draws.
- Per-record maps and filters are webdataset's ``filters.map`` and ``filters.select``, and
  the chain is its ``filters.pipeline``.
- Resampling, mixing and shuffling are this module's own. A stream's order is one sequence
  of draws from one numpy generator seeded by (seed, stream), shared by the three stages in
  the order they ask for records; a checkpoint stores only how many records a stream had
  consumed, and a restart replays the same draws to skip that many. webdataset's
  ``ResampledShards``, ``RandomMix`` and ``shuffle`` each draw from a Python ``random``
  generator of their own (``RandomMix`` from the global one, ``ResampledShards`` by default
  from a seed including the process id and the time), and ``shuffle`` takes two records per
  one it gives while its buffer fills, so neither the order nor its replay would be kept.
- Batching is this module's own: webdataset's ``batched`` gives a full batch only when the
  next sample has arrived, so every batch would wait for a record of the one after it.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace
from typing import Any, Callable, Iterable, Iterator

import numpy as np
from webdataset import filters


def resampled_shards(urls: list[str], rng: np.random.Generator) -> Iterator[dict]:
    """Shards drawn with replacement, endlessly, each drawn only when asked for; as
    webdataset's shard lists give them (``{"url": ...}``)."""
    while True:
        yield {"url": urls[int(rng.integers(len(urls)))]}


def mixed(sources: list[Iterator], weights: list[float], rng: np.random.Generator) -> Iterator:
    """Endlessly the next item of a source drawn with probability proportional to its weight;
    a source of weight 0 is never advanced."""
    p = np.array(weights, np.float64)
    p /= p.sum()
    while True:
        yield next(sources[int(rng.choice(len(sources), p=p))])


def shuffled(items: Iterable, buffer: int, rng: np.random.Generator) -> Iterator:
    """Items in random order through a buffer of ``buffer``: once it is full, each new item
    takes the place of one drawn from it, which is given. (An endless input never empties it.)"""
    pool = []
    for item in items:
        if len(pool) < buffer:
            pool.append(item)
            continue
        i = int(rng.integers(buffer))
        yield pool[i]
        pool[i] = item


@dataclass(frozen=True)
class Positioned:
    """A record on its way through the per-record stages: how many records its stream had
    consumed with it (what a checkpoint stores), the generator of its own random draws,
    and what has become of it so far."""

    position: int
    rng: np.random.Generator
    value: Any


def positioned(records: Iterable, start: int, seed: tuple[int, ...]) -> Iterator[Positioned]:
    """The records after the first ``start`` (skipped undecoded), each with its position and a
    generator seeded by ``seed`` and the position, so that it draws the same wherever the
    stream was started."""
    for position, record in enumerate(itertools.islice(records, start, None), start + 1):
        yield Positioned(position, np.random.default_rng([*seed, position]), record)


def each(function: Callable[[Any, np.random.Generator], Any]):
    """A stage applying ``function(value, rng)`` to each positioned record (webdataset's map)."""
    return filters.map(lambda item: replace(item, value=function(item.value, item.rng)))


def batched(items: Iterable, size: int) -> Iterator[list]:
    """Lists of ``size`` consecutive items, each given as soon as it is full."""
    batch = []
    for item in items:
        batch.append(item)
        if len(batch) == size:
            yield batch
            batch = []
