"""The video filters' scenes (``--scene-views K``): a sequence's stretches
(:mod:`demon_data.pairs.stretches`), each written as one scene record with every ordered pair
of its views measured (:mod:`demon_data.pairs.scene_measures`, docs/scenes.md).

Called by :func:`demon_data.jobs.video.filter_unit` once the sequence is read; a sequence too
short for one scene (fewer than two frames kept) is a skipped sequence naming its folder.
``filter-colmap`` writes its scenes with the same engine, records and counts
(:mod:`demon_data.jobs.colmap_scenes`).
"""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np

from ..errors import InputError, count_skip
from ..pairs.engine import Pair, SequenceFilter, decision_lines
from ..pairs.samples import filter_generator, make_sample
from ..pairs import scene_measures as measured
from ..pairs.scene_measures import measure
from ..pairs.stretches import Stretch, cut
from ..pairs.views import ViewGroup
from ..sample import Sample
from ..scene_record import KEPT, MIN_VIEWS, SceneRecord
from ..sources.frames import Sequence

TOO_SHORT = "too short for one scene"


def scene_engine(sequence: Sequence, settings, views: int, seed_sequence, *, strict: bool, device: str):
    """The pair filter of a scene writer: every decision recorded (the verdicts), K - 1
    partners admitted, and the frames of one scene held decoded while it is measured."""
    settings = dataclasses.replace(settings, max_partners=max(settings.max_partners, views - 1))
    return SequenceFilter(sequence, settings, seed_sequence, strict=strict, device=device, record=True,
                          cache_frames=2 * (settings.window or 32) + views + 8)


def scene_sample(engine: SequenceFilter, stretch: Stretch, size, generator: dict, root: str | None, *,
                 metric_scale: bool = True, timed: bool = True) -> Sample:
    """The scene record of one stretch: its frames at ``size`` (None: as decoded), each with its
    depth and, where ``timed``, its time, every ordered pair measured, its untrusted frames named."""
    sequence = engine.sequence
    group = ViewGroup(stretch.frames[0], [Pair(stretch.frames[0], j, {}) for j in stretch.frames[1:]])
    sample = make_sample(sequence, group, engine.frames, size, True, generator, root, metric_scale)
    views = [dataclasses.replace(view, time=_time(sequence.frames[index].timestamp) if timed else None)
             for view, index in zip(sample.views, stretch.frames)]
    matrices, verdict = measure(engine, stretch.frames, views)
    untrusted = [{"frame": sequence.frames[index].name, "reason": reason} for index, reason in stretch.untrusted]
    return dataclasses.replace(sample, views=views, scene_record=SceneRecord(matrices, verdict, untrusted))


def rebuilt_scene(sequence: Sequence, frames: list[int], line: dict, root: str) -> Sample:
    """The scene of an index line (``frames``: its views' indices into ``sequence``) made again."""
    from ..pairs.presets import FilterSettings

    settings = FilterSettings.from_dict(line["settings"])
    engine = scene_engine(sequence, settings, len(frames), None, strict=False, device="cpu")
    names = {frame.name: index for index, frame in enumerate(sequence.frames)}
    stretch = Stretch(frames, [(names[entry["frame"]], entry["reason"]) for entry in line["untrusted"]])
    generator = filter_generator(settings, line["size"], line["split"], line["seed"], 2,
                                 scene_views=line["scene_views"], scene_min_rotation=line["scene_min_rotation"])
    return scene_sample(engine, stretch, line["size"], generator, root)


def _time(timestamp: float) -> float | None:
    return float(timestamp) if math.isfinite(timestamp) else None


def scene_records(sequence: Sequence, params, seed_sequence, counters, examples, record: bool):
    """The encoded scenes of one sequence (``params``: the video job's), counting what they
    hold into ``counters``, and the decision lines where ``record``."""
    engine = scene_engine(sequence, params.settings, params.scene_views, seed_sequence, strict=params.strict,
                          device=params.device)
    stretches = cut(engine, params.scene_views, params.scene_min_rotation)
    if not stretches:
        too_short(f"{os.path.join(params.root, sequence.name)}: {TOO_SHORT} (fewer than {MIN_VIEWS} frames "
                  f"{spacing(params)} apart)", params.strict, counters, examples)
    generator = filter_generator(params.settings, params.size, params.split, params.seed, 2,
                                 scene_views=params.scene_views, scene_min_rotation=params.scene_min_rotation)
    records, lines = written_scenes(engine, stretches, params.codec, counters, record,
                                    lambda stretch: scene_sample(engine, stretch, params.size, generator, params.root))
    return records, dict(engine.examples), lines


def written_scenes(engine: SequenceFilter, stretches: list[Stretch], codec, counters, record: bool, made):
    """The encoded scene records ``made(stretch)`` of each stretch, counting what they hold
    (and the engine's counters) into ``counters``, and the decision lines where ``record``."""
    records, lines = [], []
    for stretch in stretches:
        sample = made(stretch)
        records.append(sample.encode(codec))
        _count(counters, sample)
        if record:
            lines += decision_lines(engine.sequence, engine.decisions)
        engine.decisions.clear()  # the verdicts are in the record: a long recording holds one scene's
    counters.update(engine.counters)
    counters["frames decoded"] = engine.frames.decodes
    counters["samples"] += len(records)
    return records, lines


def too_short(message: str, strict: bool, counters, examples) -> None:
    """A unit that makes no scene: the one-line error ``message`` under ``strict``, else a
    skipped sequence (a run of nothing else ends with the "nothing usable" error naming it)."""
    if strict:
        raise InputError(message)
    count_skip(counters, examples, f"sequences skipped: {TOO_SHORT}", message)


def spacing(params, unit: str = "m") -> str:
    """How far apart the views of a scene stand at least (``params``: the job's)."""
    baseline = params.settings.min_baseline or 0.0
    return f"{baseline:g} {unit} or {params.scene_min_rotation:g} deg"


def _count(counters, sample: Sample) -> None:
    scene = sample.scene_record
    views = len(sample.views)
    counters[measured.SCENES] += 1
    counters[measured.VIEWS] += views
    counters[measured.LARGEST] = max(counters[measured.LARGEST], views)
    counters[measured.MEASURED] += views * (views - 1)
    counters["pairs kept"] += sum(row.count(KEPT) for row in scene.verdict)
    counters[measured.POSE_CHECKED] += int(np.isfinite(scene.matrices["pose_correction"]).sum())
    counters[measured.UNTRUSTED] += len(scene.untrusted)
