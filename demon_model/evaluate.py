"""Score a DeMoN checkpoint, predictions of any method and reference methods under the
protocols of the literature, with a table per protocol, a per-sample CSV and a JSON summary.

    python -m demon_model.evaluate --checkpoint R/last.pt --shards D [--shards E ...]
    python -m demon_model.evaluate --predictions P --shards D --protocol all --metrics-json m.json
    python -m demon_model.evaluate --checkpoint R/last.pt --shards D --save-predictions P
    python -m demon_model.evaluate --checkpoint R/last.pt --shards synth/ --shards tum/ \
        --references sift,constant,oracle --protocol all

Methods: the checkpoint (``DeMoN``), each ``--predictions [NAME=]DIR`` folder
(``DIR/{key}.npy``: float32 depth at the ground truth's size, 0 where none; optional
``DIR/{key}.json`` with ``R``, ``t``, the motion of view 2 relative to view 1;
``demon_model/predictions.py``) and the references (``SIFT+5pt``, ``constant``,
``Base-Oracle``: plane sweep with the true motion). ``--save-predictions`` writes the
checkpoint's predictions in that layout (with a method.json saying how to read them), so that
scoring the folder gives the checkpoint's own figures.

Protocols (``demon_model/protocols.py``, docs/evaluation.md): ``demon`` (default: L1-inv,
sc-inv, L1-rel, rotation and translation-direction errors, flow EPE where a method gives flow,
as the released lmb-freiburg/demon evaluation), ``dpsnet``, ``robustmvd``, ``deepv2d``, ``all``
(those four), ``demon-visible`` (``demon`` over the pixels visible in view 2, as the paper's
Table 2) and ``single-image`` (sc-inv in Eigen's crop, the paper's NYU comparison), or several
comma-separated. Each table says which pixels it averaged and how the prediction was aligned.

Image-based methods run at the network's input size and are scored there, or with
``--at-gt-resolution`` at the ground truth's own size and intrinsics, the prediction mapped
there (nearest neighbour, flow rescaled), as the released evaluation does; ground-truth pixels
outside the network's view then count as unpredicted. Predictions folders are always scored at
the ground truth's size, so ``--predictions`` and ``--save-predictions`` imply it.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from demon_data import geometry
from demon_data.errors import InputError
from demon_model import baseline, benchmark, checkpoint, data, metrics, predictions, protocols
from demon_model.scoring import batches, ground_truth, native_arrays, predict_arrays, to_gt_frame

COLUMNS = ("l1_inv", "sc_inv", "l1_rel", "a1", "a2", "a3", "rot_deg", "tran_deg", "epe")
PIXELS = {
    "two-view": "L1-inv, sc-inv, L1-rel and the d<1.25^k accuracies average over every pixel with valid ground-truth "
                "depth; EPE over every pixel with ground-truth flow; rot and tran (angle of the translation "
                "direction, 90 for a zero prediction) over pairs",
    "single-image": "sc-inv averages over the pixels with valid ground-truth depth inside Eigen's crop",
}


def pixels_note(protocol: str, at_gt_resolution: bool) -> str:
    where = "at the ground truth's resolution" if at_gt_resolution else "at the network's input size"
    return f"Pixels: {PIXELS[protocol]}; {where}."


def score(depth, R, t, flow_normalized, gt: dict, protocol: str = "two-view") -> dict[str, float]:
    """The measures the training's validation reports for one prediction (``two-view``: the
    ``demon`` protocol's, with the d<1.25^k accuracies; ``single-image``); ``flow_normalized``
    is (2,H,W)."""
    if protocol == "single-image":
        return {"sc_inv": metrics.sc_inv(depth, gt["depth"], protocols.eigen_crop(*gt["depth"].shape))}
    if not gt["motion_known"]:
        return {"sc_inv": metrics.sc_inv(depth, gt["depth"])}
    row = metrics.depth_errors(depth, gt["depth"])
    row["rot_deg"] = metrics.rotation_error_deg(R, gt["R"])
    row["tran_deg"] = metrics.translation_angle_deg(t, gt["t"])
    row["epe"] = metrics.flow_epe(flow_normalized, gt["flow"])
    return row


def evaluate_network(model, spec, size, device, limit=None, iterations=3, batch_size=8, with_baseline=False,
                     progress=False, protocol="two-view", at_gt_resolution=False, refine=True) -> list[dict]:
    """Per-sample rows (``method``, ``key``, ``source``, measures) for DeMoN and, optionally, the baseline."""
    rows = []
    bar = tqdm(desc=f"evaluate {spec}", unit="pair", disable=not progress)
    for batch in batches(spec, size, batch_size, limit):
        preds = predict_arrays(model, [a for _, a in batch], device, iterations, refine)
        for (sample, arrays), pred in zip(batch, preds):
            gt = ground_truth(native_arrays(sample) if at_gt_resolution else arrays)
            gt_size = gt["depth"].shape[::-1]
            mapped = lambda p: to_gt_frame(p, arrays["K"], gt["K"], gt_size) if at_gt_resolution else p  # noqa: E731
            base = {"key": sample.key, "source": sample.source, "motion_known": gt["motion_known"]}
            p = mapped(pred)
            rows.append({**base, "method": "DeMoN", **score(p["depth"], p["R"], p["t"], p["flow"], gt, protocol)})
            if with_baseline:
                est = baseline.estimate(arrays["image1"], arrays["image2"], arrays["K"])
                flow = geometry.normalize_flow(torch.from_numpy(est.flow)[None])[0].numpy()
                p = mapped({"depth": est.depth, "R": est.R, "t": est.t, "flow": flow})
                rows.append({**base, "method": "SIFT+5pt", "inliers": est.inliers,
                             **score(p["depth"], p["R"], p["t"], p["flow"], gt, protocol)})
            bar.update(1)
    bar.close()
    return rows


def summarize(rows: list[dict]) -> dict[str, float]:
    """Mean of every measure over samples (NaN-free samples only, per measure), and the count."""
    out = {"pairs": float(len(rows))}
    for name in COLUMNS:
        values = [r[name] for r in rows if name in r and not math.isnan(r[name])]
        out[name] = float(np.mean(values)) if values else math.nan
    return out


def write_csv(path: Path, rows: list[dict], columns: list[str] | None = None) -> None:
    columns = columns or ["dataset", "method", "key", "source", "motion_known", "inliers", *COLUMNS]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")  # a killed run leaves the previous file whole
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(path)


def parse_references(text: str) -> tuple[str, ...]:
    names = tuple(n for n in text.split(",") if n) if text != "none" else ()
    unknown = [n for n in names if n not in benchmark.REFERENCES]
    if unknown:
        raise InputError(f"--references {text}: unknown {', '.join(unknown)} (choose from "
                         f"{', '.join(benchmark.REFERENCES)} or none)")
    return names


def parse_folders(args) -> list[predictions.Layout]:
    layouts = []
    for item in args.predictions or []:
        name, _, folder = item.rpartition("=") if "=" in item else ("", "", item)
        layouts.append(predictions.read_layout(folder, args.prediction_kind, args.depth_unit, name or None))
    return layouts


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m demon_model.evaluate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", help="a trained checkpoint to score (the DeMoN row)")
    p.add_argument("--shards", action="append", required=True,
                   help="shard directory, brace pattern or glob; repeatable (one column block per set and source)")
    p.add_argument("--predictions", action="append", metavar="[NAME=]DIR",
                   help="a folder of another method's predictions ({key}.npy, optional {key}.json); repeatable")
    p.add_argument("--prediction-kind", choices=predictions.KINDS,
                   help="what the .npy maps hold (default: the folder's method.json)")
    p.add_argument("--depth-unit", choices=predictions.DEPTH_UNITS,
                   help="gt: the ground truth's unit; translation: units of the method's own |t| "
                   "(default: the folder's method.json)")
    p.add_argument("--allow-missing", action="store_true",
                   help="count and skip samples without a usable prediction (default: stop naming the key)")
    p.add_argument("--save-predictions", metavar="DIR", help="write the checkpoint's predictions there")
    p.add_argument("--protocol", default="demon",
                   help="comma-separated: demon (default), dpsnet, robustmvd, deepv2d, all (those four), "
                   "demon-visible (demon over the pixels visible in view 2, the paper's Table 2) or single-image")
    p.add_argument("--references", default="sift", type=str,
                   help="reference methods, comma-separated: sift, constant, oracle, or none (default: sift)")
    p.add_argument("--no-baseline", action="store_true", help="same as --references none")
    p.add_argument("--csv", help="per-sample CSV with every protocol's columns "
                   "(default: eval.csv beside the checkpoint, else in the current folder)")
    p.add_argument("--metrics-json", metavar="FILE", help="write {protocol: {method: {metric: value, ...}}}, "
                   "then the same by_source and by_dataset")
    p.add_argument("--iterations", type=int, default=3, help="iterative net applications (paper: 3)")
    p.add_argument("--no-refine", action="store_true",
                   help="score the last encoder-decoder's depth, upsampled bilinearly, not the refinement net's "
                   "(for a checkpoint trained without the refine stage, e.g. the bootstrap net alone with "
                   "--iterations 0)")
    p.add_argument("--size", help="network input WxH (default: the training size, or 256x192 without a checkpoint)")
    p.add_argument("--limit", type=int, help="at most this many pairs per shard spec")
    p.add_argument("--batch-size", type=int, default=8)
    p.add_argument("--at-gt-resolution", action="store_true",
                   help="score at the ground truth's size, the predictions mapped there (default: network size)")
    p.add_argument("--device", default="auto")
    return p


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    try:
        run(args)
    except InputError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)


def _network(args) -> tuple[benchmark.Network | None, dict]:
    if args.checkpoint is None:
        return None, {}
    if not Path(args.checkpoint).is_file():
        raise InputError(f"{args.checkpoint}: no such checkpoint")
    device = torch.device("cuda" if args.device == "auto" and torch.cuda.is_available() else
                          ("cpu" if args.device == "auto" else args.device))
    model, config = checkpoint.load_model(args.checkpoint)
    return benchmark.Network(model.to(device), device, args.iterations, not args.no_refine), config


def settings_from(args) -> benchmark.Settings:
    network, config = _network(args)
    folders = parse_folders(args)
    references = () if args.no_baseline else parse_references(args.references)
    if network is None and not folders and not references:
        raise InputError("nothing to score: give --checkpoint, --predictions or --references")
    if args.save_predictions and network is None:
        raise InputError("--save-predictions needs --checkpoint")
    return benchmark.Settings(
        size=data.network_size(args.size or config.get("size", "256x192")), protocols=protocols.resolve(args.protocol),
        at_gt_resolution=args.at_gt_resolution or bool(folders) or bool(args.save_predictions),
        batch_size=args.batch_size, limit=args.limit, network=network, references=references, folders=folders,
        allow_missing=args.allow_missing,
        save_predictions=Path(args.save_predictions) if args.save_predictions else None)


def _write_json(path: Path, content: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(content, indent=2, allow_nan=False))
    tmp.replace(path)


def run(args) -> None:
    settings = settings_from(args)
    missing = benchmark.Missing()
    rows = []
    for spec in args.shards:
        rows += benchmark.score_set(spec, settings, missing)
    if not rows:
        raise InputError(f"{', '.join(args.shards)}: no samples scored")
    for protocol in settings.protocols:
        print("\n" + benchmark.table(rows, protocol))
    where = "the ground truth's resolution" if settings.at_gt_resolution else "the network's input size"
    print(f"\nScored at {where}.")
    for method, (count, first) in missing.items():
        print(f"{method}: skipped {count} samples without a usable prediction (first: {first})", file=sys.stderr)
    default = Path(args.checkpoint).with_name("eval.csv") if args.checkpoint else Path("eval.csv")
    path = Path(args.csv) if args.csv else default
    write_csv(path, rows, benchmark.csv_columns(rows, settings.protocols))
    print(f"per-sample results: {path}", file=sys.stderr)
    if args.metrics_json:
        _write_json(Path(args.metrics_json), benchmark.metrics_json(rows, settings.protocols))
        print(f"metrics: {args.metrics_json}", file=sys.stderr)
    if settings.save_predictions:
        print(f"predictions: {settings.save_predictions}", file=sys.stderr)


if __name__ == "__main__":
    main()
