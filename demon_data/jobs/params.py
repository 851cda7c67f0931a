"""A writer's parameters: one frozen dataclass per writer, declared in its job module with its
defaults, and what they share here.

``to_dict()`` is the job's identity: the manifest records it, two runs share an output
directory when they agree on it (:meth:`demon_data.executors.Job.signature`), and the work
unit is handed it and reads it back with ``from_dict()``. A unit therefore depends on nothing
the manifest does not record, and ``rebuild`` runs a unit from the options an index line
stores. Nested settings are typed too (:class:`~demon_data.pairs.presets.FilterSettings`,
:class:`~render.render_settings.RenderSettings`, the scene and camera options) and serialised the way
they always were.

Fields added after outputs were first written (``views``, ``depth_all``, ``codec``) are left
out of the identity while they hold their default (:func:`added`), so that those outputs still
resume; names of older releases are read back by ``from_dict`` (:attr:`WriterParams.FORMER`).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import ClassVar

from ..codecs import DEFAULT_CODEC
from ..sample import is_pair_count

#: The renderers' source cameras stand at least this times the shorter of their two
#: baselines to the key camera apart (:mod:`demon_data.scenes.source_views`).
SOURCE_SEPARATION = 0.25
_ADDED = "added"


def added(default):
    """A field that is part of the identity only when it differs from ``default``."""
    return dataclasses.field(default=default, metadata={_ADDED: True})


def as_json(value):
    """``value`` as JSON holds it: nested settings as they serialise themselves."""
    if hasattr(value, "as_dict"):
        return value.as_dict()
    if hasattr(value, "recorded"):  # render settings: without the worker's threads and the run's seed
        return value.recorded()
    if dataclasses.is_dataclass(value):
        return dataclasses.asdict(value)
    if isinstance(value, tuple):
        return [as_json(item) for item in value]
    return value


def _typed(kind, value):
    """``value`` (as :func:`as_json` left it) as the annotation ``kind`` says."""
    if value is None:
        return None
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        kind = next(member for member in typing.get_args(kind) if member is not type(None))
    if hasattr(kind, "from_dict"):
        return kind.from_dict(value)
    if dataclasses.is_dataclass(kind):
        return kind(**value)
    if typing.get_origin(kind) is tuple:
        items = typing.get_args(kind)
        if len(items) == 2 and items[1] is Ellipsis:
            items = (items[0],) * len(value)
        return tuple(_typed(item, member) for item, member in zip(items, value))
    return value


@dataclasses.dataclass(frozen=True, kw_only=True)
class WriterParams:
    """The base of every writer's parameter class: the codec its samples are stored with."""

    #: Names that older releases recorded for a field: ``{old name: field name}``.
    FORMER: ClassVar[dict[str, str]] = {}

    codec: str = added(DEFAULT_CODEC)

    def to_dict(self) -> dict:
        """The identity: every field, JSON-ready, less the :func:`added` ones at their default."""
        return {field.name: as_json(getattr(self, field.name)) for field in dataclasses.fields(self)
                if not (field.metadata.get(_ADDED) and getattr(self, field.name) == field.default)}

    @classmethod
    def read(cls, params):
        """``params`` as this class: as given, or read back from their ``to_dict()`` (what the
        executor hands a unit, what a manifest or an index line records)."""
        return params if isinstance(params, cls) else cls.from_dict(params)

    @classmethod
    def from_dict(cls, data: dict):
        """The parameters ``to_dict`` gave (or an older release recorded)."""
        hints = typing.get_type_hints(cls)
        data = {cls.FORMER.get(name, name): value for name, value in data.items()}
        return cls(**{field.name: _typed(hints[field.name], data[field.name])
                      for field in dataclasses.fields(cls) if field.name in data})


@dataclasses.dataclass(frozen=True, kw_only=True)
class ViewsParams(WriterParams):
    """A writer of N-view samples: ``views`` = N (2: pairs), ``depth_all``: every view's depth
    stored (``--depth-all``), not only the key view's."""

    views: int = added(2)
    depth_all: bool = added(False)

    @property
    def noun(self) -> str:
        """How counters and messages name one sample: ``pair`` or ``sample``."""
        return "pair" if is_pair_count(self.views) else "sample"

    def views_record(self):
        """``views`` as samples' generator meta records it."""
        return self.views

    def numbered(self, index: int) -> dict:
        """Where sample ``index`` stands in its unit, for its generator meta: ``pair`` for a
        pair (as pairs were recorded before views existed), else ``sample`` and the views."""
        if is_pair_count(self.views):
            return {"pair": index}
        return {"sample": index, "views": self.views_record()}


@dataclasses.dataclass(frozen=True, kw_only=True)
class RendererParams(ViewsParams):
    """A renderer's N-view parameters: the ``seed`` of everything random, its source cameras at least ``source_separation`` x the
    shorter of their baselines to the key camera apart. The manifest and the samples record
    ``views`` as ``{"count": N, "source_separation": s}``; ``depth2`` is the name ``depth_all``
    had before N views."""

    FORMER: ClassVar[dict[str, str]] = {"depth2": "depth_all"}

    seed: int = 0
    source_separation: float = SOURCE_SEPARATION

    def views_record(self) -> dict:
        return {"count": self.views, "source_separation": self.source_separation}

    def to_dict(self) -> dict:
        identity = super().to_dict()
        del identity["source_separation"]
        if "views" in identity:
            identity["views"] = self.views_record()
        return identity

    @classmethod
    def from_dict(cls, data: dict):
        data = dict(data)
        if isinstance(data.get("views"), dict):
            views = data.pop("views")
            data.update(views=views["count"], source_separation=views["source_separation"])
        return super().from_dict(data)


@dataclasses.dataclass(frozen=True, kw_only=True)
class RenderedScenesParams(RendererParams):
    """A renderer that writes, with ``scene_views`` K, scene records of at most K cameras instead of
    N-view samples (:mod:`demon_data.jobs.rendered_scenes`): counted and numbered as such."""

    scene_views: int | None = added(None)

    @property
    def noun(self) -> str:
        return "scene record" if self.scene_views else super().noun

    def numbered(self, index: int) -> dict:
        return {"scene_views": self.scene_views} if self.scene_views else super().numbered(index)
