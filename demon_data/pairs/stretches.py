"""A recording cut into the stretches that become scenes (``--scene-views K``).

The frames are walked in order and thinned against every frame the stretch has kept: a frame
joins it once it has moved at least the filter's ``min_baseline`` (the pair filter's baseline
criterion: nearer frames see the scene from the same place) or turned at least ``min_rotation``
degrees (a camera turning on the spot still shows new parts of the scene) from each of them.
Against every kept frame, not the last one only, because a camera that swings back (a turning
recording's usual motion) would otherwise store again the views it already has: on the 200
real TUM fr1/rpy frames, 48 views against the last frame, 30 against every one (docs/scenes.md).
A kept frame must decode and hold the filter's ``min_valid_depth``; a frame that does not, and
a frame the reader marked unusable, is *untrusted*: left out, with its reason, and listed by
the scene whose frames surround it. A stretch closes at K frames; the
rest of the recording makes one more stretch if it holds at least two.
"""

from __future__ import annotations

import dataclasses

from demon_data.pairs.engine import SequenceFilter
from demon_data.scene_record import MIN_VIEWS



@dataclasses.dataclass
class Stretch:
    """The kept frames of one stretch (indices into the sequence, in order) and the untrusted
    frames between its first and last, ``(index, reason)``; also a COLMAP scene's views, in
    the order grown, and its untrusted images (:mod:`demon_data.pairs.covisible_scenes`)."""

    frames: list[int]
    untrusted: list[tuple[int, str]]


def moved(engine: SequenceFilter, index: int, kept: list[int], min_baseline: float, min_rotation: float) -> bool:
    """Whether frame ``index`` is a near-duplicate of none of the frames ``kept`` (the filter's
    pose measures)."""
    if not kept:
        return True
    pose = engine.pose_scores(index, kept)
    return bool(((pose["baseline"] >= min_baseline) | (pose["rotation"] >= min_rotation)).all())


def depth_trouble(engine: SequenceFilter, index: int) -> str | None:
    """Why frame ``index`` cannot be a view (it does not decode, or lacks depth), or None."""
    valid = engine.frames.valid(index)
    if valid < 0:
        return "frame data: cannot be decoded"
    least = engine.settings.min_valid_depth
    if least is not None and valid < least:
        return f"valid depth: {valid:.3f} of the pixels, below {least:g}"
    return None


def cut(engine: SequenceFilter, views: int, min_rotation: float) -> list[Stretch]:
    """The stretches of at most ``views`` kept frames of the filter's sequence, in order."""
    min_baseline = engine.settings.min_baseline or 0.0
    problems = {index: frame.problem[0] for index, frame in enumerate(engine.sequence.frames) if frame.problem}
    kept, untrusted, stretches = [], dict(problems), []
    for index in range(len(engine.sequence.frames)):
        if index in problems or not moved(engine, index, kept, min_baseline, min_rotation):
            continue
        trouble = depth_trouble(engine, index)
        if trouble is not None:
            untrusted[index] = trouble
            continue
        kept.append(index)
        if len(kept) == views:
            stretches.append(kept)
            kept = []
    if len(kept) >= MIN_VIEWS:
        stretches.append(kept)
    return [Stretch(frames, [(index, untrusted[index]) for index in sorted(untrusted)
                             if frames[0] < index < frames[-1]]) for frames in stretches]
