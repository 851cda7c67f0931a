"""Automatic exposure per scene: a few low-resolution probe renders set Cycles' film exposure.

Scenes are lit for their author's camera and colour management (often Filmic and bloom);
read back through the plain sRGB transfer function many render too dark or too bright.
The probes render views the sampler would give, at ``PROBE_SIZE`` with few samples and no
denoising, and the film exposure is set so that the median linear luminance of their
pixels reaches ``TARGET`` (0.18, mid grey: about 118 of 255 after sRGB encoding). Film
exposure scales the rendered radiance itself, so the EXR the views are read from gets it.

:func:`scene_exposure` decides a scene's exposure: its annotation's ``overrides.exposure``,
or else probe renders of cameras drawn with a seed of the run and the scene alone, so every
work unit of a scene gets the same exposure.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

#: Median linear luminance the probes are exposed to (mid grey).
TARGET = 0.18
PROBE_SIZE = (64, 48)
PROBE_SAMPLES = 4
#: Exposure stays within this many stops of the scene's own.
MAX_STOPS = 10.0


def linear_luminance(path) -> np.ndarray:
    """Rec. 709 luminance ``[H, W]`` of a rendered EXR's linear ``Combined`` pass."""
    from .exr import read_channels

    channels = read_channels(path)
    prefix = next(name.rsplit(".", 1)[0] for name in channels if name.rsplit(".", 2)[-2] == "Combined")
    r, g, b = (channels[f"{prefix}.{c}"] for c in "RGB")
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


def _blocks(luminance: np.ndarray, size: int = 4) -> np.ndarray:
    """Means of ``size`` x ``size`` blocks: few samples per pixel leave most pixels of a lamp-lit
    room darker than their mean (a skewed distribution), and a median of pixels with them."""
    height, width = (s - s % size for s in luminance.shape)
    return luminance[:height, :width].reshape(height // size, size, width // size, size).mean((1, 3))


def exposure_stops(median: float, target: float = TARGET) -> float:
    """Stops that bring ``median`` luminance to ``target`` (clipped to +-MAX_STOPS)."""
    if not median > 0:
        return MAX_STOPS
    return float(np.clip(math.log2(target / median), -MAX_STOPS, MAX_STOPS))


def probe_exposure(scene, cameras, settings, overrides) -> tuple[float, float]:
    """``(stops, median)``: the exposure for ``scene`` from probe renders of ``cameras``
    (their poses, at the probe size), and the probes' median luminance before it."""
    import tempfile

    from demon_data.geometry import np as geometry
    from demon_data.scenes.description import Camera

    from . import blender_render
    from .blendswap import configure

    width, height = PROBE_SIZE
    k = geometry.demon_intrinsics(width, height)
    probes = [Camera(c.R, c.t, k, width, height) for c in cameras]
    probe_settings = replace(settings, samples=PROBE_SAMPLES, denoise=False, normals=False)
    configure(scene, probe_settings, width, height, replace(overrides, exposure=0.0))
    with tempfile.TemporaryDirectory(prefix="demon-exposure-") as directory:
        paths = blender_render.render_views(scene, probes, probe_settings, directory)
        luminance = np.concatenate([_blocks(linear_luminance(path)).ravel() for path in paths])
    median = float(np.median(luminance))
    return exposure_stops(median), median


#: Pairs whose cameras probe a scene's exposure (both views of each are rendered).
EXPOSURE_PROBE_PAIRS = 2


def scene_exposure(state, sampler, annotation, settings, seed: int, scene_index: int, auto: bool) -> dict:
    """``{"stops": ..., "from": "annotation" | "probes" | "off", "probe_median": ...}`` for the scene."""
    from copy import copy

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
