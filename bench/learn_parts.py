"""Which part keeps the compact DeMoN from learning motion in minutes: train one
encoder-decoder of the bootstrap net alone for a CPU budget and score it on held-out pairs.

    .venv/bin/python bench/learn_parts.py flow1 --train T --val V --minutes 2.5 --lr 1e-3 --weight flow_gradient=0
    .venv/bin/python bench/learn_parts.py dm1 --train T --val V --minutes 2.5 --flow gt --motion-only

``flow1``: endpoint error of the 1/4-resolution flow (``epe``) and of the 1/32 one (``epe5``)
against ground truth, beside zero flow.
``dm1``: rotation error (beside predicting no rotation) and translation-direction error of
the depth-motion net, whose flow input is the ground truth (``--flow gt``, confidence 1),
zero (``--flow zero``: motion from the images alone) or the untrained flow net's output.
``linear``: how much motion the flow carries, without any network: a ridge regression from
the ground-truth flow, area-averaged to the motion head's grid, to rotation and translation,
fitted on the training pairs (no augmentation) and scored like ``dm1``.
Budget: process CPU time, loading included; one torch thread.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from demon_data import geometry
from demon_data.cli import OneLineErrorParser
from demon_data.commands.common import bounded, count
from demon_data.errors import exit_on_bad_input
from demon_model import data, losses as L
from demon_model.networks import MOTION_GRID, DeMoN
from demon_model.stage_training import prepare
from demon_model.train_config import loss_weights

SIZE = (128, 96)
MOTION_ONLY = {"depth": 0.0, "depth_gradient": 0.0, "normals": 0.0}


def batches(spec: str, batch_size: int, training: bool):
    stream = data.TrainStream(data.shard_sets([[spec]]), batch_size, SIZE, augmentation=training,
                              shuffle_buffer=256 if training else 1)
    for batch in stream:
        batch.pop("stream")
        yield prepare(batch, torch.device("cpu"))


def flow_input(model, mode: str, x, gt) -> dict:
    if mode == "pred":
        with torch.no_grad():
            return model.bootstrap_flow(x)
    flow = torch.nan_to_num(gt["low"]["flow"], nan=0.0) if mode == "gt" else torch.zeros_like(gt["low"]["flow"])
    return {"flow": flow, "conf": torch.ones_like(flow) if mode == "gt" else torch.zeros_like(flow)}


def angle_deg(cos: torch.Tensor) -> torch.Tensor:
    return torch.rad2deg(torch.acos(cos.clamp(-1, 1)))


def score_flow(model, x, gt, args) -> dict[str, float]:
    g = gt["low"]["flow"]
    err = lambda f: ((f - g) ** 2).sum(1).sqrt()  # noqa: E731
    out = model.bootstrap_flow(x)
    e, z = err(out["flow"]), err(torch.zeros_like(g))
    ok = torch.isfinite(e)
    g5 = gt["low"]["flow5"]
    e5, z5 = ((out["flow5"] - g5) ** 2).sum(1).sqrt(), (g5 ** 2).sum(1).sqrt()
    ok5 = torch.isfinite(e5)
    return {"epe": float(e[ok].mean()), "epe_zero_flow": float(z[ok].mean()),
            "epe5": float(e5[ok5].mean()), "epe5_zero": float(z5[ok5].mean())}


def score_motion(model, x, gt, args) -> dict[str, float]:
    out = model.bootstrap_depth_motion(x, flow_input(model, args.flow, x, gt))
    return motion_errors(out["rotation"], out["translation"], gt)


def motion_errors(rotation: torch.Tensor, translation: torch.Tensor, gt: dict) -> dict[str, float]:
    """Mean rotation error, the no-rotation baseline's and the translation-direction error (deg)."""
    R = geometry.angle_axis_to_matrix(rotation.double())
    R_gt = geometry.angle_axis_to_matrix(gt["rotation"].double())
    trace = (R @ R_gt.transpose(1, 2)).diagonal(dim1=1, dim2=2).sum(-1)
    t, t_gt = translation.double(), gt["translation"].double()
    cos_t = (t * t_gt).sum(-1) / (t.norm(dim=-1) * t_gt.norm(dim=-1)).clamp_min(1e-12)
    return {"rot_deg": float(angle_deg((trace - 1) / 2).mean()),
            "no_rotation_deg": float(torch.rad2deg(gt["rotation"].double().norm(dim=-1)).mean()),
            "tran_deg": float(angle_deg(cos_t).mean())}


def pooled_flow(gt: dict) -> torch.Tensor:
    """The regression's inputs: the ground-truth flow on the motion grid, and a constant 1."""
    flow = F.adaptive_avg_pool2d(torch.nan_to_num(gt["low"]["flow"], nan=0.0), MOTION_GRID).flatten(1).double()
    return torch.cat([flow, torch.ones(len(flow), 1, dtype=flow.dtype)], 1)


