"""The writers: one registration per writer, read by ``card`` (licences), ``index`` and
``rebuild`` (how a set's samples are made again).

A :class:`Writer` is identified by its work unit's stable id, the ``unit_id`` its job gives
(``manifest['job']['unit']``, an index line's ``writer``). It names its job module and unit
function rather than importing them, so the registry sits below the jobs and a job module is
imported only when its unit is asked for (:meth:`Writer.unit_fn`). Which id an old manifest's
unit stood for is the manifest's own table (:data:`demon_data.shards.manifest.LEGACY_UNITS`),
which the shards, below this registry, read without it. A new writer is a job module and one
:func:`register_writer` call at the end of this file.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable

from .sources import licences
from .sources.licences import Licence

#: How ``rebuild`` makes a writer's samples again.
FROM_SOURCES = "from the sources"  # read the receiver's copy of the source files the index names
FROM_OPTIONS = "from the options"  # run the writer's unit again with the options the index stores
RERUN = "rerun the writer"  # neither: the receiver reruns the writer on their copy of its input

#: The id of the video filters' unit (one for every registered video source).
VIDEO_FILTER = "video-filter"


@dataclass(frozen=True)
class Writer:
    id: str  # the work unit's stable id
    module: str  # the job module, which makes the job and holds the unit function
    unit: str  # the unit function's name there: (params, unit) -> UnitResult
    #: What its samples are made from; None for the video filters: the source's registration has it.
    licence: Licence | None
    rebuild: str  # FROM_SOURCES, FROM_OPTIONS or RERUN
    #: The key of a sample's ``meta.json`` ``generator`` that names the unit it came from.
    unit_field: str | None = None

    def unit_fn(self) -> Callable:
        return getattr(importlib.import_module(self.module), self.unit)


_WRITERS: dict[str, Writer] = {}


def register_writer(writer: Writer) -> None:
    if writer.id in _WRITERS:
        raise ValueError(f"writer {writer.id!r} is registered twice")
    _WRITERS[writer.id] = writer


def find_writer(unit_id: str | None) -> Writer | None:
    """The writer whose unit has this id; None for other jobs (``rebuild``, ad-hoc ones)."""
    return _WRITERS.get(unit_id)


def all_writers() -> list[Writer]:
    """Every registered writer, in registration order."""
    return list(_WRITERS.values())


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


register_writer(Writer(
    id="synth", module="demon_data.jobs.synth", unit="synth_unit", licence=licences.SYNTH, rebuild=FROM_OPTIONS,
    unit_field="unit",
))
register_writer(Writer(
    id="scenes11", module="demon_data.jobs.scenes11", unit="scenes11_unit", licence=licences.SCENES11,
    rebuild=FROM_OPTIONS, unit_field="scene_unit",
))
register_writer(Writer(
    id="blendswap", module="demon_data.jobs.blendswap", unit="blendswap_unit", licence=licences.BLENDSWAP,
    rebuild=FROM_OPTIONS, unit_field="unit",
))
register_writer(Writer(
    id=VIDEO_FILTER, module="demon_data.jobs.video", unit="filter_unit", licence=None, rebuild=FROM_SOURCES,
))
register_writer(Writer(
    id="colmap", module="demon_data.jobs.colmap", unit="colmap_unit", licence=licences.COLMAP, rebuild=RERUN,
))
register_writer(Writer(
    id="nyu", module="demon_data.jobs.nyu", unit="select_unit", licence=licences.NYU_V2, rebuild=RERUN,
))
register_writer(Writer(
    id="h5-import", module="demon_data.jobs.h5_import", unit="import_unit", licence=licences.DEMON_H5, rebuild=RERUN,
))
