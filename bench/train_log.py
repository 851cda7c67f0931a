"""Plot a training run's ``train.csv`` stage by stage: one panel per stage with its total
loss and its terms against the step (each stage optimises its own terms, so their scales
differ; a stage change is a new panel, not a jump).

    .venv/bin/python bench/train_log.py RUN/train.csv [--out RUN/train.png]

Reads the log with the csv module alone; prints each stage's first and last logged total.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

from demon_data.cli import OneLineErrorParser
from demon_data.errors import InputError, exit_on_bad_input

NOT_LOSSES = ("step", "stage", "minutes", "lr", "samples_per_s")


def stages(rows: list[dict]) -> list[tuple[str, list[dict]]]:
    """Consecutive rows grouped by their stage, in training order."""
    groups = []
    for row in rows:
        if not groups or groups[-1][0] != row["stage"]:
            groups.append((row["stage"], []))
        groups[-1][1].append(row)
    return groups


def main() -> None:
    p = OneLineErrorParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", type=Path, help="a run's train.csv")
    p.add_argument("--out", type=Path, help="image to write (default: train.png beside the log)")
    args = p.parse_args()
    with open(args.log, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows or "stage" not in rows[0]:
        raise InputError(f"{args.log}: not a training log with a stage column")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = stages(rows)
    fig, axes = plt.subplots(1, len(groups), figsize=(4.5 * len(groups), 3.6), squeeze=False)
    for axis, (stage, group) in zip(axes[0], groups):
        steps = [int(r["step"]) for r in group]
        names = [k for k in group[0] if k not in NOT_LOSSES and group[0][k] != ""]  # the stage's own columns
        for name in names:
            values = [float(r[name]) for r in group]
            if any(values):
                axis.plot(steps, values, lw=2.2 if name == f"{stage}/loss" else 0.9, label=name)
        axis.set_yscale("log")
        axis.set_title(stage)
        axis.set_xlabel("step")
        axis.legend(fontsize=6)
        total = f"{stage}/loss"
        print(f"{stage}: steps {steps[0]}-{steps[-1]}, {total} {float(group[0][total]):.1f} -> "
              f"{float(group[-1][total]):.1f}")
    axes[0][0].set_ylabel("loss (weighted as trained)")
    fig.tight_layout()
    out = args.out or args.log.with_name("train.png")
    fig.savefig(out, dpi=90)
    print(f"plot: {out}")


if __name__ == "__main__":
    with exit_on_bad_input(Path(__file__).name):
        main()
