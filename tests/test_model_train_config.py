"""The trainer's configuration and its budget planner without training: the options kept as
the command line gave them, the plan from --steps or from a measured cost per step, and its
refit at a stage boundary."""

import dataclasses

import pytest

from demon_model import budget, train
from demon_model.plan import Plan

ARGV = ["--shards", "a/", "2", "--shards", "b/", "--val-shards", "v/", "--out", "R", "--weight", "rotation=320"]


def test_options_are_the_command_lines_values_in_its_order():
    config = train.parse_config(ARGV)
    assert config.options() == vars(train.build_parser().parse_args(ARGV))
    assert list(config.options()) == list(vars(train.build_parser().parse_args(ARGV)))
    assert config.options()["shards"] == [["a/", "2"], ["b/"]] and config.shards == (("a/", "2"), ("b/",))
    assert config.resolved_recipe("released-v2").weights.rotation == 320
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.steps = 3


def test_steps_plan_without_measuring():
    def never(*_):
        raise AssertionError("a plan of --steps measures nothing")

    recipe, plan, used = budget.plan_run(train.parse_config([*ARGV, "--steps", "115"]), never, lambda: 0.0)
    assert recipe.name == "bootstrap" and plan.stages == (("flow1", 75), ("dm1", 40)) and used == 0
    assert plan.stage_at(75) == ("dm1", 0, 40) and plan.stage_at(115) == ("dm1", 40, 40)
    assert plan.done_at(80) == (("flow1", 75),)


def test_a_budget_is_filled_at_the_measured_cost_and_refitted_at_the_boundary():
    """--minutes 1 on a clock that each measurement advances by 5 s: released-v2 at the cost of
    the bootstrap recipe's cheapest stage (0.1 s at a quarter of its batch) would get
    60 / (0.1 x 4) = 150 steps, so auto trains bootstrap, in the 50 s left. Where the budget
    used at the boundary is 1.5 times flow1's measured cost, dm1's is taken as 1.5 times its
    own too, and dm1 rescaled to fill what is left."""
    now = [0.0]
    measured = []

    def measure(recipe, names, known):
        measured.append((recipe.name, tuple(names), dict(known)))
        now[0] += 5.0
        return {**known, **{n: {"flow1": 0.1, "dm1": 0.2}[n] for n in names}}

    config = train.parse_config([*ARGV, "--minutes", "1"])
    recipe, plan, used = budget.plan_run(config, measure, lambda: now[0])
    assert recipe.name == "bootstrap" and used == 10.0
    assert measured[0] == ("bootstrap", ("flow1", "dm1"), {})
    assert measured[1][2] == {"flow1": 0.1, "dm1": 0.2}  # the first measurement is kept
    steps = budget.steps_for(recipe, "all", 50.0, plan.cost)
    assert plan.total_steps == steps and plan.why.startswith(f"1 CPU minutes fit {steps:,} steps")
    assert "auto: at most 150 steps of released-v2, fewer than the 200,000" in plan.why
    (_, flow1), (_, dm1) = plan.stages
    at_boundary = flow1 * 0.1 * 1.5
    refitted = budget.refit(plan, flow1, at_boundary, config)
    assert refitted.stages == (("flow1", flow1), ("dm1", round(dm1 * (60 - at_boundary) / (dm1 * 0.2 * 1.5))))
    assert refitted.cost == plan.cost and refitted.why == plan.why
    assert budget.refit(plan, flow1, 1.0, train.parse_config([*ARGV, "--steps", "9"])) == plan


def test_a_plan_reads_back_from_its_config():
    plan = Plan((("flow1", 3), ("dm1", 2)), "--recipe bootstrap", {"flow1": 0.5})
    assert Plan.from_config(plan.as_config()) == plan
    assert plan.as_config() == {"plan": [["flow1", 3], ["dm1", 2]], "why": "--recipe bootstrap", "cost": {"flow1": 0.5}}
