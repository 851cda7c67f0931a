"""Evidence of learning: train the compact DeMoN for a fixed CPU budget, then compare it on
a disjoint test set with SIFT + five-point RANSAC and two trivial baselines.

    .venv/bin/python bench/learn.py --minutes 20 [--out bench/results/learn] [--threads 2]

The budget is the training process's CPU time (``time.process_time``: all its threads,
loading included, since the loader runs in the process), not wall time, so a shared,
loaded machine changes how long the run takes but not what it computes. Validation and
evaluation time is not counted. Without shard options it writes synth pairs at 128x96
first (train seed 1000, validation 1001, test 1002: disjoint scenes).

The number of steps is fixed before training, from the CPU time of a few calibration
steps, so the recipe's schedule (ramps, learning-rate decay) fits the budget; training
stops at that step or when the budget is spent, whichever comes first.

Writes to OUT: ``curve.csv`` and ``curve.png`` (training and validation loss, validation
rotation and translation errors against CPU minutes), ``table.md`` (the test table) and
``eval.csv`` (per test pair); to WORK (default ``out/learn``, ignored by git) the synth
shards (``data/``) and the run's checkpoint and training log (``run/``).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

from demon_data.cli import OneLineErrorParser
from demon_data.commands.common import bounded, count
from demon_data.errors import InputError, exit_on_bad_input
from demon_model import checkpoint, data, evaluate, metrics, scoring, train
from demon_model.networks import count_parameters
from demon_model.stage_training import prepare
from demon_model.stages import inference, set_trainable
from demon_model.train_config import TrainConfig
from demon_model.trainer import Trainer

SYNTH = {"train": (3200, 1000), "val": (64, 1001), "test": (200, 1002)}
REAL_ROOTS = [Path(__file__).resolve().parents[1] / ".." / "shared" / "realdata" / name for name in ("tum", "tum-fast")]


def run_command(*arguments: str) -> None:
    """Run a ``demon-data`` command; its one-line error, if it fails, becomes this script's."""
    result = subprocess.run([sys.executable, "-m", "demon_data.cli", *arguments], stderr=subprocess.PIPE, text=True)
    if result.returncode:
        last = (result.stderr.strip().splitlines() or [f"exit status {result.returncode}"])[-1]
        raise InputError(f"demon-data {arguments[0]}: {last.removeprefix('demon-data: error: ')}")


def make_synth(out: Path, size: str) -> dict[str, str]:
    """Synth shards for each split (kept and reused when already complete)."""
    paths = {}
    for split, (n, seed) in SYNTH.items():
        path = out / split
        if not (path / "manifest.json").exists():
            run_command("synth", "--n", str(n), "--seed", str(seed), "--size", size, "--normals", "--out", str(path),
                        "--quiet")
        paths[split] = str(path)
    return paths


def make_real(out: Path, size: str) -> list[str]:
    """Real test shards: ``filter-rgbd --split test`` over every sequence of each of
    :data:`REAL_ROOTS` that exists (kept and reused when complete); none without them."""
    specs = []
    for root in REAL_ROOTS:
        if not root.is_dir():
            print(f"note: {root} not found: no real test pairs from it", file=sys.stderr)
            continue
        path = out / f"real-{root.name}"
        if not (path / "manifest.json").exists():
            out.mkdir(parents=True, exist_ok=True)
            split = out / f"real-{root.name}-sequences.txt"
            split.write_text("".join(f"{d.name}\n" for d in sorted(root.iterdir()) if d.is_dir()))
            run_command("filter-rgbd", "--root", str(root), "--split", "test", "--split-file", str(split), "--size", size,
                        "--out", str(path), "--quiet")
        manifest = json.loads((path / "manifest.json").read_text())
        if not sum(shard["samples"] for shard in manifest["shards"]):
            print(f"note: the filter keeps no test pairs in {root}: no real test pairs from it", file=sys.stderr)
            continue
        specs.append(str(path))
    return specs


