"""Rendering a block of Blendswap pairs: the scene's exposure, then pairs whose views carry information.

The exposure of a scene comes from its annotation (``overrides.exposure``) or, when that is
not set, from probe renders (:mod:`render.exposure`) of cameras drawn with a seed of the run
and the scene alone, so every work unit of a scene gets the same exposure. Each rendered
pair is checked by :func:`demon_data.blendswap.information.information_rejection`; rejected
pairs are counted with the sampler's other rejections and replaced by newly sampled ones,
for up to ``rounds`` rounds.
"""

from __future__ import annotations

import numpy as np

from demon_data.executors import timed

#: Pairs whose cameras probe a scene's exposure (both views of each are rendered).
EXPOSURE_PROBE_PAIRS = 2


def scene_exposure(state, sampler, annotation, settings, seed: int, scene_index: int, auto: bool) -> dict:
    """``{"stops": ..., "from": "annotation" | "probes" | "off", "probe_median": ...}`` for the scene."""
    from copy import copy

    from .exposure import probe_exposure

    if annotation.overrides.exposure is not None:
        return {"stops": annotation.overrides.exposure, "from": "annotation"}
    if not auto:
        return {"stops": 0.0, "from": "off"}
    probe_sampler = copy(sampler)
    probe_sampler.rejections = type(sampler.rejections)()  # probes do not count as the run's rejections
    pairs = probe_sampler.sample_pairs(np.random.default_rng([seed, scene_index, 1]), EXPOSURE_PROBE_PAIRS)
    if not pairs:
        return {"stops": 0.0, "from": "off"}
    stops, median = probe_exposure(state, [c for p in pairs for c in (p.camera1, p.camera2)], settings,
                                   annotation.overrides)
    return {"stops": round(stops, 4), "from": "probes", "probe_median": round(median, 6)}


def render_informative_pairs(state, sampler, rng, wanted: int, settings, timings: dict, options, rounds: int = 3):
    """Up to ``wanted`` ``(pair, view1, view2)`` whose views both pass the information check."""
    from demon_data.blendswap.information import information_rejection

    from .views import render_and_read

    kept = []
    for _ in range(rounds):
        with timed(timings, "sample"):
            pairs = sampler.sample_pairs(rng, wanted - len(kept))
        if not pairs:
            break
        views = render_and_read(state, [c for p in pairs for c in (p.camera1, p.camera2)], settings, timings)
        for index, pair in enumerate(pairs):
            view1, view2 = views[2 * index], views[2 * index + 1]
            reason = (information_rejection(view1.image, options.max_clipped, options.min_gradient)
                      or information_rejection(view2.image, options.max_clipped, options.min_gradient))
            if reason is None:
                kept.append((pair, view1, view2))
            else:
                sampler.rejections[reason] += 1
        if len(kept) == wanted:
            break
    return kept
