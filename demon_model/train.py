"""Train DeMoN on demon-data shards.

    python -m demon_model.train --shards D --steps 50 --out R
    python -m demon_model.train --shards sun3d/ 2 --shards scenes11/ 1 --val-shards test/ --out R
    torchrun --nproc_per_node 4 -m demon_model.train --shards D --out R --amp bf16 --compile

A run directory holds ``last.pt`` (resumed automatically), ``train.csv`` / ``val.csv`` and
TensorBoard logs in ``tb/``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from contextlib import nullcontext
from pathlib import Path

import torch
import torch.distributed as dist
from tqdm import tqdm

from demon_data.errors import InputError
from demon_model import checkpoint, data
from demon_model.networks import DeMoN, Inputs, count_parameters
from demon_model.runlog import RunLog
from demon_model.stages import STAGES, TRAINED, StageStep, set_trainable
from demon_model.targets import make_targets

PAPER_FLOW_GRADIENT_START = 10_000


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m demon_model.train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--shards", nargs="+", action="append", required=True, metavar="SPEC [WEIGHT]",
                   help="a shard directory, brace pattern or glob, optionally with a mixture weight; repeatable")
    p.add_argument("--val-shards", help="shards for periodic validation")
    p.add_argument("--out", required=True, help="run directory")
    p.add_argument("--steps", type=int, default=1000, help="training iterations (default 1000)")
    p.add_argument("--batch-size", type=int, default=8, help="per process (default 8; the paper used 32)")
    p.add_argument("--width", type=float, default=0.25, help="channel width multiplier; 1.0 is the paper's size")
    p.add_argument("--size", default="256x192", help="input WxH, multiples of 32 (default 256x192)")
    p.add_argument("--stage", choices=STAGES, default="joint", help="training stage of the paper's schedule")
    p.add_argument("--init", help="start from the weights of this checkpoint (e.g. the previous stage)")
    p.add_argument("--fresh", action="store_true", help="ignore an existing OUT/last.pt instead of resuming")
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--lr-steps", help="comma-separated steps where the learning rate drops by 20%% "
                   "(default: at 40, 55, 70 and 85%% of --steps)")
    p.add_argument("--weight-decay", type=float, default=4e-4)
    p.add_argument("--flow-gradient-start", type=int, default=PAPER_FLOW_GRADIENT_START,
                   help="step from which the flow gradient loss applies (paper: 10k)")
    p.add_argument("--workers", type=int, default=2, help="loader processes per training process")
    p.add_argument("--shuffle-buffer", type=int, default=64)
    p.add_argument("--no-augment", action="store_true", help="no 180-degree rotation / mirroring")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--log-every", type=int, default=10, help="log the mean losses of every N steps")
    p.add_argument("--checkpoint-every", type=int, default=500)
    p.add_argument("--val-every", type=int, default=0, help="validate every N steps (0: only at the end)")
    p.add_argument("--val-samples", type=int, default=64)
    p.add_argument("--device", default="auto", help="auto, cpu, cuda or cuda:N")
    p.add_argument("--amp", choices=("off", "bf16", "fp16"), default="off", help="mixed precision (GPU)")
    p.add_argument("--compile", action="store_true", help="torch.compile the trained networks")
    p.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    p.add_argument("--no-tensorboard", action="store_true")
    return p


def init_distributed(device_arg: str) -> tuple[int, int, torch.device]:
    """Rank, world size and device; a process group when started by torchrun."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    if device_arg == "auto":
        device_arg = "cuda" if torch.cuda.is_available() else "cpu"
    device = torch.device(device_arg)
    if device.type == "cuda" and world > 1:
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        torch.cuda.set_device(device)
    if world > 1:
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return rank, world, device


def lr_milestones(args) -> list[int]:
    if args.lr_steps:
        return [int(s) for s in args.lr_steps.split(",") if s]
    return [int(args.steps * f) for f in (0.4, 0.55, 0.7, 0.85)]


