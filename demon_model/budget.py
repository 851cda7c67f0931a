"""Training for a budget: the clock that measures it, the recipe chosen for it, the step
counts that fill it (the run's :class:`~.plan.Plan`, :func:`plan_run`) and their refit at
each stage boundary (:func:`refit`).

``--minutes M`` is M minutes of the training process's CPU time by default
(``time.process_time``: every thread of the process, the loader included when it runs in
the process, ``--workers 0``; worker processes are not counted), so a machine shared with
other jobs changes how long a run takes, not what it computes; ``--clock wall`` counts wall
time instead (a GPU, whose work the CPU clock does not see). Validation and checkpoints are
not counted.

``--recipe auto`` picks the recipe from the budget in steps: the released recipe from
:data:`RELEASED_FROM_STEPS` on (there its flow1 stage gets 47,000 steps, about 12x the 4,000
that the flow net needs at four times the released rate before it leaves zero flow), the
bootstrap curriculum below it.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable

from demon_model import recipes
from demon_model.plan import Plan, planned_stages
from demon_model.train_config import TrainConfig

RELEASED_FROM_STEPS = 200_000
CLOCKS = {"cpu": time.process_time, "wall": time.perf_counter}

# seconds per step of each stage named, of a recipe (the known ones kept): step_cost.StepCosts
Measure = Callable[[recipes.Recipe, tuple[str, ...], dict[str, float]], dict[str, float]]


def auto_recipe(stage: str, steps: int | None) -> str:
    """The recipe ``--recipe auto`` trains: released-v2 for its full length (no budget) or at
    least :data:`RELEASED_FROM_STEPS` steps, or for a stage the bootstrap recipe lacks;
    otherwise the bootstrap curriculum."""
    large = steps is None or steps >= RELEASED_FROM_STEPS
    if large or (stage != "all" and stage not in recipes.BOOTSTRAP.stages):
        return recipes.RELEASED_V2.name
    return recipes.BOOTSTRAP.name


def why(option: str, name: str, steps: int | None) -> str:
    """Why the recipe ``name`` trains, for ``--recipe option`` and a budget of ``steps``."""
    if option != "auto":
        return f"--recipe {name}"
    if steps is None:
        return "auto: no --steps or --minutes, the released recipe at its full length"
    side = "at least" if name == recipes.RELEASED_V2.name else "fewer than"
    return f"auto: {steps:,} steps, {side} the {RELEASED_FROM_STEPS:,} from which released-v2 is chosen"


def stages_of(recipe: recipes.Recipe, stage: str) -> tuple[str, ...]:
    return recipe.sequence if stage == "all" else (stage,)


def steps_for(recipe: recipes.Recipe, stage: str, seconds: float, cost: dict[str, float]) -> int:
    """The total ``--steps`` whose proportional plan takes ``seconds`` at ``cost`` (clock
    seconds per step of each stage)."""
    names = stages_of(recipe, stage)
    full = {n: recipe.stages[n].iterations for n in names}
    per_step = sum(full[n] * cost[n] for n in names) / sum(full.values())
    return max(1, int(seconds / per_step))


def _lr_text(recipe: recipes.Recipe, stage: str) -> str:
    base = recipe.stages[stage].lr
    if recipe.lr_schedule == "multistep":
        drops = ", ".join(f"{d:g}" for d in recipe.lr_drops)
        return f"lr {base:g}, x{recipe.lr_gamma:g} at {drops} of the stage"
    return f"lr {base:g} for {recipe.lr_hold:.0%} of the stage, eased to {recipe.lr_final:g}"


def describe(recipe: recipes.Recipe, plan: Plan, clock: str = "cpu") -> str:
    """The plan printed before training: recipe and why, then per stage its steps, learning
    rates and (with a measured cost) the expected minutes."""
    lines = [f"plan: recipe {recipe.name} ({plan.why}); batch {recipe.batch_size}"]
    cost = plan.cost
    for name, n in plan.stages:
        minutes = f", about {n * cost[name] / 60:.3g} {clock.upper()} minutes" if cost and name in cost else ""
        lines.append(f"  {name:<9} {n:>9,} steps, {_lr_text(recipe, name)}{minutes}")
    changed = {k: v for k, v in recipe.weights.as_dict().items()
               if v != recipes.RELEASED_V2.weights.as_dict()[k]}
    if changed and recipe.name != recipes.RELEASED_V2.name:
        lines.append("  loss weights unlike released-v2: " + ", ".join(f"{k} {v:g}" for k, v in changed.items()))
    return "\n".join(lines)


def plan_run(config: TrainConfig, measure: Measure, clock: Callable[[], float]) -> tuple[recipes.Recipe, Plan, float]:
    """The recipe, the plan and the clock seconds spent choosing them: from ``--steps``, or the
    steps that fit ``--minutes`` at the cost per step that ``measure`` gives (the measurement
    counts towards the budget)."""
    if not config.budget_planned:
        name = auto_recipe(config.stage, config.steps) if config.recipe == "auto" else config.recipe
        recipe = config.resolved_recipe(name)
        plan = Plan(planned_stages(recipe, config.stage, config.steps), why(config.recipe, name, config.steps))
        return recipe, plan, 0.0
    start, name, released_steps, cost = clock(), config.recipe, None, {}
    if name == "auto":
        released_steps, cost = _released_steps(config, measure)
        name = auto_recipe(config.stage, released_steps)
    recipe = config.resolved_recipe(name)
    planned_stages(recipe, config.stage, None)  # a stage the recipe lacks is an error before any measurement
    known = cost if name == recipes.BOOTSTRAP.name else {}
    cost = measure(recipe, stages_of(recipe, config.stage), known)
    used = clock() - start
    steps = steps_for(recipe, config.stage, config.budget_seconds - used, cost)
    reason = _budget_why(config, steps, name, released_steps)
    return recipe, Plan(planned_stages(recipe, config.stage, steps), reason, cost), used


def _released_steps(config: TrainConfig, measure: Measure) -> tuple[int | None, dict[str, float]]:
    """For ``--recipe auto``: the steps of released-v2 that fit the budget at the measured cost
    of the bootstrap recipe's cheapest stage (None where the stage is not one of its), and
    that measurement."""
    boot, released = (config.resolved_recipe(r.name) for r in (recipes.BOOTSTRAP, recipes.RELEASED_V2))
    if not (config.stage == "all" or config.stage in boot.stages):
        return None, {}
    cost = measure(boot, stages_of(boot, config.stage), {})
    batches = released.batch_size / boot.batch_size
    return int(config.budget_seconds / (min(cost.values()) * batches)), cost


def _budget_why(config: TrainConfig, steps: int, name: str, released_steps: int | None) -> str:
    fit = f"{config.minutes:g} {config.clock.upper()} minutes fit {steps:,} steps at the measured cost per step"
    if released_steps is None:
        return fit
    side = "at least" if name == recipes.RELEASED_V2.name else "fewer than"
    return (f"{fit}; auto: at most {released_steps:,} steps of released-v2, {side} the {RELEASED_FROM_STEPS:,} "
            "from which it is chosen")


def refit(plan: Plan, step: int, used: float, config: TrainConfig) -> Plan:
    """At a stage boundary of a budgeted plan: the stages still ahead rescaled so that they
    fill the budget left, at their measured cost corrected by how far the stages done so far
    ran from theirs."""
    done = plan.done_at(step)
    if not (plan.cost and config.budget_planned and done):
        return plan
    expected = sum(n * plan.cost[name] for name, n in done)
    ratio = used / max(expected, 1e-9)
    ahead = plan.stages[len(done):]
    need = sum(n * plan.cost[name] * ratio for name, n in ahead)
    left = config.budget_seconds - used
    if need <= 0 or left <= 0:
        return plan
    return dataclasses.replace(plan, stages=done + tuple((name, max(1, round(n * left / need))) for name, n in ahead))
