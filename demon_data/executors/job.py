"""A job: numbered units of work, the function that runs one, and how units map to shards."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any, Callable

import numpy as np


@dataclasses.dataclass
class UnitResult:
    """What one unit produced: encoded sample records in order, counters and stage timings, and
    for each ``... skipped: <reason>`` counter the messages naming the first files it counts
    (:func:`demon_data.errors.count_skip`); ``decisions``: where the unit was called with
    ``record=True``, a line per candidate it judged, in order (:mod:`.decisions`)."""

    records: list[dict] = dataclasses.field(default_factory=list)
    counters: dict[str, int] = dataclasses.field(default_factory=dict)
    timings: dict[str, float] = dataclasses.field(default_factory=dict)
    examples: dict[str, list[str]] = dataclasses.field(default_factory=dict)
    decisions: list[dict] = dataclasses.field(default_factory=list)

    def count(self, name: str, amount: int = 1) -> None:
        self.counters[name] = self.counters.get(name, 0) + amount

    def add_time(self, stage: str, seconds: float) -> None:
        self.timings[stage] = self.timings.get(stage, 0.0) + seconds


def rejection_counters(rejections) -> dict[str, int]:
    """A camera sampler's rejection counts as unit counters, named like the filters':
    ``rejected: <reason>`` (``too_close`` -> ``rejected: too close``)."""
    return {f"rejected: {reason.replace('_', ' ')}": count for reason, count in sorted(rejections.items())}


@dataclasses.dataclass(frozen=True)
class Job:
    """``unit_fn(params, unit) -> UnitResult`` must be a picklable top-level function that is
    deterministic in ``(params, unit)``; ``params`` must be JSON-serialisable (it is recorded in
    the manifest and decides, with the unit index, every sample). A writer's job gives its
    parameter class's ``to_dict()`` and the class as ``params_type`` (:mod:`demon_data.jobs.params`);
    the unit reads the params back with it. Nothing changes a job once it is made.

    ``unit_id`` names what the unit function does (``"scenes11"``), independently of where
    the function lives, so that moving the code does not orphan existing output directories;
    every writer gives one.
    """

    name: str
    split: str
    num_units: int
    units_per_shard: int
    unit_fn: Callable[[dict, int], UnitResult]
    params: dict[str, Any]
    unit_names: list[str] | None = None
    progress_counters: tuple[str, ...] = ()  # counters whose running sums the progress bar shows
    unit_id: str | None = None
    params_type: type | None = None

    def __post_init__(self):
        if self.unit_id is None:  # ad-hoc jobs: the import path, which moving the function changes
            object.__setattr__(self, "unit_id", f"{self.unit_fn.__module__}.{self.unit_fn.__qualname__}")

    @property
    def num_shards(self) -> int:
        return math.ceil(self.num_units / self.units_per_shard)

    def shard_units(self, shard: int) -> range:
        start = shard * self.units_per_shard
        return range(start, min(start + self.units_per_shard, self.num_units))

    def signature(self) -> dict:
        """What identifies the job's output: two runs agree on it to share a directory."""
        return json.loads(json.dumps({
            "name": self.name,
            "split": self.split,
            "num_units": self.num_units,
            "units_per_shard": self.units_per_shard,
            "num_shards": self.num_shards,
            "unit": self.unit_id,
            "params": self.params,
            "unit_names": self.unit_names,
        }))

    def same_output(self, signature: dict) -> bool:
        """Whether a previous run's ``signature`` is this job's: equal as recorded, or once its
        params are read back through ``params_type`` (which knows the names older releases gave)."""
        if signature == self.signature():
            return True
        if self.params_type is None:
            return False
        try:
            params = self.params_type.from_dict(signature.get("params", {})).to_dict()
        except (KeyError, TypeError, ValueError):
            return False
        return json.loads(json.dumps(dict(signature, params=params))) == self.signature()


def unit_rng(seed: int, unit: int, *stream: int) -> np.random.Generator:
    """The random generator of one unit: independent of worker, task and execution order."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(unit), *stream]))


def task_shards(num_shards: int, task_index: int, num_tasks: int) -> range:
    """The contiguous block of shards that task ``task_index`` of ``num_tasks`` writes."""
    start = num_shards * task_index // num_tasks
    return range(start, num_shards * (task_index + 1) // num_tasks)
