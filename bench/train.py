"""Training throughput on this machine's CPU: the compact DeMoN against the paper-size one,
and the shard loader against what the compact model consumes.

    .venv/bin/python bench/train.py [--shards D] [--size 256x192] [--batch 8] [--steps 3]

Without --shards it writes 16 synth pairs to a temporary directory first. Each model runs
in its own process so that its peak memory (max RSS) is its own. On a shared machine the
wall-clock rate depends on the other load; samples per CPU-second (all threads) less so.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from demon_data.cli import OneLineErrorParser
from demon_data.commands.common import bounded, count
from demon_data.errors import InputError, exit_on_bad_input


def loader_rate(shards: str, size, batch: int, batches: int) -> float:
    from demon_model import data

    stream = data.TrainStream(data.shard_sets([[shards]]), batch, size, shuffle_buffer=16)
    it = iter(stream)
    next(it)
    start = time.perf_counter()
    for _ in range(batches):
        next(it)
    return batches * batch / (time.perf_counter() - start)


def _train_rate(shards, size, batch, steps, width) -> dict:
    import torch

    from demon_model import data
    from demon_model.networks import DeMoN, count_parameters
    from demon_model.stage_training import prepare
    from demon_model.stages import StageStep, set_trainable

    torch.manual_seed(0)
    model = DeMoN(width)
    set_trainable(model, "joint")
    step_module = StageStep(model, "joint")
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-4)
    batch_data = next(iter(data.TrainStream(data.shard_sets([[shards]]), batch, size)))
    batch_data.pop("stream")
    x, gt = prepare(batch_data, torch.device("cpu"))

    def one():
        loss = sum(step_module(x, gt).values())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    one()
    start, cpu_start = time.perf_counter(), time.process_time()
    for _ in range(steps):
        one()
    return {"rate": steps * batch / (time.perf_counter() - start),
            "cpu_rate": steps * batch / (time.process_time() - cpu_start),
            "rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "params": count_parameters(model)}


def train_rate(shards, size, batch, steps, width) -> tuple:
    """(samples/s, samples per CPU-second, peak RSS MiB, parameters) from a fresh process."""
    cmd = [sys.executable, __file__, "--child", json.dumps([shards, list(size), batch, steps, width])]
    out = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.splitlines()[-1])
    return out["rate"], out["cpu_rate"], out["rss_mib"], out["params"]


def torch_threads() -> int:
    import torch

    return torch.get_num_threads()


def run(shards, size_text: str, batch: int, steps: int, width: float, baseline_width: float, n_synth: int) -> dict:
    """All figures; writes ``n_synth`` synth pairs first when ``shards`` is None."""
    from demon_model.data import network_size

    size = network_size(size_text)
    with tempfile.TemporaryDirectory() as tmp:
        if shards is None:
            shards = str(Path(tmp) / "synth")
            result = subprocess.run([sys.executable, "-m", "demon_data.cli", "synth", "--n", str(n_synth), "--size",
                                     size_text, "--out", shards, "--quiet"], capture_output=True, text=True)
            if result.returncode:  # the synth command's own one line, e.g. a size that is not 4:3
                last = (result.stderr.strip().splitlines() or ["failed"])[-1]
                raise InputError(f"demon-data synth: {last.removeprefix('demon-data: error: ')}")
        loader = loader_rate(shards, size, batch, 4)
        compact = train_rate(shards, size, batch, steps, width)
        full = train_rate(shards, size, batch, steps, baseline_width)
    return {"loader": loader, "compact": compact, "full": full}


def measure(quick: bool = True) -> list[dict]:
    """Rows for bench/run.py: ours vs a baseline measured in the same call."""
    size, batch, steps = ("128x96", 4, 2) if quick else ("256x192", 8, 3)
    r = run(None, size, batch, steps, 0.25, 1.0, 8 if quick else 16)
    (compact, _, compact_mem, _), (full, _, full_mem, _) = r["compact"], r["full"]
    return [
        {"stage": f"training {size} batch {batch}, compact DeMoN samples/s (vs paper-size DeMoN)",
         "ours": compact, "baseline": full},
        {"stage": f"training {size}, compact DeMoN peak RSS MiB (vs paper-size DeMoN)",
         "ours": compact_mem, "baseline": full_mem, "higher_is_better": False},
        {"stage": f"shard loader {size} samples/s, 1 process (vs what the compact model consumes)",
         "ours": r["loader"], "baseline": compact},
    ]


def main() -> None:
    p = OneLineErrorParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--shards")
    p.add_argument("--size", default="256x192")
    p.add_argument("--batch", type=count, default=8)
    p.add_argument("--steps", type=count, default=3)
    p.add_argument("--width", type=bounded(float, above=0), default=0.25)
    p.add_argument("--baseline-width", type=bounded(float, above=0), default=1.0)
    p.add_argument("--child", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        shards, size, batch, steps, width = json.loads(args.child)
        print(json.dumps(_train_rate(shards, tuple(size), batch, steps, width)))
        return
    r = run(args.shards, args.size, args.batch, args.steps, args.width, args.baseline_width, 16)
    compact, compact_cpu, compact_mem, compact_params = r["compact"]
    full, full_cpu, full_mem, full_params = r["full"]
    print(f"input {args.size}, batch {args.batch}, joint stage, CPU ({torch_threads()} torch threads)")
    print(f"compact DeMoN (width {args.width}, {compact_params:,} parameters): {compact:.2f} samples/s, "
          f"{compact_cpu:.2f} samples per CPU-second, peak RSS {compact_mem:.0f} MiB")
    print(f"baseline: paper-size DeMoN (width {args.baseline_width}, {full_params:,} parameters): {full:.2f} samples/s, "
          f"{full_cpu:.2f} samples per CPU-second, peak RSS {full_mem:.0f} MiB")
    print(f"ratio compact / paper-size: {compact / full:.1f}x wall-clock, {compact_cpu / full_cpu:.1f}x CPU time")
    print(f"loader (1 process): {r['loader']:.1f} samples/s; ratio loader / compact model: {r['loader'] / compact:.1f}x")


if __name__ == "__main__":
    with exit_on_bad_input(Path(__file__).name):
        main()
