"""Dataset statistics comparable to the paper's Table 1 (docs/conventions.md lists it)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from .. import geometry as g
from ..sample import Sample
from ..shards.atomic import atomic_file

PER_SAMPLE = ("baseline", "rotation_deg", "triangulation_deg", "visible_fraction", "sky_fraction",
              "valid_depth_fraction", "depth_min", "depth_median", "depth_max")


def sample_statistics(pair: Sample) -> dict[str, float]:
    """The numbers of a pair (the key view and one source view); motion-dependent ones are NaN
    where the motion is unknown."""
    key, source = pair.views
    depth = torch.from_numpy(key.depth.astype(np.float64))[None]
    finite = depth[g.valid_depth(depth)]
    numbers = {
        "sky_fraction": float(torch.isinf(depth).double().mean()),
        "valid_depth_fraction": float(g.valid_depth(depth).double().mean()),
        "depth_min": float(finite.min()) if len(finite) else math.nan,
        "depth_median": float(finite.median()) if len(finite) else math.nan,
        "depth_max": float(finite.max()) if len(finite) else math.nan,
    }
    if not pair.motion_known:
        return {**numbers, "baseline": math.nan, "rotation_deg": math.nan, "triangulation_deg": math.nan,
                "visible_fraction": math.nan}
    k = torch.from_numpy(key.K)[None]
    r, t = (torch.from_numpy(value)[None] for value in pair.motion())
    height, width = source.image.shape[:2]
    return {
        **numbers,
        "baseline": float(g.baseline(t)),
        "rotation_deg": math.degrees(float(g.rotation_angle(r))),
        "triangulation_deg": math.degrees(float(g.median_triangulation_angle(depth, k, r, t))),
        "visible_fraction": float(g.visible_fraction(depth, k, r, t, (height, width), depth2=_depth(source))),
    }


def _depth(view):
    """A view's depth as a batched tensor (occlusion is then tested), or None."""
    return None if view.depth is None else torch.from_numpy(view.depth.astype(np.float64))[None]


def summarise(rows: list[dict[str, float]]) -> dict[str, dict[str, float]]:
    """Mean, sd, min, median and max of each per-sample number (NaNs left out)."""
    summary = {}
    for name in PER_SAMPLE:
        values = np.array([row[name] for row in rows], dtype=np.float64)
        values = values[np.isfinite(values)]
        if len(values) == 0:
            continue
        summary[name] = {
            "count": int(len(values)),
            "mean": float(values.mean()),
            "sd": float(values.std()),
            "min": float(values.min()),
            "median": float(np.median(values)),
            "max": float(values.max()),
        }
    return summary


def dataset_statistics(spec, bar=None) -> tuple[dict, list[dict[str, float]]]:
    """What ``stats`` reports of a spec's samples (samples, pairs, sources, key-view sizes, the
    summary of every pair and of each source view), and the per-pair rows; ``bar`` (a tqdm
    bar) advances per sample."""
    from ..shards.reader import pair_dataset, record_pairs, record_views

    rows, per_view, sources, sizes, samples = [], {}, {}, {}, 0
    for record in pair_dataset(spec):
        sample = record_views(record)
        samples += 1
        pairs = record_pairs(record)
        # a scene's pairs are of every two of its views, not of one key view and its sources
        numbers = sample.source_numbers if sample.scene_record is None else [None] * len(pairs)
        for number, pair in zip(numbers, pairs, strict=True):
            rows.append(sample_statistics(pair))
            if number is not None:
                per_view.setdefault(str(number), []).append(rows[-1])
        sources[sample.source] = sources.get(sample.source, 0) + 1
        size = "x".join(map(str, sample.key_view.size))
        sizes[size] = sizes.get(size, 0) + 1
        if bar is not None:
            bar.update(1)
    result = {"samples": samples, "pairs": len(rows), "sources": sources, "sizes": sizes, "statistics": summarise(rows),
              "per_source_view": {number: summarise(view_rows) for number, view_rows in per_view.items()}}
    return result, rows


def plot_histograms(rows: list[dict[str, float]], path) -> None:
    """Histograms of the main statistics as a PNG at ``path`` (written under a temporary name)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot

    names = ("rotation_deg", "triangulation_deg", "baseline", "visible_fraction", "depth_median", "sky_fraction")
    figure, axes = pyplot.subplots(2, 3, figsize=(12, 6.5))
    for axis, name in zip(axes.flat, names):
        values = np.array([row[name] for row in rows], dtype=np.float64)
        axis.hist(values[np.isfinite(values)], bins=30, color="#4472c4")
        axis.set_title(name.replace("_", " "))
    figure.tight_layout()
    with atomic_file(Path(path), ".part", "wb") as file:
        figure.savefig(file, dpi=80, format="png")
    pyplot.close(figure)