def trainer_config(args, out: Path) -> TrainConfig:
    """The trainer's options: the default schedule for a budget of ``--minutes`` CPU minutes."""
    argv = ["--shards", args.train, "--out", str(out), "--fresh", "--stage", args.stage, "--recipe", args.recipe,
            "--minutes", str(args.minutes), "--clock", "cpu", "--width", str(args.width), "--size", args.size,
            "--workers", "0", "--threads", str(args.threads), "--device", "cpu", "--no-tensorboard",
            "--log-every", "10", "--checkpoint-every", "1000000", *args.train_option]
    if args.batch_size:
        argv += ["--batch-size", str(args.batch_size)]
    return train.parse_config(argv)


class Validation:
    """Losses and errors on the validation pairs at the trainer's current step, with the
    parts of the network trained so far."""

    def __init__(self, spec: str, size, limit: int):
        self.spec, self.size, self.limit = spec, size, limit
        self.batches = []
        stream = data.TrainStream(data.shard_sets([[spec]]), 8, size, augmentation=False, shuffle_buffer=1)
        seen = 0
        for batch in stream:
            batch.pop("stream")
            self.batches.append(batch)
            seen += len(batch["key"])
            if seen >= limit:
                break
        angles = [metrics.rotation_error_deg(np.eye(3), R.numpy()) for b in self.batches for R in b["R"].double()]
        self.no_rotation_deg = float(np.mean(angles))

    @torch.no_grad()
    def __call__(self, trainer) -> dict[str, float]:
        model = trainer.model
        model.eval()
        _, local, _ = trainer.plan.stage_at(max(trainer.step - 1, 0))
        ramp = trainer.schedule.ramp(local)
        losses = []
        for batch in self.batches:
            x, gt = prepare(batch, trainer.device)
            losses.append(float(sum(trainer.training.stage_step(x, gt, ramp).values())))
        rows = evaluate.evaluate_network(model, self.spec, self.size, trainer.device, limit=self.limit,
                                         **inference(trainer.trained))
        set_trainable(model, trainer.stage)
        s = evaluate.summarize(rows)
        return {"val_loss": float(np.mean(losses)), "val_rot_deg": s["rot_deg"], "val_tran_deg": s["tran_deg"],
                "val_l1_inv": s["l1_inv"], "val_sc_inv": s["sc_inv"], "val_epe": s["epe"],
                "val_no_rotation_deg": self.no_rotation_deg}


class Curve:
    """The trainer's hook: a validation point at every tenth of the budget, at each stage's
    end and at the end (off the budget's clock), and the training loss since the last one."""

    def __init__(self, args, out: Path):
        self.out, self.budget = out, args.minutes * 60
        self.validation = Validation(args.val, data.network_size(args.size), args.val_pairs)
        self.marks = [self.budget * (i + 1) / args.evals for i in range(args.evals)]
        self.rows, self.window, self.wall = [], [], time.time()

    def start(self, trainer) -> None:
        self.rows.append({"cpu_min": trainer.used / 60, "step": 0, "stage": trainer.stage, "train_loss": math.nan,
                          **self.validation(trainer)})

    def __call__(self, trainer) -> None:
        self.window.append(float(trainer.last_losses["loss"].detach()))
        done = trainer.step >= trainer.end() or trainer.spent()
        boundary = trainer.plan.stage_at(trainer.step)[0] != trainer.stage
        if not (done or boundary or (self.marks and trainer.used >= self.marks[0])):
            return
        while self.marks and trainer.used >= self.marks[0]:
            self.marks.pop(0)
        row = {"cpu_min": trainer.used / 60, "step": trainer.step, "stage": trainer.stage,
               "train_loss": float(np.mean(self.window)), **self.validation(trainer)}
        self.rows.append(row)
        self.window = []
        write_curve(self.out / "curve.csv", self.rows)
        print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in row.items()}),
              f"wall {time.time() - self.wall:.0f}s", file=sys.stderr, flush=True)


def train_for_budget(args, out: Path, work: Path) -> tuple[list[dict], object]:
    """Train the default schedule for the budget, a validation curve alongside."""
    curve = Curve(args, out)
    trainer = Trainer(trainer_config(args, work / "run"), hook=curve)
    curve.start(trainer)
    trainer.run()
    return curve.rows, trainer


def write_curve(path: Path, curve: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, list(curve[-1]))
        writer.writeheader()
        writer.writerows(curve)


