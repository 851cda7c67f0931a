"""Score several methods on several test shard sets under the protocols of ``protocols.py``.

Methods: our checkpoint (``DeMoN``), predictions folders (``predictions.py``), and the
references run here: ``SIFT+5pt`` (``baseline.py``), ``constant`` (identity rotation, the set's
mean translation direction, a constant depth at each ground truth's median: what a method
knowing only the depth scale scores) and ``Base-Oracle`` (``oracle.py``: plane sweep with the
true motion). Image-based methods run at the network's input size; their maps are scored
there or, with ``at_gt_resolution``, mapped to the ground truth's stored size and intrinsics
(``scoring.to_gt_frame``), where predictions folders are scored too.

Every row is one (method, sample) with ``{protocol}.{metric}`` columns; summaries average each
metric over the samples where it is defined (per image, then over images).
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from demon_data import geometry, paper
from demon_data.errors import InputError
from demon_model import baseline, oracle, predictions, protocols, scoring

REFERENCES = ("sift", "constant", "oracle")
REFERENCE_NAMES = {"sift": "SIFT+5pt", "constant": "constant", "oracle": "Base-Oracle"}
MEAN = "per image, then over images"
# The columns of the printed tables (the JSON and the CSV have every metric).
TABLE_METRICS = {**protocols.METRICS, "robustmvd": ("absrel", "inliers103", "absrel_median", "inliers103_median"),
                 "deepv2d": ("sc_inv", "a1", "rmse", "rel", "sq_rel1", "rot_ang", "trans_ang", "trans_cm")}


@dataclass
class Network:
    """Our checkpoint as a method (``scoring.predict_arrays``)."""

    model: object
    device: torch.device
    iterations: int = 3
    refine: bool = True
    name: str = "DeMoN"


@dataclass
class Settings:
    size: tuple[int, int]
    protocols: tuple[str, ...]
    at_gt_resolution: bool = False
    batch_size: int = 8
    limit: int | None = None
    network: Network | None = None
    references: tuple[str, ...] = ()
    folders: list[predictions.Layout] = field(default_factory=list)
    allow_missing: bool = False
    save_predictions: Path | None = None


def truth(arrays: dict) -> dict:
    """The ground truth the protocols take: depth in the source's unit, true motion, flow."""
    out = {"depth": np.asarray(arrays["depth1"], np.float64), "K": np.asarray(arrays["K"], np.float64),
           "R": arrays["R"], "t": arrays["t"], "flow": None}
    unit = scoring.ground_truth(arrays)
    if not unit["motion_known"]:
        out["R"] = out["t"] = None
    else:
        out["flow"] = unit["flow"]
    return out


def mean_translation(spec: str, limit) -> np.ndarray:
    """The mean unit translation direction of a set (the ``constant`` reference's motion)."""
    translations = [pair.motion().t for pair in scoring.iter_samples(spec, limit)]
    directions = [np.asarray(t, np.float64) / np.linalg.norm(t) for t in translations
                  if t is not None and np.linalg.norm(t) > 1e-6]
    if not directions:
        return np.array([0.0, 0.0, 1.0])
    mean = np.mean(directions, axis=0)
    return mean / max(np.linalg.norm(mean), 1e-12)


def unit_vector(t: np.ndarray) -> np.ndarray:
    """The direction of a predicted translation (its depth is in units of a unit translation)."""
    norm = float(np.linalg.norm(t))
    return t / norm if norm > 1e-12 else t


def reference(name: str, arrays: dict, mean_t: np.ndarray) -> tuple[dict, str] | None:
    """A reference method's maps at the arrays' size (depth NaN where none) and their depth unit;
    None where it cannot run (the oracle without known motion)."""
    if name == "sift":
        est = baseline.estimate(arrays["image1"], arrays["image2"], arrays["K"])
        flow = geometry.normalize_flow(torch.from_numpy(est.flow)[None])[0].numpy()
        return {"depth": est.depth, "R": est.R, "t": est.t, "flow": flow, "inliers": est.inliers}, "translation"
    if name == "constant":
        depth = np.asarray(arrays["depth1"], np.float64)
        finite = depth[np.isfinite(depth) & (depth > 0)]
        h, w = depth.shape
        value = float(np.median(finite)) if finite.size else math.nan
        return {"depth": np.full((h, w), value), "R": np.eye(3), "t": mean_t, "flow": np.zeros((2, h, w))}, "gt"
    if arrays["R"] is None or arrays["t"] is None or np.linalg.norm(arrays["t"]) < 1e-6:
        return None
    t = np.asarray(arrays["t"], np.float64)
    depth = oracle.depth(arrays["image1"], arrays["image2"], arrays["K"], arrays["R"], t)
    return {"depth": np.where(depth > 0, depth, np.nan), "R": np.asarray(arrays["R"], np.float64),
            "t": t / np.linalg.norm(t), "flow": None}, "translation"


