"""A key frame and its partners as a sample: the frames from the filter's decoded frames,
resampled to the output size, with the poses, the scores that admitted them and the options
that made them. Shared by the writers that run the pair filter (the video filters,
``filter-colmap``) and by ``rebuild``; a kept pair is a key frame with one partner."""

from __future__ import annotations

import numpy as np

from demon_data import geometry
from demon_data.pairs.decoded_frames import Frames
from demon_data.pairs.presets import FilterSettings
from demon_data.pairs.views import ViewGroup
from demon_data.sample import Sample, View, is_pair_count
from demon_data.sources.files import video_extra
from demon_data.sources.frames import Sequence


def make_sample(sequence: Sequence, group: ViewGroup, frames: Frames, size, source_depth: bool, generator: dict,
                root: str | None = None, metric_scale: bool = True) -> Sample:
    """The :class:`demon_data.sample.Sample` of a key frame (view 1) and its partners in the
    group's order (frame order for a video), each at ``size`` (None: as decoded) with its own
    pose and, for a partner, the scores that admitted its pair; a partner's depth where
    ``source_depth`` (:func:`stores_source_depth`). ``root``: the source root the files lie
    under (their sha256 go into ``extra``), None for frames given as files."""
    views, indices = [], group.frames
    for number, index in enumerate(indices):
        frame, decoded = sequence.frames[index], frames.get(index)
        image, depth, K = _at_size(decoded.image, decoded.depth, sequence.K, size)
        scores = {} if number == 0 else {k: _plain(v) for k, v in group.partners[number - 1].scores.items()}
        views.append(View(image=image, K=np.asarray(K, np.float64), frame=frame.name, R=frame.R, t=frame.t,
                          depth=depth if number == 0 or source_depth else None, scores=scores))
    return Sample(views=views, source=sequence.source, scene=sequence.name, metric_scale=metric_scale,
                  motion_known=True, generator=generator,
                  extra=video_extra(root, [sequence.frames[index] for index in indices]))


def filter_generator(settings: FilterSettings, size, split: str, seed: int, views: int, **more) -> dict:
    """A filtered sample's generator meta: the filter's settings, the size, split and seed, what
    else the writer records (``more``), and N for samples of N > 2 views."""
    return {"filter": settings.as_dict(), "size": None if size is None else list(size), "split": split, "seed": seed,
            **more, **({} if is_pair_count(views) else {"views": views})}


def stores_source_depth(settings: FilterSettings, depth_all: bool) -> bool:
    """Whether a source view's depth is stored: asked for (``depth_all``), or checked by a
    criterion (two-way depth consistency)."""
    return depth_all or settings.checks_depth2()


def _at_size(image, depth, K, size):
    """``(image, depth, K)`` resampled to DeMoN's intrinsics at ``size``, or as given (None)."""
    if size is None:
        return image, depth, K
    return geometry.resample_to_intrinsics(image, depth, K, tuple(size))


def _plain(value):
    """A score as JSON keeps it: NaN as null, an infinity as its name."""
    if isinstance(value, float) and not np.isfinite(value):
        return None if np.isnan(value) else str(value)
    return value
