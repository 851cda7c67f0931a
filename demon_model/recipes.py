"""Training recipes: per stage the iterations, learning-rate schedule, loss weights and the
ramps that ease gradient losses in, for the released v2 training and for the paper.

``released-v2`` follows lmb-freiburg/demon ``training/v2/training.py``: six evolutions
(flow1 1000k, dm1 1000k, flow2 250k, dm2 250k, iterative 1500k, refine 250k iterations),
base learning rates 2.5e-4, 2e-4, 1.5e-4, 1.5e-4, 1.5e-4, 2e-4, held for the first third
of each evolution and then eased to 1e-6 (``ease_in_quad``), Adam with epsilon 1e-6,
L2 weight decay 4e-4, batch 32 (8 fresh + 24 fed back in the iterative stage), gradients
clipped to +-100, and the gradient losses eased in with ``ease_out_quad``: the flow and
confidence gradient losses over the first third of a flow evolution (while the 1/32
flow losses fade out), the depth gradient loss over twice dm1's length, over dm2's, and at
half weight over refine's.

``paper`` follows the paper's text (Sec. 5.2, supplementary B): 250k iterations for each
of the four bootstrap/iterative encoder-decoders, 1.6M for the iterative pair, 600k for
refinement, the paper's loss weights, a multistep learning rate (each step -20 %; the
supplementary's figure of the schedule is not in its text, so the base rates 1.5e-4 and
1e-4 come from the paper's commented-out text and the drops at 40/55/70/85 % are this
project's choice), the flow gradient loss switched on after 10k of a flow stage's 250k
iterations, no confidence gradient loss, and the confidence target exp(-|w - w_gt|).

``bootstrap`` (this project's, for budgets of minutes to hours) trains the bootstrap net
alone: ``flow1`` at lr 1e-3 without the flow gradient loss, then ``dm1`` with the rotation
and translation weights 10x the released ones, batch 8, every other value the released
code's. The flow net needs about 4,000 steps at 1e-3 before it leaves zero flow, and the
depth-motion net reads motion only from informative flow; a proportional share of the
released recipe gives flow1 a fraction of those steps at a quarter of the rate (see
docs/training.md, "Where the time goes"). Its lengths, 7,500 and 4,000 steps, are the run measured
there at 20.8 CPU minutes.

``joint`` (all encoder-decoders at once, this project's short-budget stage) takes the
recipe's weights with every ramp over its first third.

A schedule is a function of the fraction of its stage that has passed, so ``--steps``
scales a recipe proportionally: a 100-step miniature eases in and decays at the same
fractions as the million-step original.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from demon_data.errors import InputError
from demon_model.losses import LossOptions, LossWeights, Ramp

SEQUENCE = ("flow1", "dm1", "flow2", "dm2", "iterative", "refine")
FLOW_STAGES = ("flow1", "flow2", "joint")


def ease_in_quad(t: float) -> float:
    """0 -> 1, slow start (t clamped to [0, 1])."""
    t = min(max(t, 0.0), 1.0)
    return t * t


def ease_out_quad(t: float) -> float:
    """0 -> 1, fast start (t clamped to [0, 1])."""
    t = min(max(t, 0.0), 1.0)
    return 1.0 - (1.0 - t) ** 2


@dataclass(frozen=True)
class StagePlan:
    """One stage of a recipe: its length and base learning rate, and over which fraction of
    the stage each gradient loss eases in (``None``: on from the start)."""

    iterations: int
    lr: float
    gradient_ramp: float | None = None  # flow and confidence gradient losses
    depth_gradient_ramp: float | None = None
    depth_gradient_factor: float = 1.0  # refine: the released code halves the weight
    coarse_fade: float | None = None  # fraction over which the 1/32 flow losses fade to 0; None: kept


@dataclass(frozen=True)
class Recipe:
    name: str
    stages: dict[str, StagePlan]
    weights: LossWeights
    loss: LossOptions
    batch_size: int = 32
    lr_schedule: str = "ease"  # "ease": hold, then ease_in_quad to lr_final; "multistep"
    lr_hold: float = 1 / 3  # ease: fraction at the base rate
    lr_final: float = 1e-6
    lr_drops: tuple[float, ...] = ()  # multistep: fractions where the rate drops
    lr_gamma: float = 0.8
    adam_eps: float = 1e-6
    weight_decay: float = 4e-4
    grad_clip: float | None = 100.0  # clip each gradient element to +-grad_clip
    step_ramp: bool = False  # paper: a gradient loss switches on at its ramp point instead of easing in
    sequence: tuple[str, ...] = SEQUENCE  # the stages of --stage all, in order

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


RELEASED_V2 = Recipe(
    name="released-v2",
    stages={
        "flow1": StagePlan(1_000_000, 2.5e-4, gradient_ramp=1 / 3, coarse_fade=1 / 3),
        "dm1": StagePlan(1_000_000, 2e-4, depth_gradient_ramp=2.0),
        "flow2": StagePlan(250_000, 1.5e-4, gradient_ramp=1 / 3, coarse_fade=1 / 3),
        "dm2": StagePlan(250_000, 1.5e-4, depth_gradient_ramp=1.0),
        "iterative": StagePlan(1_500_000, 1.5e-4, coarse_fade=0.0),
        "refine": StagePlan(250_000, 2e-4, depth_gradient_ramp=1.0, depth_gradient_factor=0.5),
        "joint": StagePlan(4_250_000, 2e-4, gradient_ramp=1 / 3, depth_gradient_ramp=1 / 3, coarse_fade=1 / 3),
    },
    weights=LossWeights(),
    loss=LossOptions(conf_diff_scale=10.0, motion_norm="l1"),
)

PAPER = Recipe(
    name="paper",
    stages={
        "flow1": StagePlan(250_000, 1.5e-4, gradient_ramp=10_000 / 250_000),
        "dm1": StagePlan(250_000, 1.5e-4),
        "flow2": StagePlan(250_000, 1.5e-4, gradient_ramp=10_000 / 250_000),
        "dm2": StagePlan(250_000, 1.5e-4),
        "iterative": StagePlan(1_600_000, 1e-4),
        "refine": StagePlan(600_000, 1e-4),
        "joint": StagePlan(3_200_000, 1e-4, gradient_ramp=10_000 / 250_000),
    },
    weights=LossWeights(flow=1000.0, flow_gradient=1000.0, confidence=1000.0, confidence_gradient=0.0, depth=300.0,
                        depth_gradient=1500.0, normals=100.0, rotation=160.0, translation=15.0),
    loss=LossOptions(conf_diff_scale=1.0, motion_norm="l2"),
    lr_schedule="multistep",
    lr_drops=(0.4, 0.55, 0.7, 0.85),
    adam_eps=1e-8,
    grad_clip=None,
    step_ramp=True,
)

BOOTSTRAP = Recipe(
    name="bootstrap",
    stages={
        "flow1": StagePlan(7_500, 1e-3, gradient_ramp=1 / 3, coarse_fade=1 / 3),
        "dm1": StagePlan(4_000, 2e-4, depth_gradient_ramp=2.0),
    },
    weights=dataclasses.replace(LossWeights(), flow_gradient=0.0, rotation=1600.0, translation=450.0),
    loss=LossOptions(conf_diff_scale=10.0, motion_norm="l1"),
    batch_size=8,
    sequence=("flow1", "dm1"),
)

RECIPES = {r.name: r for r in (RELEASED_V2, PAPER, BOOTSTRAP)}


def stage_lengths(recipe: Recipe, stage: str, steps: int | None) -> list[tuple[str, int]]:
    """(stage, iterations) in training order. ``stage == "all"`` is the recipe's sequence;
    ``steps`` (the total) rescales the recipe's lengths proportionally (rounded so that
    they add up to ``steps``; a stage too short for its share gets 0 and is skipped)."""
    if stage != "all" and stage not in recipe.stages:
        raise InputError(f"--stage {stage}: recipe {recipe.name} has the stages {', '.join(recipe.stages)}")
    names = recipe.sequence if stage == "all" else (stage,)
    full = [recipe.stages[n].iterations for n in names]
    if steps is None:
        return list(zip(names, full))
    total = sum(full)
    bounds = [round(steps * sum(full[: i + 1]) / total) for i in range(len(full))]
    lengths = [b - a for a, b in zip([0] + bounds[:-1], bounds)]
    if len(names) == 1:
        return [(names[0], max(1, steps))]
    return list(zip(names, lengths))


@dataclass(frozen=True)
class Schedule:
    """Learning rate and loss ramps of one stage as functions of the step in that stage."""

    recipe: Recipe
    stage: str
    length: int

    def fraction(self, step: int) -> float:
        return step / max(self.length, 1)

    def lr(self, step: int) -> float:
        r, base = self.recipe, self.recipe.stages[self.stage].lr
        f = self.fraction(step)
        if r.lr_schedule == "multistep":
            return base * r.lr_gamma ** sum(f >= d for d in r.lr_drops)
        eased = ease_in_quad((f - r.lr_hold) / max(1.0 - r.lr_hold, 1e-12))
        return base + (r.lr_final - base) * eased

    def _ramp(self, over: float | None, f: float) -> float:
        if over is None or over <= 0:
            return 1.0
        if self.recipe.step_ramp:
            return float(f >= over)
        return ease_out_quad(f / over)

    def ramp(self, step: int) -> Ramp:
        plan, f = self.recipe.stages[self.stage], self.fraction(step)
        gradient = self._ramp(plan.gradient_ramp, f)
        if plan.coarse_fade is None:
            coarse = 1.0
        elif plan.coarse_fade <= 0:
            coarse = 0.0
        else:
            coarse = 1.0 - ease_in_quad(f / plan.coarse_fade)
        return Ramp(flow_gradient=gradient, confidence_gradient=gradient, coarse=coarse,
                    depth_gradient=plan.depth_gradient_factor * self._ramp(plan.depth_gradient_ramp, f))


def with_overrides(recipe: Recipe, *, lr: float | None = None, weights: dict[str, float] | None = None,
                   conf_diff_scale: float | None = None, ramp: float | None = None, **fields) -> Recipe:
    """A copy with values replaced: ``lr`` sets every stage's base rate, ``ramp`` every
    stage's gradient ramp fraction, ``weights`` single loss weights, ``fields`` recipe
    fields (``batch_size``, ``lr_final``, ...); ``None`` keeps the recipe's value."""
    stages = dict(recipe.stages)
    if lr is not None:
        stages = {k: dataclasses.replace(v, lr=lr) for k, v in stages.items()}
    if ramp is not None:
        stages = {k: dataclasses.replace(v, gradient_ramp=ramp if k in FLOW_STAGES or v.gradient_ramp else None,
                                         depth_gradient_ramp=ramp if v.depth_gradient_ramp is not None else None)
                  for k, v in stages.items()}
    loss = recipe.loss if conf_diff_scale is None else dataclasses.replace(recipe.loss, conf_diff_scale=conf_diff_scale)
    w = dataclasses.replace(recipe.weights, **(weights or {}))
    fields = {k: v for k, v in fields.items() if v is not None}
    return dataclasses.replace(recipe, stages=stages, weights=w, loss=loss, **fields)


def from_dict(d: dict) -> Recipe:
    """The inverse of :meth:`Recipe.as_dict` (a checkpoint's recipe)."""
    d = dict(d)
    d["stages"] = {k: StagePlan(**v) for k, v in d["stages"].items()}
    d["weights"] = LossWeights(**d["weights"])
    d["loss"] = LossOptions(**d["loss"])
    d["lr_drops"] = tuple(d["lr_drops"])
    d["sequence"] = tuple(d.get("sequence", SEQUENCE))
    return Recipe(**d)
