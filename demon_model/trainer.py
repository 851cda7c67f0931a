"""The training loop: a run's plan (:mod:`.budget`, :mod:`.plan`) trained stage by stage
(:mod:`.stage_training`), one data stream per process across the stages, with logged windows
(:mod:`.runlog`, :mod:`.progress`), checkpoints (:mod:`.checkpoint`) and validation
(:mod:`.validation`) along the way."""

from __future__ import annotations

import sys
from pathlib import Path

import torch
from tqdm import tqdm

from demon_model import budget, checkpoint, distributed, progress, recipes
from demon_model.networks import DeMoN
from demon_model.plan import Plan
from demon_model.progress import LossWindow
from demon_model.runlog import RunLog
from demon_model.stage_training import StageTraining, gradient_scaler
from demon_model.stages import TRAINED, inference
from demon_model.step_cost import StepCosts
from demon_model.train_config import TrainConfig
from demon_model.validation import validate


def initial_network(config: TrainConfig) -> tuple[DeMoN, set[str]]:
    """The network at ``--width`` (``--init``: with that checkpoint's weights) and the parts
    trained before this run."""
    model = DeMoN(config.width)
    if not config.init:
        return model, set()
    init = checkpoint.load(config.init)
    model.load_state_dict(init["model"])
    return model, set(init["config"].get("trained", model.parts()))


