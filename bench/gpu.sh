#!/usr/bin/env bash
# DeMoN throughput on one GPU at 256 x 192: inference latency of the full chain with 3
# iterations (the paper: 110 ms on a GTX Titan X) and training samples/s (joint stage),
# for the compact model and the paper-size model. Needs only torch and numpy; run from
# the repository root:  bash bench/gpu.sh [--quick]   (WIDTHS="0.25 1.0" picks the models)
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
exec "$PYTHON" - "$@" <<'PY'
import os, sys, time

import torch

from demon_data import geometry
from demon_model.networks import DeMoN, Inputs, count_parameters
from demon_model.stages import StageStep, set_trainable
from demon_model.targets import make_targets

quick = "--quick" in sys.argv
device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
W, H = 256, 192
print(f"device: {torch.cuda.get_device_name() if device.type == 'cuda' else 'cpu'}; torch {torch.__version__}")


def batch(b, seed=0):
    g = torch.Generator().manual_seed(seed)
    K = geometry.demon_intrinsics(W, H, dtype=torch.float32)[None].expand(b, 3, 3)
    yy, xx = torch.meshgrid(torch.arange(H), torch.arange(W), indexing="ij")
    depth = 2 + torch.rand(b, 1, 1, generator=g) * 3 + torch.sin(xx / 17.0) * torch.cos(yy / 13.0)
    aa = torch.randn(b, 3, generator=g) * 0.05
    t = torch.randn(b, 3, generator=g)
    raw = {"depth1": depth.float(), "K": K, "R": geometry.angle_axis_to_matrix(aa), "t": t}
    raw = {k: v.to(device) for k, v in raw.items()}
    gt = make_targets(raw)
    x = Inputs(torch.rand(b, 3, H, W, device=device), torch.rand(b, 3, H, W, device=device), gt["K_normalized"])
    return x, gt


def sync():
    if device.type == "cuda":
        torch.cuda.synchronize()


def timed(fn, repeats):
    fn(); fn(); sync()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    sync()
    return (time.perf_counter() - start) / repeats


def inference_ms(width, dtype):
    model = DeMoN(width).to(device).eval()
    x, _ = batch(1)
    def run():
        with torch.no_grad(), torch.autocast(device.type, dtype=dtype, enabled=dtype != torch.float32):
            model(x, iterations=3)
    return 1000 * timed(run, 5 if quick else 20)


def train_samples_per_s(width, b, dtype):
    torch.manual_seed(0)
    model = DeMoN(width).to(device)
    set_trainable(model, "joint")
    step = StageStep(model, "joint")
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-4)
    x, gt = batch(b)
    def run():
        with torch.autocast(device.type, dtype=dtype, enabled=dtype != torch.float32):
            loss = sum(step(x, gt).values())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
    seconds = timed(run, 3 if quick else 10)
    peak = torch.cuda.max_memory_allocated() / 2**30 if device.type == "cuda" else float("nan")
    return b / seconds, peak


rows = []
for width in (float(w) for w in os.environ.get("WIDTHS", "0.25 1.0").split()):
    params = count_parameters(DeMoN(width))
    for dtype in (torch.float32, torch.bfloat16):
        ms = inference_ms(width, dtype)
        sps, peak = train_samples_per_s(width, 8 if quick else 32, dtype)
        rows.append((width, params, str(dtype).split(".")[-1], ms, sps, peak))
        print(f"width {width:<5} params {params:>11,} {rows[-1][2]:>9}: forward (3 iterations, batch 1) "
              f"{ms:7.1f} ms (paper 110 ms, ratio {110 / ms:5.2f}x)   train {sps:7.1f} samples/s, peak {peak:5.1f} GiB")
PY
