"""Which part keeps the compact DeMoN from learning motion in minutes: train one
encoder-decoder of the bootstrap net alone for a CPU budget and score it on held-out pairs.

    .venv/bin/python bench/learn_parts.py flow1 --train T --val V --minutes 2.5 --lr 1e-3 --weight flow_gradient=0
    .venv/bin/python bench/learn_parts.py dm1 --train T --val V --minutes 2.5 --flow gt --motion-only

``flow1``: endpoint error of the 1/4-resolution flow against ground truth, beside zero flow.
``dm1``: rotation error (beside predicting no rotation) and translation-direction error of
the depth-motion net, whose flow input is the ground truth (``--flow gt``, confidence 1),
zero (``--flow zero``: motion from the images alone) or the untrained flow net's output.
Budget: process CPU time, loading included; one torch thread.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import torch

from demon_data import geometry
from demon_model import data, losses as L, train
from demon_model.networks import DeMoN

SIZE = (128, 96)
MOTION_ONLY = {"depth": 0.0, "depth_gradient": 0.0, "normals": 0.0}


def batches(spec: str, batch_size: int, training: bool):
    stream = data.TrainStream(data.shard_sets([[spec]]), batch_size, SIZE, augmentation=training,
                              shuffle_buffer=256 if training else 1)
    for batch in stream:
        batch.pop("stream")
        yield train.prepare(batch, torch.device("cpu"))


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
    e, z = err(model.bootstrap_flow(x)["flow"]), err(torch.zeros_like(g))
    ok = torch.isfinite(e)
    return {"epe": float(e[ok].mean()), "epe_zero_flow": float(z[ok].mean())}


def score_motion(model, x, gt, args) -> dict[str, float]:
    out = model.bootstrap_depth_motion(x, flow_input(model, args.flow, x, gt))
    R = geometry.angle_axis_to_matrix(out["rotation"].double())
    R_gt = geometry.angle_axis_to_matrix(gt["rotation"].double())
    trace = (R @ R_gt.transpose(1, 2)).diagonal(dim1=1, dim2=2).sum(-1)
    t, t_gt = out["translation"].double(), gt["translation"].double()
    cos_t = (t * t_gt).sum(-1) / (t.norm(dim=-1) * t_gt.norm(dim=-1)).clamp_min(1e-12)
    return {"rot_deg": float(angle_deg((trace - 1) / 2).mean()),
            "no_rotation_deg": float(torch.rad2deg(gt["rotation"].double().norm(dim=-1)).mean()),
            "tran_deg": float(angle_deg(cos_t).mean())}


def losses(model, x, gt, args, weights) -> dict[str, torch.Tensor]:
    if args.part == "flow1":
        return L.flow_losses(model.bootstrap_flow(x), gt["low"], weights)
    out = model.bootstrap_depth_motion(x, flow_input(model, args.flow, x, gt))
    merged = {**gt["low"], "rotation": gt["rotation"], "translation": gt["translation"]}
    return L.depth_motion_losses(out, merged, weights)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("part", choices=("flow1", "dm1"))
    p.add_argument("--train", required=True)
    p.add_argument("--val", required=True)
    p.add_argument("--val-pairs", type=int, default=64)
    p.add_argument("--minutes", type=float, default=2.5, help="CPU minutes of training")
    p.add_argument("--evals", type=int, default=4)
    p.add_argument("--lr", type=float, default=2e-4)
    p.add_argument("--batch-size", type=int, default=8)
    p.add_argument("--weight", action="append", default=[], metavar="NAME=VALUE", help="released-v2 weight override")
    p.add_argument("--motion-only", action="store_true", help="dm1: depth and normal losses off")
    p.add_argument("--flow", choices=("gt", "zero", "pred"), default="gt", help="dm1's flow input")
    args = p.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    weights = {**(MOTION_ONLY if args.motion_only else {}), **train._weights(args.weight)}
    weights = L.LossWeights(**{**L.LossWeights().as_dict(), **weights})
    model = DeMoN(0.25)
    net = getattr(model, args.part)
    optimizer = torch.optim.Adam(net.parameters(), lr=args.lr, eps=1e-6, weight_decay=4e-4)
    val = []
    for item in batches(args.val, 8, False):
        val.append(item)
        if len(val) * 8 >= args.val_pairs:
            break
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
    main()
