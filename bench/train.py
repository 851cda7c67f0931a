"""Training throughput on this machine's CPU: the compact DeMoN against the paper-size one,
and the shard loader against what the compact model consumes.

    .venv/bin/python bench/train.py [--shards D] [--size 256x192] [--batch 8] [--steps 3]

Without --shards it writes 16 synth pairs to a temporary directory first. Each model runs
in its own process so that its peak memory (max RSS) is its own. On a shared machine the
wall-clock rate depends on the other load; samples per CPU-second (all threads) less so.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def loader_rate(shards: str, size, batch: int, batches: int) -> float:
    from demon_model import data

    stream = data.TrainStream(data.shard_sets([[shards]]), batch, size, shuffle_buffer=16)
    it = iter(stream)
    next(it)
    start = time.perf_counter()
    for _ in range(batches):
        next(it)
    return batches * batch / (time.perf_counter() - start)


def _train_rate(shards, size, batch, steps, width, queue):
    import torch

    from demon_model import data, train
    from demon_model.networks import DeMoN, count_parameters
    from demon_model.stages import StageStep, set_trainable

    torch.manual_seed(0)
    model = DeMoN(width)
    set_trainable(model, "joint")
    step_module = StageStep(model, "joint")
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-4)
    batch_data = next(iter(data.TrainStream(data.shard_sets([[shards]]), batch, size)))
    batch_data.pop("stream")
    x, gt = train.prepare(batch_data, torch.device("cpu"))

    def one():
        loss = sum(step_module(x, gt, True).values())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    one()
    start, cpu_start = time.perf_counter(), time.process_time()
    for _ in range(steps):
        one()
    rate = steps * batch / (time.perf_counter() - start)
    cpu_rate = steps * batch / (time.process_time() - cpu_start)
    queue.put((rate, cpu_rate, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, count_parameters(model)))


def train_rate(*args):
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_train_rate, args=(*args, queue))
    proc.start()
    result = queue.get()
    proc.join()
    return result


def torch_threads() -> int:
    import torch

    return torch.get_num_threads()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--shards")
    p.add_argument("--size", default="256x192")
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--steps", type=int, default=3)
    p.add_argument("--width", type=float, default=0.25)
    p.add_argument("--baseline-width", type=float, default=1.0)
    args = p.parse_args()
    from demon_model.data import parse_size

    size = parse_size(args.size)
    tmp = None
    shards = args.shards
    if shards is None:
        tmp = tempfile.TemporaryDirectory()
        shards = str(Path(tmp.name) / "synth")
        subprocess.run([sys.executable, "-m", "demon_data.cli", "synth", "--n", "16", "--size", args.size,
                        "--out", shards, "--quiet"], check=True)
    loader = loader_rate(shards, size, args.batch, 4)
    compact, compact_cpu, compact_mem, compact_params = train_rate(shards, size, args.batch, args.steps, args.width)
    full, full_cpu, full_mem, full_params = train_rate(shards, size, args.batch, args.steps, args.baseline_width)
    print(f"input {args.size}, batch {args.batch}, joint stage, CPU ({torch_threads()} torch threads)")
    print(f"compact DeMoN (width {args.width}, {compact_params:,} parameters): {compact:.2f} samples/s, "
          f"{compact_cpu:.2f} samples per CPU-second, peak RSS {compact_mem:.0f} MiB")
    print(f"baseline: paper-size DeMoN (width {args.baseline_width}, {full_params:,} parameters): {full:.2f} samples/s, "
          f"{full_cpu:.2f} samples per CPU-second, peak RSS {full_mem:.0f} MiB")
    print(f"ratio compact / paper-size: {compact / full:.1f}x wall-clock, {compact_cpu / full_cpu:.1f}x CPU time")
    print(f"loader (1 process): {loader:.1f} samples/s; ratio loader / compact model: {loader / compact:.1f}x")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
