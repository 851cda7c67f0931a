"""One candidate's decision line (``--decisions FILE.jsonl``): what was judged, ``decision``
(``kept`` or ``rejected``) and ``reason`` (null where kept, else the criterion).

A leaf: the samplers and filters that judge candidates (``demon_data/scenes/camera_sampler.py``,
``demon_data/pairs/engine.py``, the jobs) make their lines here, and the executors' decision
record (:mod:`demon_data.executors.decisions`: the lines' files beside the shards, the joined
file) reads them, so neither imports the other for it. ``docs/conventions.md`` (Decisions)
describes the fields.
"""

from __future__ import annotations

KEPT = "kept"
REJECTED = "rejected"


def kept(**fields) -> dict:
    """A kept candidate's line (``fields``: its frames or cameras and ``measurements``)."""
    return {**fields, "decision": KEPT, "reason": None}


def rejected(reason: str, **fields) -> dict:
    """A rejected candidate's line; ``reason`` is the criterion, as its ``rejected: <reason>`` counter names it."""
    return {**fields, "decision": REJECTED, "reason": reason}


def line_key(line: dict) -> str:
    """The counter a line stands for: ``kept`` or ``rejected: <reason>``."""
    return KEPT if line["decision"] == KEPT else f"rejected: {line['reason']}"
