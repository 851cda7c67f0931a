"""Which cameras set a Blendswap scene's exposure, and where its exposure comes from.

A scene's exposure is its annotation's ``overrides.exposure`` where set; else, with
automatic exposure on, it comes from probe renders (:mod:`render.exposure`) of the cameras
of a few pairs the scene's sampler draws with a seed of the run and the scene alone, so
every work unit of a scene gets the same exposure.
"""

from __future__ import annotations

from copy import copy

import numpy as np

#: Pairs whose cameras probe a scene's exposure (both views of each are rendered).
EXPOSURE_PROBE_PAIRS = 2


def scene_exposure(renderer, state, sampler, annotation, seed: int, scene_index: int, auto: bool) -> dict:
    """``{"stops": ..., "from": "annotation" | "probes" | "off", "probe_median": ...}`` for the scene
    opened as ``state`` by ``renderer`` (a :class:`demon_data.scenes.renderer.SceneFileRenderer`)."""
    if annotation.overrides.exposure is not None:
        return {"stops": annotation.overrides.exposure, "from": "annotation"}
    if not auto:
        return {"stops": 0.0, "from": "off"}
    probe_sampler = copy(sampler)
    probe_sampler.rejections = type(sampler.rejections)()  # probes do not count as the run's rejections
    pairs = probe_sampler.sample_pairs(np.random.default_rng([seed, scene_index, 1]), EXPOSURE_PROBE_PAIRS)
    if not pairs:
        return {"stops": 0.0, "from": "off"}
    stops, median = renderer.probe_exposure(state, [c for p in pairs for c in (p.camera1, p.camera2)],
                                            annotation.overrides)
    return {"stops": round(stops, 4), "from": "probes", "probe_median": round(median, 6)}