def as_prediction(maps: dict, unit: str, arrays: dict, frame: dict, at_gt: bool) -> predictions.Prediction:
    """Maps made at the arrays' size, on the scoring frame's pixels, as a Prediction (float32
    depth, 0 where none: exactly what ``--save-predictions`` writes)."""
    if at_gt:
        maps = scoring.to_gt_frame(maps, arrays["K"], frame["K"], frame["depth1"].shape[::-1])
    values = np.nan_to_num(np.asarray(maps["depth"], np.float64), nan=0.0, posinf=0.0).astype(np.float32)
    return predictions.Prediction(values, "depth", unit, maps.get("R"), maps.get("t"), maps.get("flow"))


def score_row(prediction: predictions.Prediction, gt: dict, names) -> dict:
    depth = predictions.to_gt_units(prediction, gt["K"], gt["t"])
    scores = protocols.score_all(names, depth, prediction.R, prediction.t, prediction.flow, gt)
    return {f"{p}.{m}": v for p, values in scores.items() for m, v in values.items()}


class Missing(dict):
    """Samples skipped per predictions folder (``--allow-missing``), with the first message."""


def _folder_prediction(layout, key, shape, settings: Settings, missing: Missing):
    try:
        return predictions.read(layout, key, shape)
    except InputError as error:
        if not settings.allow_missing:
            raise
        count, first = missing.get(layout.method, (0, str(error)))
        missing[layout.method] = (count + 1, first)
        return None


def _made(sample, arrays, output, frame: dict, gt: dict, settings: Settings, mean_t, missing: Missing) -> list:
    """Every method's (name, Prediction, extra columns) for one sample."""
    at_gt = settings.at_gt_resolution
    made = []
    if output is not None:
        output["t"] = unit_vector(output["t"])
        made.append((settings.network.name, as_prediction(output, "translation", arrays, frame, at_gt), {}))
        if settings.save_predictions is not None:
            predictions.write(settings.save_predictions, sample.key, made[-1][1])
    for name in settings.references:
        result = reference(name, arrays, mean_t)
        if result is not None:
            maps, unit = result
            extra = {"inliers": maps["inliers"]} if "inliers" in maps else {}
            made.append((REFERENCE_NAMES[name], as_prediction(maps, unit, arrays, frame, at_gt), extra))
    for layout in settings.folders:
        prediction = _folder_prediction(layout, sample.key, gt["depth"].shape, settings, missing)
        if prediction is not None:
            made.append((layout.method, prediction, {}))
    return made


def score_set(spec: str, settings: Settings, missing: Missing, progress: bool = True) -> list[dict]:
    """Rows for every method and sample of one shard spec."""
    net = settings.network
    mean_t = mean_translation(spec, settings.limit) if "constant" in settings.references else None
    if settings.save_predictions is not None and net is not None:
        predictions.write_layout(settings.save_predictions, net.name, "depth", "translation")
    rows = []
    with tqdm(desc=f"evaluate {spec}", unit="pair", disable=not progress) as bar:
        for batch in scoring.batches(spec, settings.size, settings.batch_size, settings.limit):
            images = [a for _, a in batch]
            outputs = (scoring.predict_arrays(net.model, images, net.device, net.iterations, net.refine)
                       if net else [None] * len(batch))
            for (sample, arrays), output in zip(batch, outputs):
                frame = scoring.native_arrays(sample) if settings.at_gt_resolution else arrays
                gt = truth(frame)
                base = {"dataset": spec, "key": sample.key, "source": sample.source,
                        "motion_known": gt["t"] is not None}
                for method, prediction, extra in _made(sample, arrays, output, frame, gt, settings, mean_t, missing):
                    rows.append({**base, "method": method, **extra, **score_row(prediction, gt, settings.protocols)})
                bar.update(1)
    return rows


