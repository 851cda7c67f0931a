"""The measured cost of a training step of each stage, in seconds of the budget's clock:
a few optimiser steps (:data:`CALIBRATION_STEPS`) of the training loop's own step
(:class:`.stage_training.StageTraining`) on a copy of the network, every stage's full
losses on (no ramp), uncompiled; the slowest process's figure, so that all plan alike."""

from __future__ import annotations

import copy
from typing import Callable

import torch

from demon_model import checkpoint, recipes
from demon_model.distributed import Processes, agreed
from demon_model.networks import DeMoN
from demon_model.stage_training import StageTraining, gradient_scaler
from demon_model.train_config import TrainConfig

CALIBRATION_STEPS = (2, 4)  # untimed warm-up steps, timed steps per stage


class StepCosts:
    """Measures clock seconds per step of ``model`` as ``config`` trains it on ``processes``."""

    def __init__(self, model: DeMoN, config: TrainConfig, processes: Processes, clock: Callable[[], float]):
        self.model, self.config, self.processes, self.clock = model, config, processes, clock

    def __call__(self, recipe: recipes.Recipe, names, known: dict[str, float]) -> dict[str, float]:
        """Seconds per step of each stage in ``names`` of ``recipe`` (``known`` ones kept); the
        random state is left as it was, so that measuring changes nothing the run draws."""
        rng = checkpoint.rng_state()
        cost = dict(known)
        for name in names:
            if name not in cost:
                cost[name] = self._seconds_per_step(recipe, name)
        checkpoint.set_rng_state(rng)
        names = sorted(cost)
        agreed = self.processes.most(torch.tensor([cost[n] for n in names], dtype=torch.float64))
        return dict(zip(names, agreed.tolist()))

    def _seconds_per_step(self, recipe: recipes.Recipe, stage: str) -> float:
        device, amp = self.processes.device, self.config.amp
        training = StageTraining(copy.deepcopy(self.model), stage, recipe, recipe.stages[stage].lr, device=device,
                                 amp=amp, scaler=gradient_scaler(device, amp))
        batches = agreed(self.config.train_loader(training.batch_size, self.processes.rank),
                         self.processes)
        warm, timed = CALIBRATION_STEPS
        for i in range(warm + timed):
            if i == warm:
                start = self.clock()
            batch = next(batches)
            batch.pop("stream")
            training.step(batch, recipe.stages[stage].lr)
        return (self.clock() - start) / timed