def linear_motion(args) -> None:
    """Fit motion = [pooled flow, 1] W by ridge regression (``--ridge``) and print its errors."""
    train_set = [(pooled_flow(gt), torch.cat([gt["rotation"], gt["translation"]], 1).double())
                 for x, gt in limited(batches(args.train, 8, False), args.train_pairs)]
    X = torch.cat([f for f, _ in train_set])
    Y = torch.cat([y for _, y in train_set])
    W = torch.linalg.solve(X.T @ X + args.ridge * torch.eye(X.shape[1], dtype=X.dtype), X.T @ Y)
    rows = []
    for x, gt in limited(batches(args.val, 8, False), args.val_pairs):
        motion = pooled_flow(gt) @ W
        rows.append(motion_errors(motion[:, :3], motion[:, 3:], gt))
    cells = " ".join(f"{k} {np.mean([r[k] for r in rows]):.4g}" for k in rows[0])
    print(f"linear map from ground-truth flow ({len(X)} training pairs, ridge {args.ridge:g}): {cells}")


def limited(items, pairs: int):
    """Batches of 8 until ``pairs`` pairs are taken."""
    taken = 0
    for item in items:
        yield item
        taken += len(item[1]["rotation"])
        if taken >= pairs:
            return


def losses(model, x, gt, args, weights) -> dict[str, torch.Tensor]:
    if args.part == "flow1":
        return L.flow_losses(model.bootstrap_flow(x), gt["low"], weights)
    out = model.bootstrap_depth_motion(x, flow_input(model, args.flow, x, gt))
    merged = {**gt["low"], "rotation": gt["rotation"], "translation": gt["translation"]}
    return L.depth_motion_losses(out, merged, weights)


def main() -> None:
    p = OneLineErrorParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("part", choices=("flow1", "dm1", "linear"))
    p.add_argument("--train", required=True)
    p.add_argument("--val", required=True)
    p.add_argument("--val-pairs", type=count, default=64)
    p.add_argument("--train-pairs", type=count, default=3200, help="linear: training pairs to fit on")
    p.add_argument("--ridge", type=bounded(float, 0), default=0.1, help="linear: ridge penalty")
    p.add_argument("--minutes", type=bounded(float, above=0), default=2.5, help="CPU minutes of training")
    p.add_argument("--evals", type=count, default=4)
    p.add_argument("--lr", type=bounded(float, above=0), default=2e-4)
    p.add_argument("--batch-size", type=count, default=8)
    p.add_argument("--weight", action="append", default=[], metavar="NAME=VALUE", help="released-v2 weight override")
    p.add_argument("--motion-only", action="store_true", help="dm1: depth and normal losses off")
    p.add_argument("--flow", choices=("gt", "zero", "pred"), default="gt", help="dm1's flow input")
    args = p.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    if args.part == "linear":
        linear_motion(args)
        return
    weights = {**(MOTION_ONLY if args.motion_only else {}), **loss_weights(args.weight)}
    weights = L.LossWeights(**{**L.LossWeights().as_dict(), **weights})
    model = DeMoN(0.25)
    net = getattr(model, args.part)
    optimizer = torch.optim.Adam(net.parameters(), lr=args.lr, eps=1e-6, weight_decay=4e-4)
    val = list(limited(batches(args.val, 8, False), args.val_pairs))
    score = score_flow if args.part == "flow1" else score_motion

    @torch.no_grad()
    def validate(used: float, step: int) -> None:
        net.eval()
        rows = [score(model, x, gt, args) for x, gt in val]
        net.train()
        cells = " ".join(f"{k} {np.mean([r[k] for r in rows]):.4g}" for k in rows[0])
        print(f"{used / 60:.2f} CPU min, step {step}: {cells}", flush=True)

    budget = args.minutes * 60
    marks = [budget * (i + 1) / args.evals for i in range(args.evals)]
    used, step = 0.0, 0
    validate(used, step)
    stream = batches(args.train, args.batch_size, True)
    while marks:
        start = time.process_time()  # loading counts: it runs in this process
        x, gt = next(stream)
        total = sum(losses(model, x, gt, args, weights).values())
        optimizer.zero_grad()
        total.backward()
        torch.nn.utils.clip_grad_value_(net.parameters(), 100)
        optimizer.step()
        step += 1
        used += time.process_time() - start
        if used >= marks[0]:
            marks.pop(0)
            validate(used, step)


if __name__ == "__main__":
    with exit_on_bad_input(Path(__file__).name):
        main()
