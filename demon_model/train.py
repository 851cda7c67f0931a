"""Train DeMoN on demon-data shards.

    python -m demon_model.train --shards D --minutes 20 --out R       # what 20 CPU minutes can learn
    python -m demon_model.train --shards D --recipe released-v2 --steps 4250 --out R   # 1:1000
    python -m demon_model.train --shards D --recipe paper --stage flow1 --out R
    python -m demon_model.train --shards sun3d/ 2 --shards scenes11/ 1 --val-shards test/ --out R
    torchrun --nproc_per_node 4 -m demon_model.train --shards D --out R --amp bf16 --compile

A recipe fixes per stage the iterations, learning-rate schedule, loss weights and the ramps
that ease the gradient losses in; every value can be overridden. ``--recipe auto`` (the
default) picks it from the budget: the bootstrap curriculum (flow1, then dm1) below 200,000
steps, the released one (six stages) from there; ``--minutes`` sets the budget in CPU
minutes of this process (``--clock wall``: wall minutes), the steps then come from the
measured cost of a few steps of each stage. ``--stage all`` (the default) runs the recipe's
stages in order; ``--steps`` scales the recipe proportionally, ramps and decay included.
The plan is printed before training. A run directory holds ``last.pt`` (resumed
automatically, also across stage boundaries), ``run.json`` (the options, the recipe and the
plan), ``train.csv`` / ``val.csv`` (plain CSV, one header row) and TensorBoard logs in ``tb/``.
"""

from __future__ import annotations

import argparse
import sys

from demon_data.errors import InputError
from demon_data.pairs.presets import PRESETS
from demon_data.view_limits import ViewLimits
from demon_model import budget, data, distributed, recipes
from demon_model.losses import LossWeights
from demon_model.stages import STAGES
from demon_model.train_config import TrainConfig
from demon_model.trainer import Trainer


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m demon_model.train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--shards", nargs="+", action="append", required=True, metavar="SPEC [WEIGHT]",
                   help="a shard directory, brace pattern or glob, optionally with a mixture weight; repeatable")
    p.add_argument("--val-shards", action="append", default=[], metavar="SPEC",
                   help="shards for periodic validation, e.g. synthetic and real test pairs; repeatable")
    p.add_argument("--out", required=True, help="run directory")
    p.add_argument("--recipe", choices=("auto", *sorted(recipes.RECIPES)), default="auto",
                   help="training recipe; 'auto' (default): 'bootstrap' (the bootstrap net: flow1, then dm1) for "
                   f"budgets under {budget.RELEASED_FROM_STEPS:,} steps, else 'released-v2' (the released code's "
                   "six stages); 'paper': the paper's text")
    p.add_argument("--stage", choices=("all", *STAGES), default="all",
                   help="'all' (default): the recipe's stages in order; or one stage; 'joint' trains every "
                   "encoder-decoder at once")
    p.add_argument("--steps", type=int, help="total iterations; scales the recipe's schedule proportionally "
                   "(default: from --minutes, else the recipe's, 4.25M for released-v2 --stage all)")
    p.add_argument("--minutes", type=float, help="budget: stop after this many minutes of --clock (validation and "
                   "checkpoints not counted); without --steps, the steps that fit it, from the measured cost of a few "
                   "steps per stage")
    p.add_argument("--clock", choices=sorted(budget.CLOCKS), default="cpu",
                   help="what --minutes counts: 'cpu' (default) this process's CPU time, every thread (loader "
                   "processes of --workers > 0 not included), so other jobs on the machine change how long the run "
                   "takes, not what it learns; 'wall': wall-clock time")
    p.add_argument("--until", type=int, metavar="STEP",
                   help="stop (with a checkpoint) after this step; the schedule still spans --steps, so a rerun "
                   "resumes the same run")
    p.add_argument("--batch-size", type=int, help="per process (default: the recipe's, 32; the iterative stage "
                   "takes a quarter fresh and fills up with fed-back predictions)")
    p.add_argument("--width", type=float, default=0.25, help="channel width multiplier; 1.0 is the paper's size")
    p.add_argument("--size", default="256x192", help="input WxH, multiples of 32 (default 256x192)")
    p.add_argument("--init", help="start from the weights of this checkpoint (e.g. the previous stage)")
    p.add_argument("--fresh", action="store_true", help="ignore an existing OUT/last.pt instead of resuming")
    p.add_argument("--lr", type=float, help="base learning rate of every stage (default: the recipe's per stage)")
    p.add_argument("--lr-final", type=float, help="released-v2: rate at the end of a stage (default 1e-6)")
    p.add_argument("--lr-drops", help="paper: comma-separated fractions of a stage where the rate drops by 20%% "
                   "(default 0.4,0.55,0.7,0.85)")
    p.add_argument("--weight-decay", type=float, help="L2 weight decay (default 4e-4)")
    p.add_argument("--adam-eps", type=float, help="Adam epsilon (released-v2 1e-6, paper 1e-8)")
    p.add_argument("--grad-clip", type=float, help="clip gradient elements to +-this; 0 turns it off "
                   "(released-v2 100, paper off)")
    p.add_argument("--weight", action="append", default=[], metavar="NAME=VALUE",
                   help=f"override one loss weight; repeatable; names: {', '.join(LossWeights().as_dict())}")
    p.add_argument("--conf-diff-scale", type=float,
                   help="s in the confidence target exp(-s |w - w_gt|) (released-v2 10, paper 1)")
    p.add_argument("--ramp", type=float, help="fraction of a stage over which gradient losses ease in "
                   "(released-v2 1/3; paper: the flow gradient loss starts at 0.04)")
    p.add_argument("--workers", type=int, default=2, help="loader processes per training process")
    p.add_argument("--shuffle-buffer", type=int, default=64)
    p.add_argument("--no-augment", action="store_true", help="no 180-degree rotation / mirroring")
    p.add_argument("--view-preset", choices=sorted(PRESETS),
                   help="scene shards: pairs drawn must satisfy this filter preset's baseline, rotation, visibility "
                   "and pose-correction limits on the stored measurements (default: only the writer's verdict)")
    p.add_argument("--view-limit", action="append", default=[], metavar="NAME=VALUE",
                   help="scene shards: one more limit on the pairs drawn, e.g. min_covisibility=0.3 (a number or "
                   "'off'; verdict=off also admits pairs the writer rejected); repeatable")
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


def parse_config(argv: list[str] | None = None) -> TrainConfig:
    """The trainer's configuration from ``argv`` (default: the command line); a bad ``--size``
    is an error before any process starts."""
    args = build_parser().parse_args(argv)
    data.network_size(args.size)
    ViewLimits.parse(args.view_preset, args.view_limit)
    return TrainConfig(**{**vars(args), "shards": tuple(tuple(spec) for spec in args.shards),
                          "val_shards": tuple(args.val_shards), "weight": tuple(args.weight),
                          "view_limit": tuple(args.view_limit)})


def main(argv: list[str] | None = None) -> None:
    try:
        trainer = Trainer(parse_config(argv))
        try:
            trainer.run()
        except BaseException:
            trainer.processes.close()
            raise
        trainer.processes.close(finished=True)
    except InputError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)
    except distributed.StoppedElsewhere:
        sys.exit(2)


if __name__ == "__main__":
    main()
