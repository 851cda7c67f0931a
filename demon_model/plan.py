"""A run's plan: the stages it trains with their steps, in order, why, and (for a budget)
the measured clock seconds per step of each stage. ``step`` counts over all stages, so a
global step names a stage and a step within it."""

from __future__ import annotations

from dataclasses import dataclass

from demon_model import recipes


def planned_stages(recipe: recipes.Recipe, stage: str, steps: int | None) -> tuple[tuple[str, int], ...]:
    """(stage, steps) in training order for ``--stage stage`` and ``--steps steps``
    (:func:`.recipes.stage_lengths`), without the stages whose share rounds to 0."""
    return tuple((name, n) for name, n in recipes.stage_lengths(recipe, stage, steps) if n > 0)


@dataclass(frozen=True)
class Plan:
    stages: tuple[tuple[str, int], ...]
    why: str | None
    cost: dict[str, float] | None = None

    @classmethod
    def from_config(cls, config: dict) -> Plan:
        """The plan a checkpoint's ``config`` holds (:meth:`as_config`)."""
        return cls(tuple(tuple(p) for p in config["plan"]), config.get("why"), config.get("cost"))

    def as_config(self) -> dict:
        """``plan``, ``why`` and ``cost`` as ``run.json`` and a checkpoint's config hold them."""
        return {"plan": [list(p) for p in self.stages], "why": self.why, "cost": self.cost}

    @property
    def total_steps(self) -> int:
        return sum(n for _, n in self.stages)

    def done_at(self, step: int) -> tuple[tuple[str, int], ...]:
        """The stages that end at or before ``step``."""
        out, start = [], 0
        for name, n in self.stages:
            if start + n > step:
                break
            out.append((name, n))
            start += n
        return tuple(out)

    def stage_at(self, step: int) -> tuple[str, int, int]:
        """(stage, step within it, its length) for a global step (the last stage at the end)."""
        start = 0
        for name, n in self.stages:
            if step < start + n:
                return name, step - start, n
            start += n
        name, n = self.stages[-1]
        return name, n, n
