"""One stage's training: its trainable parts, its optimiser and the optimiser step on a
loader batch. The training loop takes this step, and the budget measures the cost of a
step by timing the same one (:mod:`.step_cost`)."""

from __future__ import annotations

from contextlib import nullcontext
from typing import Callable

import torch
from torch import nn

from demon_model import recipes
from demon_model.losses import Ramp
from demon_model.networks import DeMoN, Inputs
from demon_model.stages import TRAINED, StageStep, set_trainable
from demon_model.targets import make_targets


def to_device(batch: dict, device: torch.device) -> dict:
    return {k: (v.to(device, non_blocking=True) if torch.is_tensor(v) else v) for k, v in batch.items()}


def prepare(batch: dict, device: torch.device) -> tuple[Inputs, dict]:
    """A loader batch as the network's inputs and the targets of its losses."""
    batch = to_device(batch, device)
    gt = make_targets(batch)
    return Inputs(batch["image1"], batch["image2"], gt["K_normalized"]), gt


def gradient_scaler(device: torch.device, amp: str) -> torch.amp.GradScaler:
    """The loss scaler of ``--amp``: on for fp16 only."""
    return torch.amp.GradScaler(device.type, enabled=amp == "fp16")


def autocast(device: torch.device, amp: str):
    """The mixed-precision context of ``--amp`` (``off``: none)."""
    if amp == "off":
        return nullcontext()
    dtype = torch.bfloat16 if amp == "bf16" else torch.float16
    return torch.autocast(device.type, dtype=dtype)


class StageTraining:
    """The parts of ``model`` that ``stage`` trains, an Adam optimiser over them (starting at
    ``lr``) and the step that trains them. ``compile`` compiles the trained parts;
    ``distribute`` wraps the stage's forward pass (DDP across processes)."""

    def __init__(self, model: DeMoN, stage: str, recipe: recipes.Recipe, lr: float, *, device: torch.device,
                 amp: str, scaler: torch.amp.GradScaler, compile: bool = False,
                 distribute: Callable[[nn.Module], nn.Module] | None = None):
        set_trainable(model, stage)
        self.stage_step = StageStep(model, stage, recipe.weights, recipe.loss)
        if compile:
            for name in TRAINED[stage]:
                model.parts()[name].compile()
        self.params = [p for p in model.parameters() if p.requires_grad]
        self.optimizer = torch.optim.Adam(self.params, lr=lr, betas=(0.9, 0.999), eps=recipe.adam_eps,
                                          weight_decay=recipe.weight_decay)
        self.forward = self.stage_step if distribute is None else distribute(self.stage_step)
        self.device, self.amp, self.scaler, self.grad_clip = device, amp, scaler, recipe.grad_clip
        self.batch_size = self._batch_size(recipe, stage)

    def _batch_size(self, recipe: recipes.Recipe, stage: str) -> int:
        """The loader's batch: the recipe's, a quarter of it in the iterative stage, whose
        batch fills up with three earlier iterations' predictions (paper: 8 + 3 x 8)."""
        size = recipe.batch_size
        if stage == "iterative":
            size = max(1, size // (self.stage_step.feedback.depth + 1))
        return size

    def step(self, batch: dict, lr: float, ramp: Ramp = Ramp()) -> dict[str, torch.Tensor]:
        """One optimiser step on a loader batch at ``lr``, the gradient losses eased by
        ``ramp``; the stage's losses and their sum, ``loss``."""
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        x, gt = prepare(batch, self.device)
        with autocast(self.device, self.amp):
            losses = self.forward(x, gt, ramp)
        total = sum(losses.values())
        self.optimizer.zero_grad(set_to_none=True)
        self.scaler.scale(total).backward()
        if self.grad_clip is not None:
            self.scaler.unscale_(self.optimizer)
            torch.nn.utils.clip_grad_value_(self.params, self.grad_clip)
        self.scaler.step(self.optimizer)
        self.scaler.update()
        return {"loss": total, **losses}