def read_curve(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return [{k: v if k == "stage" else float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def trivial_rows(spec: str, size, limit: int) -> list[dict]:
    """Identity rotation with the test set's mean translation direction, and a constant
    depth at each ground truth's median (an oracle scale), scored like the network."""
    items = []
    for sample in scoring.iter_samples(spec, limit):
        gt = scoring.ground_truth(data.to_size(sample, size))
        if gt["motion_known"]:
            items.append((sample, gt))
    mean_t = np.mean([gt["t"] for _, gt in items], axis=0)
    rows = []
    for sample, gt in items:
        finite = gt["depth"][np.isfinite(gt["depth"]) & (gt["depth"] > 0)]
        depth = np.full_like(gt["depth"], np.median(finite))
        flow = np.zeros_like(gt["flow"])
        rows.append({"key": sample.key, "source": sample.source, "method": "constant",
                     **evaluate.score(depth, np.eye(3), mean_t, flow, gt)})
    return rows


def stage_spans(curve: list[dict]) -> list[tuple[str, float, float]]:
    """(stage, first, last CPU minute) of each stage's points on the curve, in order."""
    spans = []
    for row in curve:
        if spans and spans[-1][0] == row["stage"]:
            spans[-1] = (row["stage"], spans[-1][1], row["cpu_min"])
        else:
            spans.append((row["stage"], spans[-1][2] if spans else row["cpu_min"], row["cpu_min"]))
    return spans


def plot(curve: list[dict], path: Path, title: str) -> None:
    """Left: each stage's training and validation loss (each stage's own terms, so one
    colour per stage); right: validation rotation and translation errors."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for k, (stage, first, last) in enumerate(stage_spans(curve)):
        rows = [r for r in curve if r["stage"] == stage and first <= r["cpu_min"] <= last]
        x = [r["cpu_min"] for r in rows]
        a.plot(x, [r["train_loss"] for r in rows], "o-", color=f"C{k}", label=f"{stage}: training (mean since last point)")
        a.plot(x, [r["val_loss"] for r in rows], "s--", color=f"C{k}", label=f"{stage}: validation")
        if k:
            for axis in (a, b):
                axis.axvline(first, color="grey", lw=0.8)
            b.text(first, 0.98, f" {stage}", transform=b.get_xaxis_transform(), va="top", fontsize=8)
    a.set_yscale("log")
    a.set_xlabel("CPU minutes")
    a.set_ylabel("the stage's total loss")
    a.legend(fontsize=7)
    x = [r["cpu_min"] for r in curve]
    b.plot(x, [r["val_rot_deg"] for r in curve], "o-", color="C2", label="rotation error")
    b.axhline(curve[-1]["val_no_rotation_deg"], color="C2", ls=":", label="no rotation")
    b.set_xlabel("CPU minutes")
    b.set_ylabel("validation rotation error (deg)")
    b2 = b.twinx()
    b2.plot(x, [r["val_tran_deg"] for r in curve], "s-", color="C3", label="translation error")
    b2.axhline(90, color="C3", ls=":", label="random direction")
    b2.set_ylabel("validation translation error (deg)")
    b.legend(loc="lower left")
    b2.legend(loc="lower right")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


TABLE_COLUMNS = (("l1_inv", "L1-inv"), ("sc_inv", "sc-inv"), ("l1_rel", "L1-rel"), ("rot_deg", "rot (deg)"),
                 ("tran_deg", "tran (deg)"), ("epe", "EPE"))


def table(summaries: dict[str, dict]) -> str:
    lines = ["| method | " + " | ".join(h for _, h in TABLE_COLUMNS) + " | pairs |",
             "|---|" + "---:|" * (len(TABLE_COLUMNS) + 1)]
    for method, s in summaries.items():
        cells = " | ".join("-" if math.isnan(s[c]) else f"{s[c]:.3f}" for c, _ in TABLE_COLUMNS)
        lines.append(f"| {method} | {cells} | {int(s['pairs'])} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    p = OneLineErrorParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=bounded(float, above=0), default=20.0, help="training budget in CPU minutes (default 20)")
    p.add_argument("--out", default="bench/results/learn", help="output directory")
    p.add_argument("--work", default="out/learn", help="synth shards and the run's checkpoint (default out/learn)")
    p.add_argument("--train", help="training shards (default: synth pairs written to WORK/data)")
    p.add_argument("--val", help="validation shards for the curve")
    p.add_argument("--test", help="test shards (disjoint from training)")
    p.add_argument("--real", action="append", metavar="SPEC",
                   help="real test shards, repeatable (default: filter-rgbd --split test on each of "
                   f"{', '.join(str(r) for r in REAL_ROOTS)} that exists)")
    p.add_argument("--size", default="128x96")
    p.add_argument("--width", type=bounded(float, above=0), default=0.25)
    p.add_argument("--batch-size", type=count, help="default: the recipe's")
    p.add_argument("--stage", default="all", help="trainer stage (default all: the recipe's stages in order)")
    p.add_argument("--recipe", default="auto", help="trainer recipe (default auto: chosen from the budget)")
    p.add_argument("--threads", type=count, default=1, help="torch threads (CPU time adds up over threads)")
    p.add_argument("--evals", type=count, default=10, help="validation points on the curve")
    p.add_argument("--val-pairs", type=count, default=64)
    p.add_argument("--test-pairs", type=count, default=200)
    p.add_argument("--evaluate-only", action="store_true",
                   help="skip training: evaluate WORK/run/last.pt and plot OUT/curve.csv of an earlier run")
    p.add_argument("--train-option", action="append", default=[], metavar="ARG",
                   help="extra argument for the trainer, e.g. --train-option=--lr=1e-4; repeatable")
    args = p.parse_args()
    data.network_size(args.size)
    torch.set_num_threads(args.threads)
    out, work = Path(args.out), Path(args.work)
    out.mkdir(parents=True, exist_ok=True)
    work.mkdir(parents=True, exist_ok=True)
    if not (args.train and args.val and args.test):
        synth = make_synth(work / "data", args.size)
        args.train, args.val, args.test = args.train or synth["train"], args.val or synth["val"], args.test or synth["test"]
    if args.real is None:
        args.real = make_real(work / "data", args.size)
    if args.evaluate_only:
        curve = read_curve(out / "curve.csv")
        model, config = checkpoint.load_model(work / "run" / "last.pt")
    else:
        curve, trainer = train_for_budget(args, out, work)
        model, config = trainer.model, trainer.run_config()
    report(args, out, curve, model.eval(), config)


def report(args, out: Path, curve: list[dict], model, config: dict) -> None:
    """The test tables (synthetic, then each real set) beside the baselines, and the curve's plot."""
    size = data.network_size(args.size)
    use = inference(config["trained"])
    rows, texts = [], []
    for spec in [args.test, *args.real]:
        found = evaluate.evaluate_network(model, spec, size, torch.device("cpu"), limit=args.test_pairs,
                                          with_baseline=True, progress=True, **use)
        found += trivial_rows(spec, size, args.test_pairs)
        for r in found:
            r["dataset"] = spec
        summaries = {m: evaluate.summarize([r for r in found if r["method"] == m])
                     for m in ("DeMoN", "SIFT+5pt", "constant")}
        texts.append(f"{spec}\n\n" + table(summaries))
        rows += found
    evaluate.write_csv(out / "eval.csv", rows)
    last = curve[-1]
    plan = ", ".join(f"{name} {n:,}" for name, n in config["plan"])
    note = (f"DeMoN width {args.width} ({count_parameters(model):,} parameters), recipe {config['recipe']['name']} "
            f"({plan} steps planned; {config['why']}), {int(last['step']):,} steps of batch "
            f"{config['recipe']['batch_size']} at {args.size} in {last['cpu_min']:.1f} CPU minutes "
            f"({args.threads} thread(s)); evaluated with {use['iterations']} iterations"
            f"{'' if use['refine'] else ', the last encoder-decoder depth upsampled (refinement net untrained)'}; "
            f"at most {args.test_pairs} test pairs per set. 'constant': identity rotation, the set's mean translation "
            "direction, depth at each ground truth's median, zero flow. " + evaluate.pixels_note("two-view", False))
    text = "\n".join(texts) + "\n" + note + "\n"
    (out / "table.md").write_text(text)
    plot(curve, out / "curve.png", f"compact DeMoN, {args.size}, {last['cpu_min']:.0f} CPU minutes")
    print(text)


if __name__ == "__main__":
    with exit_on_bad_input(Path(__file__).name):
        main()
