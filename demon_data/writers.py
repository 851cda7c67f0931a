"""The writers: each registers itself in its job module, where its unit is defined; read by
``card`` (licences), ``index`` and ``rebuild`` (how a set's samples are made again), by
``tests/test_writers.py`` and ``bench/identity.py`` (each writer's example runs).

A :class:`Writer` is identified by its work unit's stable id (``manifest['job']['unit']``,
an index line's ``writer``), written once, in its registration; its job takes the id from
there (:meth:`Writer.job`). The registry sits below the jobs: it imports none of them until
it is first asked, and then every module of :mod:`demon_data.jobs`, found by listing the
package as :mod:`demon_data.cli` finds the commands, so a new writer is a job module and
touches no central list. Which id an old manifest's unit stood for is the manifest's own
table (:data:`demon_data.shards.manifest.LEGACY_UNITS`), which the shards, below this
registry, read without it.
"""

from __future__ import annotations

import functools
import importlib
import pkgutil
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .sources.licences import Licence

if TYPE_CHECKING:  # the executors import torch: importing the registry stays cheap until it is asked
    from .executors.job import Job, Unit

#: How ``rebuild`` makes a writer's samples again.
FROM_SOURCES = "from the sources"  # read the receiver's copy of the source files the index names
FROM_OPTIONS = "from the options"  # run the writer's unit again with the options the index stores
RERUN = "rerun the writer"  # neither: the receiver reruns the writer on their copy of its input

#: The id of the video filters' unit (one for every registered video source).
VIDEO_FILTER = "video-filter"


@dataclass(frozen=True)
class Example:
    """A run of one of the writer's commands on fixed inputs: ``bench/identity.py`` hashes
    its shards, ``tests/test_writers.py`` checks that the command's job is this writer's.

    ``argv`` is the command line without ``--out`` and the execution options; ``{inputs}``
    in it stands for the folder of example inputs (``tests/writer_examples.py`` makes it),
    ``{real_tum}`` for the real TUM RGB-D frames. ``needs``: a folder under ``{inputs}``
    without which the example does not run (made only where the real frames are present)."""

    name: str
    argv: tuple[str, ...]
    needs: str | None = None

    def runs_on(self, inputs: Path) -> bool:
        return self.needs is None or (inputs / self.needs).is_dir()

    def command(self, inputs: Path, real_tum: Path) -> list[str]:
        return [arg.format(inputs=inputs, real_tum=real_tum) for arg in self.argv]


@dataclass(frozen=True)
class Writer:
    id: str  # the work unit's stable id
    unit: Unit  # the unit function, defined in the job module that registers the writer
    #: What its samples are made from; None for the video filters: the source's registration has it.
    licence: Licence | None
    rebuild: str  # FROM_SOURCES, FROM_OPTIONS or RERUN
    examples: tuple[Example, ...]  # at least one (tests/test_writers.py)
    #: The key of a sample's ``meta.json`` ``generator`` that names the unit it came from.
    unit_field: str | None = None

    def job(self, name: str, split: str, num_units: int, units_per_shard: int, params, *,
            unit_names: list[str] | None = None, progress_counters: tuple[str, ...] = ()) -> Job:
        """A job of this writer's unit, with its id; ``params``: the writer's typed parameters."""
        from .executors.job import Job

        return Job(name=name, split=split, num_units=num_units, units_per_shard=units_per_shard, unit_fn=self.unit,
                   params=params, unit_names=unit_names, progress_counters=progress_counters, unit_id=self.id)


_WRITERS: dict[str, Writer] = {}
_JOB_MODULES = "demon_data.jobs"


def register_writer(writer: Writer) -> Writer:
    """Register ``writer`` (a job module does, once, where it defines the unit) and return it."""
    if writer.id in _WRITERS:
        raise ValueError(f"writer {writer.id!r} is registered twice")
    _WRITERS[writer.id] = writer
    return writer


@functools.cache
def _registered() -> dict[str, Writer]:
    """Every writer: each job module imported, the first time the registry is asked."""
    package = importlib.import_module(_JOB_MODULES)
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda module: module.name):
        importlib.import_module(f"{_JOB_MODULES}.{info.name}")
    return _WRITERS


def find_writer(unit_id: str | None) -> Writer | None:
    """The writer whose unit has this id; None for other jobs (``rebuild``, ad-hoc ones)."""
    return _WRITERS.get(unit_id) or _registered().get(unit_id)


def all_writers() -> list[Writer]:
    """Every registered writer, by id."""
    return sorted(_registered().values(), key=lambda writer: writer.id)


def rebuilt(unit_id: str | None) -> str:
    """How ``rebuild`` makes again the samples of the unit with this id."""
    writer = find_writer(unit_id)
    return RERUN if writer is None else writer.rebuild


def writer_licence(job: dict) -> Licence | None:
    """The licence of what a job (a manifest's ``job``) made its samples from: the video
    source's registration for the filters, else the writer's; None for other jobs."""
    from .sources.registry import get_source  # the readers behind it import OpenCV: only when asked

    writer = find_writer(job.get("unit"))
    if writer is None:
        return None
    return get_source(job["params"]["source"]).licence if writer.id == VIDEO_FILTER else writer.licence


def source_licence(source: str) -> Licence | None:
    """The licence of a sample's ``source``: a registered video source's, or that of the
    writer of the same name (synth, scenes11, blendswap, nyu); None where unknown."""
    from .sources.registry import video_sources

    for registered in video_sources():
        if registered.name == source:
            return registered.licence
    writer = find_writer(source)
    return None if writer is None or writer.id == VIDEO_FILTER else writer.licence