def to_device(batch: dict, device: torch.device) -> dict:
    return {k: (v.to(device, non_blocking=True) if torch.is_tensor(v) else v) for k, v in batch.items()}


def prepare(batch: dict, device: torch.device) -> tuple[Inputs, dict]:
    batch = to_device(batch, device)
    gt = make_targets(batch)
    return Inputs(batch["image1"], batch["image2"], gt["K_normalized"]), gt


def gather(obj, world: int) -> list:
    if world == 1:
        return [obj]
    out = [None] * world
    dist.all_gather_object(out, obj)
    return out


def mean_over_ranks(values: dict[str, torch.Tensor], world: int) -> dict[str, float]:
    names = sorted(values)
    stacked = torch.stack([values[n].detach().float() for n in names])
    if world > 1:
        dist.all_reduce(stacked)
        stacked /= world
    return dict(zip(names, stacked.tolist()))


class Trainer:
    def __init__(self, args):
        self.args = args
        self.rank, self.world, self.device = init_distributed(args.device)
        if args.threads:
            torch.set_num_threads(args.threads)
        self.out = Path(args.out)
        self.out.mkdir(parents=True, exist_ok=True)
        torch.manual_seed(args.seed)
        self.model = DeMoN(args.width)
        if args.init:
            self.model.load_state_dict(checkpoint.load(args.init)["model"])
        set_trainable(self.model, args.stage)
        self.model.to(self.device)
        self.step_module = StageStep(self.model, args.stage)
        if args.compile:
            for name in TRAINED[args.stage]:
                self.model.parts()[name].compile()
        self.params = [p for p in self.model.parameters() if p.requires_grad]
        self.optimizer = torch.optim.Adam(self.params, lr=args.lr, betas=(0.9, 0.999), weight_decay=args.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.MultiStepLR(self.optimizer, lr_milestones(args), gamma=0.8)
        self.scaler = torch.amp.GradScaler(self.device.type, enabled=args.amp == "fp16")
        self.step, self.positions = 0, {}
        self._resume()
        self.forward = self.step_module
        if self.world > 1:
            from torch.nn.parallel import DistributedDataParallel

            ids = [self.device.index] if self.device.type == "cuda" else None
            self.forward = DistributedDataParallel(self.step_module, device_ids=ids)
        self.log = RunLog(self.out, tensorboard=not args.no_tensorboard) if self.rank == 0 else None

    def config(self) -> dict:
        return {**vars(self.args), "world_size": self.world}

    def _resume(self) -> None:
        path = self.out / "last.pt"
        if self.args.fresh or not path.exists():
            return
        state = checkpoint.load(path)
        if state["config"]["stage"] != self.args.stage or state["config"]["width"] != self.args.width:
            sys.exit(f"error: {path} is a {state['config']['stage']} run at width {state['config']['width']}; "
                     "use another --out, --fresh, or --init to start a new stage from it")
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.scheduler.load_state_dict(state["scheduler"])
        self.scaler.load_state_dict(state["scaler"])
        self.step = state["step"]
        ranks = state["ranks"]
        mine = ranks[self.rank] if len(ranks) == self.world else None
        if mine is not None:  # same world size: every rank continues exactly where it stopped
            checkpoint.set_rng_state(mine["rng"])
            self.positions = mine["positions"]
            self.step_module.feedback.load_state_dict(_move(mine["feedback"], self.device))
        else:
            print(f"note: {path} was written by {len(ranks)} processes; data streams restart", file=sys.stderr)

    def save(self) -> None:
        mine = {"rng": checkpoint.rng_state(), "positions": dict(self.positions),
                "feedback": _move(self.step_module.feedback.state_dict(), torch.device("cpu"))}
        ranks = gather(mine, self.world)
        if self.rank == 0:
            checkpoint.save(self.out / "last.pt", {
                "model": self.model.state_dict(), "optimizer": self.optimizer.state_dict(),
                "scheduler": self.scheduler.state_dict(), "scaler": self.scaler.state_dict(),
                "step": self.step, "ranks": ranks, "config": self.config(),
            })

    def autocast(self):
        if self.args.amp == "off":
            return nullcontext()
        dtype = torch.bfloat16 if self.args.amp == "bf16" else torch.float16
        return torch.autocast(self.device.type, dtype=dtype)

    def train_step(self, batch: dict) -> dict[str, torch.Tensor]:
        x, gt = prepare(batch, self.device)
        with self.autocast():
            losses = self.forward(x, gt, self.step >= self.args.flow_gradient_start)
        total = sum(losses.values())
        self.optimizer.zero_grad(set_to_none=True)
        self.scaler.scale(total).backward()
        self.scaler.step(self.optimizer)
        self.scaler.update()
        self.scheduler.step()
        return {"loss": total, **losses}

    def run(self) -> None:
        args = self.args
        stream = data.TrainStream(data.shard_sets(args.shards), args.batch_size, data.parse_size(args.size),
                                  seed=args.seed, rank=self.rank, shuffle_buffer=args.shuffle_buffer,
                                  augmentation=not args.no_augment, positions=self.positions)
        loader = data.train_loader(stream, args.workers)
        if self.rank == 0:
            print(f"DeMoN width {args.width}: {count_parameters(self.model):,} parameters; stage {args.stage}; "
                  f"{self.world} process(es) x batch {args.batch_size} on {self.device}", file=sys.stderr)
        bar = tqdm(total=args.steps, initial=self.step, unit="step", disable=self.rank != 0, dynamic_ncols=True)
        window_start, window_steps, sums = time.perf_counter(), 0, {}
        for batch in loader if self.step < args.steps else ():
            sid, consumed = batch.pop("stream")
            self.positions[sid] = consumed
            losses = self.train_step(batch)
            sums = {k: sums.get(k, 0.0) + v.detach() for k, v in losses.items()}
            self.step += 1
            window_steps += 1
            bar.update(1)
            last = self.step >= args.steps
            if self.step % args.log_every == 0 or last:
                values = mean_over_ranks({k: v / window_steps for k, v in sums.items()}, self.world)
                elapsed = time.perf_counter() - window_start
                rate = window_steps * args.batch_size * self.world / max(elapsed, 1e-9)
                window_start, window_steps, sums = time.perf_counter(), 0, {}
                if self.rank == 0:
                    self.log.write("train", self.step, {**values, "lr": self.scheduler.get_last_lr()[0],
                                                        "samples_per_s": rate})
                    bar.set_postfix(loss=f"{values['loss']:.1f}", samples_s=f"{rate:.1f}")
            if self.step % args.checkpoint_every == 0 or last:
                self.save()
            if args.val_shards and ((args.val_every and self.step % args.val_every == 0) or last):
                self.validate()
            if last:
                break
        bar.close()
        if self.log is not None:
            self.log.close()
            print(f"done: {self.step} steps; checkpoint {self.out / 'last.pt'}; log {self.out / 'train.csv'}",
                  file=sys.stderr)

    def validate(self) -> None:
        if self.rank != 0:
            return
        from demon_model import evaluate

        self.model.eval()
        rows = evaluate.evaluate_network(self.model, self.args.val_shards, data.parse_size(self.args.size),
                                         self.device, limit=self.args.val_samples)
        summary = evaluate.summarize(rows)
        set_trainable(self.model, self.args.stage)
        self.log.write("val", self.step, summary)


def _move(tree, device):
    """Tensors (also inside Inputs, dicts, lists and tuples) moved to ``device``."""
    if isinstance(tree, dict):
        return {k: _move(v, device) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return type(tree)(_move(v, device) for v in tree)
    if isinstance(tree, Inputs):
        return Inputs(*(t.to(device) for t in (tree.image1, tree.image2, tree.K)))
    return tree.to(device) if torch.is_tensor(tree) else tree


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    try:
        data.parse_size(args.size)
        trainer = Trainer(args)
        try:
            trainer.run()
        finally:
            if trainer.world > 1:
                dist.destroy_process_group()
    except InputError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
