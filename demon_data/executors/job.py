"""A job: numbered units of work, the function that runs one, and how units map to shards.

The executor's contract with a work unit is :class:`Unit`: it is called as
``unit_fn(params, unit, record=...)`` with the job's recorded params (a JSON dict), the
unit's number and whether to record its decisions, and returns a :class:`UnitResult`. A
:class:`Job` checks its unit against that call when it is made.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import json
import math
from typing import Any, Protocol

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


#: The prefix of counters that break a run's totals down by scene (``by scene: "<scene>": <counter>``,
#: the name quoted as JSON so that no name is the start of another): the manifest keeps them, the
#: summary's counts line leaves them out, a command reads them back with :func:`counters_of_scene`.
BY_SCENE = "by scene: "


def scene_counters(scene: str, counters: dict[str, int]) -> dict[str, int]:
    """``counters`` as the ones of ``scene`` (:data:`BY_SCENE`)."""
    return {f"{BY_SCENE}{json.dumps(scene)}: {key}": value for key, value in counters.items()}


def counters_of_scene(scene: str, counters: dict[str, int]) -> dict[str, int]:
    """The counters of ``scene`` among a run's ``counters``, by their own names."""
    prefix = f"{BY_SCENE}{json.dumps(scene)}: "
    return {key[len(prefix):]: value for key, value in counters.items() if key.startswith(prefix)}


class Unit(Protocol):
    """A work unit: a picklable top-level function, deterministic in ``(params, unit)``.

    ``params`` is the job's :attr:`Job.recorded_params`, ``unit`` the unit's number. With
    ``record`` true (``--decisions``) the result's ``decisions`` hold a line per candidate judged
    (:mod:`demon_data.decision_lines`); a unit that judges nothing leaves them empty. Recording
    changes no sample.
    """

    def __call__(self, params: dict[str, Any], unit: int, *, record: bool) -> UnitResult: ...


def check_unit(unit_fn) -> None:
    """Raise TypeError unless ``unit_fn`` can be called as a :class:`Unit` is, so that a unit
    without ``record`` fails when its job is made, not on every attempt of every unit."""
    try:
        inspect.signature(unit_fn).bind({}, 0, record=False)
    except TypeError as error:
        raise TypeError(f"{unit_fn.__qualname__} is no work unit: the executor calls it as "
                        f"unit_fn(params, unit, record=...) (demon_data.executors.job.Unit): {error}") from None
    if "<locals>" in unit_fn.__qualname__:
        raise TypeError(f"{unit_fn.__qualname__} is no work unit: workers import it by name, so it must be top-level")


@dataclasses.dataclass(frozen=True)
class Job:
    """``unit_fn`` is a :class:`Unit`. ``params`` are given once: a writer's typed parameters
    (:class:`demon_data.jobs.params.WriterParams`), whose ``to_dict()`` is what the manifest
    records and the unit is handed (it decides, with the unit index, every sample), or for a
    job without a parameter class the JSON dict itself. Nothing changes a job once it is made.

    ``unit_id`` names what the unit function does (``"scenes11"``), independently of where
    the function lives, so that moving the code does not orphan existing output directories;
    a writer's job takes it from the writer's registration (:meth:`demon_data.writers.Writer.job`).
    """

    name: str
    split: str
    num_units: int
    units_per_shard: int
    unit_fn: Unit
    params: Any
    unit_names: list[str] | None = None
    progress_counters: tuple[str, ...] = ()  # counters whose running sums the progress bar shows
    unit_id: str | None = None

    def __post_init__(self):
        check_unit(self.unit_fn)
        if self.unit_id is None:  # ad-hoc jobs: the import path, which moving the function changes
            object.__setattr__(self, "unit_id", f"{self.unit_fn.__module__}.{self.unit_fn.__qualname__}")

    @functools.cached_property
    def recorded_params(self) -> dict[str, Any]:
        """The params as the manifest records them and the unit is handed them."""
        return self.params if isinstance(self.params, dict) else self.params.to_dict()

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
            "params": self.recorded_params,
            "unit_names": self.unit_names,
        }))

    def same_output(self, signature: dict) -> bool:
        """Whether a previous run's ``signature`` is this job's: equal as recorded, or once its
        params are read back through the typed params' class (which knows the names older
        releases gave)."""
        if signature == self.signature():
            return True
        if isinstance(self.params, dict):
            return False
        try:
            params = type(self.params).from_dict(signature.get("params", {})).to_dict()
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