class Trainer:
    """Runs a plan's stages in order; ``step`` counts over all of them, so a run resumes
    anywhere, a stage boundary included (the next stage starts with a fresh optimiser).
    ``hook(trainer)``, if given, runs after every step, off the budget's clock."""

    def __init__(self, config: TrainConfig, hook=None):
        self.config, self.hook = config, hook
        self.processes = distributed.start(config.device)
        if config.threads:
            torch.set_num_threads(config.threads)
        self.out = Path(config.out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.clock = budget.CLOCKS[config.clock]
        torch.manual_seed(config.seed)
        self.model, earlier = initial_network(config)
        self.model.to(self.device)
        self.scaler = gradient_scaler(self.device, config.amp)
        self.step, self.positions, self.used = 0, {}, 0.0
        state = self._resume_or_plan()
        self.trained = sorted(earlier | {part for name, _ in self.plan.stages for part in TRAINED[name]})
        self.enter_stage(state)
        self.log = RunLog(self.out, tensorboard=not config.no_tensorboard,
                          options=self.run_config()) if self.processes.first else None

    @property
    def device(self) -> torch.device:
        return self.processes.device

    def run_config(self) -> dict:
        """What ``run.json`` and the checkpoint's ``config`` hold: the options, the processes,
        the recipe, the plan and the parts trained with how to run them."""
        return {**self.config.options(), "world_size": self.processes.world, "recipe": self.recipe.as_dict(),
                **self.plan.as_config(), "trained": self.trained, "inference": inference(self.trained)}

    def _resume_or_plan(self) -> dict | None:
        """The checkpoint of this run, restored (None when there is none): its recipe, plan,
        network, loss scaler, step and budget used; else the recipe and plan chosen now."""
        resumed = checkpoint.resumable(self.config)
        if resumed is None:
            measure = StepCosts(self.model, self.config, self.processes, self.clock)
            self.recipe, self.plan, self.used = budget.plan_run(self.config, measure, self.clock)
            return None
        state, self.recipe = resumed
        self.model.load_state_dict(state["model"])
        self.scaler.load_state_dict(state["scaler"])
        self.step, self.used = state["step"], state.get("budget_used_s", 0.0)
        self.plan = Plan.from_config(state["config"])
        return state

    def enter_stage(self, state: dict | None = None) -> None:
        """Set up the current stage's trainable parts, losses and optimiser, restoring the
        optimiser and iterative feedback from ``state`` when it was saved in this stage."""
        self.stage, _, length = self.plan.stage_at(self.step)
        self.schedule = recipes.Schedule(self.recipe, self.stage, length)
        self.training = StageTraining(self.model, self.stage, self.recipe, self.schedule.lr(0), device=self.device,
                                      amp=self.config.amp, scaler=self.scaler, compile=self.config.compile,
                                      distribute=self.processes.wrap)
        if state is not None:
            self._resume_stage(state)

    def _resume_stage(self, state: dict) -> None:
        mine = checkpoint.rank_state(state, self.processes, self.out / checkpoint.LAST)
        if mine is not None:  # same number of processes: every one continues exactly where it stopped
            self.positions = mine["positions"]
        if state.get("stage") == self.stage:  # saved inside this stage, not at its start
            self.training.optimizer.load_state_dict(state["optimizer"])
            if mine is not None:
                self.training.stage_step.feedback.load_state_dict(checkpoint.moved(mine["feedback"], self.device))

    def save(self) -> None:
        """``OUT/last.pt``; collective: every process calls it, the first writes."""
        feedback = self.training.stage_step.feedback.state_dict()
        ranks = checkpoint.gather_ranks(self.processes, self.positions, feedback)
        if self.processes.first:
            checkpoint.save(self.out / checkpoint.LAST, {
                "model": self.model.state_dict(), "optimizer": self.training.optimizer.state_dict(),
                "scaler": self.scaler.state_dict(), "step": self.step, "stage": self.stage, "ranks": ranks,
                "budget_used_s": self.used, "config": self.run_config(),
            })

    def train_step(self, batch: dict) -> dict[str, torch.Tensor]:
        """One optimiser step at the schedule's learning rate and ramps for ``self.step``."""
        _, local, _ = self.plan.stage_at(self.step)
        return self.training.step(batch, self.schedule.lr(local), self.schedule.ramp(local))

    def end(self) -> int:
        """The step this invocation stops at: the plan's end or ``--until``."""
        total = self.plan.total_steps
        return min(total, self.config.until) if self.config.until else total

    def spent(self) -> bool:
        """Whether ``--minutes`` is used up (on any process: all stop at the same step)."""
        seconds = self.config.budget_seconds
        over = torch.tensor(float(seconds is not None and self.used >= seconds))
        return bool(self.processes.most(over))

    def run(self) -> None:
        """Train to the end of the plan (or ``--until``, or the end of the budget)."""
        first = self.processes.first
        if first:
            print(progress.header(self.config, self.model, self.processes, self.recipe, self.plan), file=sys.stderr)
        bar = tqdm(total=self.plan.total_steps, initial=self.step, unit="step", disable=not first, dynamic_ncols=True)
        while self.step < self.end() and not self.spent():
            self._run_stage(bar)
        bar.close()
        if self.log is not None:
            self.log.close()
            print(progress.summary(self.config, self.step, self.plan, self.used, self.trained, self.model),
                  file=sys.stderr)

    def _run_stage(self, bar) -> None:
        """Train until the current stage ends (or the budget), then set up the next one."""
        stage, window = self.stage, LossWindow()
        start = self.clock()  # loading counts: with --workers 0 it runs in this process
        loader = self.config.train_loader(self.training.batch_size, self.processes.rank, self.positions)
        for batch in distributed.agreed(loader, self.processes):
            sid, consumed = batch.pop("stream")
            self.positions[sid] = consumed
            self.last_losses = self.train_step(batch)
            window.add(self.last_losses)
            self.step += 1
            self.used += self.clock() - start
            bar.update(1)
            last = self.step >= self.end() or self.spent()
            boundary = last or self.plan.stage_at(self.step)[0] != stage
            if self.step % self.config.log_every == 0 or boundary:
                self._log_window(window, bar)
                window = LossWindow()
            self._after_step(last, boundary)
            if boundary:
                break
            start = self.clock()
        if self.step < self.end() and not self.spent():
            self._next_stage(stage, bar)

    def _after_step(self, last: bool, boundary: bool) -> None:
        """The checkpoint, validation and hook due after a step, off the budget's clock."""
        config = self.config
        if self.step % config.checkpoint_every == 0 or boundary:
            self.save()
        if config.val_shards and ((config.val_every and self.step % config.val_every == 0) or last):
            if self.processes.first:
                validate(self.model, self.trained, self.stage, self.step, config, self.device, self.log)
        if self.hook is not None:
            self.hook(self)

    def _next_stage(self, previous: str, bar) -> None:
        """At a stage boundary: the plan refitted to the budget left, the next stage set up."""
        self.plan = budget.refit(self.plan, self.step, self.used, self.config)
        bar.total = self.plan.total_steps
        self.enter_stage()
        if self.processes.first:
            _, _, length = self.plan.stage_at(self.step)
            bar.write(progress.stage_change(self.step, self.stage, length, previous))

    def _log_window(self, window: LossWindow, bar) -> None:
        """The window's mean losses over the processes as a row of ``train.csv``."""
        elapsed = window.elapsed()
        values = self.processes.mean(window.means())
        rate = window.steps * self.training.batch_size * self.processes.world / max(elapsed, 1e-9)
        if not self.processes.first:
            return
        _, local, _ = self.plan.stage_at(self.step - 1)
        total = values.pop("loss")
        self.log.write("train", self.step, {"stage": self.stage, "minutes": self.used / 60,
                                            "lr": self.schedule.lr(local), "samples_per_s": rate,
                                            f"{self.stage}/loss": total, **values})
        bar.set_postfix(stage=self.stage, loss=f"{total:.1f}", samples_s=f"{rate:.1f}")
