"""A recording cut into the stretches that become scenes (``--scene-views K``).

The frames are walked in order and thinned against the last frame kept: a frame joins the
stretch once it has moved at least the filter's ``min_baseline`` from that frame (the pair
filter's baseline criterion: nearer frames see the scene from the same place) or turned at
least ``min_rotation`` degrees (a camera turning on the spot still shows new parts of the scene;
without it a turning recording keeps a handful of frames: 9 of the 200 real TUM fr1/rpy frames
at 5 cm, 48 with 5 degrees). A kept frame must decode and hold the filter's ``min_valid_depth``;
a frame that does not, and a frame the reader marked unusable, is *untrusted*: left out, with
its reason, and listed by the scene whose frames surround it. A stretch closes at K frames; the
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


def moved(engine: SequenceFilter, last: int, index: int, min_baseline: float, min_rotation: float) -> bool:
    """Whether frame ``index`` is no near-duplicate of frame ``last`` (the filter's pose measures)."""
    pose = engine.pose_scores(last, [index])
    return float(pose["baseline"][0]) >= min_baseline or float(pose["rotation"][0]) >= min_rotation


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
    kept, untrusted, stretches, last = [], dict(problems), [], None
    for index in range(len(engine.sequence.frames)):
        if index in problems or (last is not None and not moved(engine, last, index, min_baseline, min_rotation)):
            continue
        trouble = depth_trouble(engine, index)
        if trouble is not None:
            untrusted[index] = trouble
            continue
        kept.append(index)
        last = index
        if len(kept) == views:
            stretches.append(kept)
            kept = []
    if len(kept) >= MIN_VIEWS:
        stretches.append(kept)
    return [Stretch(frames, [(index, untrusted[index]) for index in sorted(untrusted)
                             if frames[0] < index < frames[-1]]) for frames in stretches]