def summarize(rows: list[dict], protocol: str) -> dict:
    """Each metric's mean over the rows where it is defined, the pixel and pair counts, and how
    the pixels were chosen and the prediction aligned."""
    out = {}
    for metric in protocols.METRICS[protocol]:
        values = [r[f"{protocol}.{metric}"] for r in rows if not math.isnan(r.get(f"{protocol}.{metric}", math.nan))]
        out[metric] = float(np.mean(values)) if values else None
    out["pixels"] = int(sum(r.get(f"{protocol}.pixels", 0) for r in rows))
    out["pairs"] = len(rows)
    out["alignment"] = protocols.ALIGNMENT[protocol]
    out["pixel_selection"] = protocols.PIXELS[protocol]
    out["mean"] = MEAN
    return out


def methods_of(rows: list[dict]) -> list[str]:
    return list(dict.fromkeys(r["method"] for r in rows))


def by_method(rows: list[dict], names) -> dict:
    """``{protocol: {method: summary}}``."""
    return {p: {m: summarize([r for r in rows if r["method"] == m], p) for m in methods_of(rows)} for p in names}


def metrics_json(rows: list[dict], names) -> dict:
    """The whole set per protocol and method, then the same per source and per shard spec."""
    out = by_method(rows, names)
    for key, group_name in (("source", "by_source"), ("dataset", "by_dataset")):
        groups = defaultdict(list)
        for r in rows:
            groups[r[key]].append(r)
        out[group_name] = {g: by_method(members, names) for g, members in groups.items()}
    return out


def _blocks(rows: list[dict]) -> dict[str, list[dict]]:
    """Column blocks: one per (shard spec, source); named by the source where that is unique."""
    groups = defaultdict(list)
    for r in rows:
        groups[(r["dataset"], r["source"])].append(r)
    sources = [s for _, s in groups]
    return {(s if sources.count(s) == 1 else f"{Path(d).name}:{s}"): g for (d, s), g in groups.items()}


def _cell(value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.1f}" if abs(value) >= 100 else f"{value:.3f}"


def table(rows: list[dict], protocol: str) -> str:
    """A markdown table: a row per method (and the paper's under DeMoN's protocol), a column
    block per dataset, the pair count of each block in its header."""
    blocks = _blocks(rows)
    shown = TABLE_METRICS[protocol]
    header = ["method"] + [f"{name} {m}" for name in blocks for m in shown]
    lines = ["| " + " | ".join(header) + " |", "|---|" + "---:|" * (len(header) - 1)]
    for method in methods_of(rows):
        cells = []
        for group in blocks.values():
            s = summarize([r for r in group if r["method"] == method], protocol)
            cells += [_cell(s[m]) if s["pairs"] else "" for m in shown]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    if protocol in ("demon", "demon-visible"):
        published = {name: paper.table2_rows(group[0]["source"]) for name, group in blocks.items()}
        for method in dict.fromkeys(m for rows_ in published.values() for m in rows_):
            cells = [_cell(published[name].get(method, {}).get(m)) if published[name] else ""
                     for name in blocks for m in shown]
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
    pairs = ", ".join(f"{name}: {len({r['key'] for r in g})} pairs" for name, g in blocks.items())
    note = (f"{protocol}: pixels: {protocols.PIXELS[protocol]}; alignment: {protocols.ALIGNMENT[protocol]}; "
            f"means {MEAN}; {pairs}.")
    if protocol in ("demon", "demon-visible") and any(paper.table2_rows(g[0]["source"]) for g in blocks.values()):
        note += f" '(paper)': {paper.TABLE2_CITATION}, depth at pixels visible in both views."
    return "\n".join([f"### {protocol}", "", *lines, "", note])


def csv_columns(rows: list[dict], names) -> list[str]:
    scored = [f"{p}.{m}" for p in names for m in (*protocols.METRICS[p], "pixels")]
    return ["dataset", "method", "key", "source", "motion_known", "inliers", *scored]
