"""Evaluate a DeMoN checkpoint beside the classic baseline, with the paper's metrics.

    python -m demon_model.evaluate --checkpoint R/last.pt --shards D [--shards E ...]

Prints one table per dataset (shard spec and source) with DeMoN and SIFT + five-point
RANSAC + recoverPose (depth from DIS flow) side by side, as the paper's Table 2, and
writes a per-sample CSV. Depth measures are computed at the network's input size over
pixels with valid ground truth visible in both views, ground-truth depth divided by
|t12|; pairs without known motion (NYU-style) get sc-inv on all valid pixels only.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F
from tqdm import tqdm

from demon_data import geometry
from demon_data.errors import InputError
from demon_data.shards import reader
from demon_model import baseline, checkpoint, data, metrics, targets
from demon_model.networks import DeMoN, Inputs

COLUMNS = ("l1_inv", "sc_inv", "l1_rel", "a1", "a2", "a3", "rot_deg", "tran_deg", "epe")
HEADERS = ("L1-inv", "sc-inv", "L1-rel", "d<1.25", "d<1.25^2", "d<1.25^3", "rot", "tran", "EPE")
METHODS = ("DeMoN", "SIFT+5pt")


def ground_truth(arrays: dict) -> dict:
    """Depth in units of |t12|, visibility in both views, unit motion and full-res flow."""
    depth = np.asarray(arrays["depth1"], np.float64)
    K = np.asarray(arrays["K"], np.float64)
    if arrays["R"] is None or arrays["t"] is None or np.linalg.norm(arrays["t"]) < 1e-6:
        return {"motion_known": False, "depth": depth}
    to_t = lambda a: torch.from_numpy(np.asarray(a, np.float64))[None]  # noqa: E731
    gt = targets.make_targets({"depth1": to_t(depth), "K": to_t(K), "R": to_t(arrays["R"]), "t": to_t(arrays["t"])})
    scale = float(np.linalg.norm(arrays["t"]))
    R, t_unit = to_t(arrays["R"]).float(), gt["translation"]
    visible = geometry.visibility_mask(to_t(depth), to_t(K), to_t(arrays["R"]), to_t(arrays["t"]), depth.shape)[0]
    flow = targets.flow_from_inverse_depth(gt["full"]["inv_depth"], gt["full"]["K"], R, t_unit)[0]
    return {"motion_known": True, "depth": depth / scale, "visible": visible.numpy(), "R": np.asarray(arrays["R"]),
            "t": t_unit[0].double().numpy(), "flow": flow.double().numpy()}


def score(depth, R, t, flow_normalized, gt: dict) -> dict[str, float]:
    """All measures of one prediction; ``flow_normalized`` is (2,H,W) at the input size."""
    if not gt["motion_known"]:
        return {"sc_inv": metrics.sc_inv(depth, gt["depth"])}
    row = metrics.depth_errors(depth, gt["depth"], gt["visible"])
    row["rot_deg"] = metrics.rotation_error_deg(R, gt["R"])
    row["tran_deg"] = metrics.translation_angle_deg(t, gt["t"])
    row["epe"] = metrics.flow_epe(flow_normalized, gt["flow"], gt["visible"])
    return row


@torch.no_grad()
def predict_arrays(model: DeMoN, items: list[dict], device, iterations: int = 3) -> list[dict]:
    """Network predictions for samples at the network's size: depth (H,W) in units of the
    unit translation, R (3x3), t (3), normalised flow upsampled to (2,H,W)."""
    image = lambda n: torch.from_numpy(np.stack([i[n] for i in items])).permute(0, 3, 1, 2).float().div(255)  # noqa: E731
    h, w = items[0]["depth1"].shape
    K = torch.from_numpy(np.stack([i["K"] for i in items])).float()
    x = Inputs(image("image1").to(device), image("image2").to(device),
               geometry.normalize_intrinsics(K, w, h).to(device))
    out = model(x, iterations=iterations)
    flow = F.interpolate(out["flow"].float(), size=(h, w), mode="bilinear", align_corners=False)
    R = geometry.angle_axis_to_matrix(out["rotation"].double())
    inv = out["depth_full"].double()
    depth = torch.where(inv > 0, 1.0 / inv, torch.full_like(inv, float("nan")))
    return [{"depth": depth[i].cpu().numpy(), "R": R[i].cpu().numpy(), "t": out["translation"][i].double().cpu().numpy(),
             "flow": flow[i].double().cpu().numpy()} for i in range(len(items))]


def _batches(spec: str, size, batch_size: int, limit: int | None):
    batch = []
    for i, sample in enumerate(reader.iter_pair_samples(spec)):
        if limit is not None and i >= limit:
            break
        batch.append((sample, data.to_size(sample, size)))
        if len(batch) == batch_size:
            yield batch
            batch = []
    if batch:
        yield batch


def evaluate_network(model, spec, size, device, limit=None, iterations=3, batch_size=8, with_baseline=False,
                     progress=False) -> list[dict]:
    """Per-sample rows (``method``, ``key``, ``source``, measures) for DeMoN and, optionally, the baseline."""
    rows = []
    bar = tqdm(desc=f"evaluate {spec}", unit="pair", disable=not progress)
    for batch in _batches(spec, size, batch_size, limit):
        preds = predict_arrays(model, [a for _, a in batch], device, iterations)
        for (sample, arrays), pred in zip(batch, preds):
            gt = ground_truth(arrays)
            base = {"key": sample.key, "source": sample.source, "motion_known": gt["motion_known"]}
            rows.append({**base, "method": "DeMoN", **score(pred["depth"], pred["R"], pred["t"], pred["flow"], gt)})
            if with_baseline:
                est = baseline.estimate(arrays["image1"], arrays["image2"], arrays["K"])
                flow = geometry.normalize_flow(torch.from_numpy(est.flow)[None])[0].numpy()
                rows.append({**base, "method": "SIFT+5pt", "inliers": est.inliers,
                             **score(est.depth, est.R, est.t, flow, gt)})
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


def format_table(title: str, summaries: dict[str, dict[str, float]]) -> str:
    lines = [title, f"{'method':<10}" + "".join(f"{h:>10}" for h in HEADERS) + f"{'pairs':>7}"]
    for method, s in summaries.items():
        cells = "".join(f"{'-' if math.isnan(s[c]) else format(s[c], '.3f'):>10}" for c in COLUMNS)
        lines.append(f"{method:<10}{cells}{int(s['pairs']):>7}")
    return "\n".join(lines)


def write_csv(path: Path, rows: list[dict]) -> None:
    columns = ["dataset", "method", "key", "source", "motion_known", "inliers", *COLUMNS]
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m demon_model.evaluate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--shards", action="append", required=True, help="shard directory, brace pattern or glob; repeatable")
    p.add_argument("--csv", help="per-sample CSV (default: eval.csv beside the checkpoint)")
    p.add_argument("--iterations", type=int, default=3, help="iterative net applications (paper: 3)")
    p.add_argument("--size", help="network input WxH (default: the training size)")
    p.add_argument("--limit", type=int, help="at most this many pairs per shard spec")
    p.add_argument("--batch-size", type=int, default=8)
    p.add_argument("--no-baseline", action="store_true")
    p.add_argument("--device", default="auto")
    return p


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    try:
        run(args)
    except InputError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)


def run(args) -> None:
    if not Path(args.checkpoint).is_file():
        sys.exit(f"error: {args.checkpoint}: no such checkpoint")
    device = torch.device("cuda" if args.device == "auto" and torch.cuda.is_available() else
                          ("cpu" if args.device == "auto" else args.device))
    model, config = checkpoint.load_model(args.checkpoint)
    model.to(device)
    size = data.parse_size(args.size or config["size"])
    all_rows = []
    for spec in args.shards:
        rows = evaluate_network(model, spec, size, device, args.limit, args.iterations, args.batch_size,
                                with_baseline=not args.no_baseline, progress=True)
        for r in rows:
            r["dataset"] = spec
        all_rows += rows
        by_source = defaultdict(list)
        for r in rows:
            by_source[r["source"]].append(r)
        for source, group in sorted(by_source.items()):
            summaries = {m: summarize([r for r in group if r["method"] == m]) for m in METHODS}
            summaries = {m: s for m, s in summaries.items() if s["pairs"]}
            print("\n" + format_table(f"{spec} [{source}]", summaries))
    path = Path(args.csv) if args.csv else Path(args.checkpoint).with_name("eval.csv")
    write_csv(path, all_rows)
    print(f"\nper-sample results: {path}", file=sys.stderr)


if __name__ == "__main__":
    main()
