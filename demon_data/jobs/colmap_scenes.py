"""``filter-colmap --scene-views K``: a camera group's images grouped into scenes by their
covisibility in the sparse model (:mod:`demon_data.pairs.covisible_scenes`), each written as
one scene record with every ordered pair of its views measured as the video filters' scenes
are (:mod:`demon_data.jobs.video_scenes`, :mod:`demon_data.pairs.scene_measures`;
docs/scenes.md, "Scenes of a COLMAP model").

The frames are resampled when decoded, so a scene keeps them as they are; the model's scale is
arbitrary (``metric_scale`` false) and its images have no time. A camera group that makes no
scene is a skipped sequence naming the model.
"""

from __future__ import annotations

import collections
import time

import numpy as np

from ..executors import UnitResult
from ..pairs.covisible_scenes import group
from ..pairs.samples import filter_generator
from .video_scenes import TOO_SHORT, scene_engine, scene_sample, spacing, too_short, written_scenes


def scene_unit(sequence, shared: np.ndarray, params, unit: int, record: bool, times) -> UnitResult:
    """The scene records of camera group ``unit`` (``sequence``; ``shared``: the 3-D points two
    of its frames both observe), ``params`` the job's :class:`~demon_data.jobs.colmap.ColmapParams`,
    ``times`` when the unit started and when its input was read; seeded as the group's pairs are."""
    counters, examples = collections.Counter(sequences=1), {}
    engine = scene_engine(sequence, params.settings, params.scene_views, np.random.SeedSequence([params.seed, unit]),
                          strict=params.strict, device=params.device)
    grouping = group(engine, shared, params.scene_views, params.scene_min_rotation)
    counters.update(grouping.left_out)
    if not grouping.scenes:
        too_short(f"{params.model}: {TOO_SHORT} (no two of the {len(sequence.frames)} images of camera group "
                  f"{unit} share a 3-D point and stand "
                  f"{spacing(params, 'model units')} apart)", params.strict, counters, examples)
    generator = filter_generator(params.settings, params.size, params.split, params.seed, 2,
                                 depth_type=params.depth_type, scene_views=params.scene_views,
                                 scene_min_rotation=params.scene_min_rotation)
    records, lines = written_scenes(
        engine, grouping.scenes, params.codec, counters, record,
        lambda stretch: scene_sample(engine, stretch, None, generator, None, metric_scale=False, timed=False))
    start, read = times
    return UnitResult(records, dict(counters), {"read": read - start, "scenes": time.perf_counter() - read},
                      {**examples, **engine.examples}, lines)

