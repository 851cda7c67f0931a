"""What a training run reports besides its logs' rows: the network and the plan before
training, the change of stage (whose logged loss then means another sum), the end, and the
window of steps whose mean losses make one row of ``train.csv``."""

from __future__ import annotations

import time
from pathlib import Path

import torch

from demon_model import budget, checkpoint, recipes
from demon_model.distributed import Processes
from demon_model.networks import DeMoN, count_parameters
from demon_model.plan import Plan
from demon_model.stages import TRAINED, inference
from demon_model.train_config import TrainConfig


class LossWindow:
    """The losses summed over the steps since the last logged row, and since when."""

    def __init__(self):
        self.start, self.steps, self.sums = time.perf_counter(), 0, {}

    def add(self, losses: dict[str, torch.Tensor]) -> None:
        self.sums = {k: self.sums.get(k, 0.0) + v.detach() for k, v in losses.items()}
        self.steps += 1

    def means(self) -> dict[str, torch.Tensor]:
        return {k: v / self.steps for k, v in self.sums.items()}

    def elapsed(self) -> float:
        return time.perf_counter() - self.start


def header(config: TrainConfig, model: DeMoN, processes: Processes, recipe: recipes.Recipe, plan: Plan) -> str:
    """The network, the processes and the plan, printed before training."""
    return (f"DeMoN width {config.width}: {count_parameters(model):,} parameters; {processes.world} process(es) on "
            f"{processes.device}\n" + budget.describe(recipe, plan, config.clock))


def stage_change(step: int, stage: str, length: int, previous: str) -> str:
    """Said at a stage change: the logged loss changes meaning."""
    return (f"step {step:,}: stage {stage} ({length:,} steps) trains {', '.join(TRAINED[stage])}; its loss, "
            f"{stage}/loss in train.csv, sums other terms than {previous}/loss and starts anew")


def summary(config: TrainConfig, step: int, plan: Plan, used: float, trained: list[str], model: DeMoN) -> str:
    """The end of a run: where it stopped, its files and, for a network trained only in part,
    how to evaluate it."""
    out = Path(config.out)
    spent = (f"; budget spent: {used / 60:.1f} of {config.minutes:g} {config.clock.upper()} minutes"
             if config.minutes is not None else "")
    lines = [f"done: {step:,} of {plan.total_steps:,} steps{spent}; checkpoint {out / checkpoint.LAST}; "
             f"logs {out / 'train.csv'}, options {out / 'run.json'}"]
    use = inference(trained)
    if use != inference(model.parts()):
        flags = f"--iterations {use['iterations']}" + ("" if use["refine"] else " --no-refine")
        lines.append(f"trained: {', '.join(trained)}; evaluate with python -m demon_model.evaluate --checkpoint "
                     f"{out / checkpoint.LAST} {flags} ...")
    return "\n".join(lines)
