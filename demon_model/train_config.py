"""The trainer's configuration: one typed, frozen field per option of
``python -m demon_model.train`` (:func:`demon_model.train.parse_config` builds it from the
command line, whose parser is the one place the defaults are written), and what follows
from the options alone: the recipe with their overrides, the network's input size, the
budget in seconds and the loader of the training shards.

``run.json`` and a checkpoint's ``config`` keep the options as the command line gave them
(:meth:`TrainConfig.options`: lists where it repeats or takes several values).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from demon_data.errors import InputError
from demon_data.view_limits import ViewLimits
from demon_model import data, recipes, scene_stream
from demon_model.losses import LossWeights


@dataclass(frozen=True)
class TrainConfig:
    """The options of one training invocation, in the order of ``--help``."""

    shards: tuple[tuple[str, ...], ...]  # each: SPEC [WEIGHT]
    val_shards: tuple[str, ...]
    out: str
    recipe: str  # a name of recipes.RECIPES or "auto"
    stage: str  # a name of stages.STAGES or "all"
    steps: int | None
    minutes: float | None
    clock: str  # a name of budget.CLOCKS
    until: int | None
    batch_size: int | None
    width: float
    size: str  # WxH
    init: str | None
    fresh: bool
    lr: float | None
    lr_final: float | None
    lr_drops: str | None  # comma-separated fractions
    weight_decay: float | None
    adam_eps: float | None
    grad_clip: float | None  # 0: off
    weight: tuple[str, ...]  # each: NAME=VALUE
    conf_diff_scale: float | None
    ramp: float | None
    workers: int
    shuffle_buffer: int
    no_augment: bool
    view_preset: str | None  # a filter preset whose limits scene pairs must satisfy
    view_limit: tuple[str, ...]  # each: NAME=VALUE (demon_data.view_limits)
    seed: int
    log_every: int
    checkpoint_every: int
    val_every: int
    val_samples: int
    device: str
    amp: str  # off, bf16 or fp16
    compile: bool
    threads: int
    no_tensorboard: bool

    def options(self) -> dict:
        """The options as the command line gave them (lists where it gives lists): what
        ``run.json`` and a checkpoint's ``config`` hold."""
        return {field.name: _listed(getattr(self, field.name)) for field in dataclasses.fields(self)}

    def resolved_recipe(self, name: str | None = None) -> recipes.Recipe:
        """The recipe ``name`` (default: ``--recipe``) with the command line's overrides applied."""
        recipe = recipes.with_overrides(
            recipes.RECIPES[name or self.recipe], lr=self.lr, weights=loss_weights(self.weight),
            conf_diff_scale=self.conf_diff_scale, ramp=self.ramp, batch_size=self.batch_size,
            lr_final=self.lr_final, weight_decay=self.weight_decay, adam_eps=self.adam_eps,
            grad_clip=self.grad_clip or None,
            lr_drops=None if self.lr_drops is None else fractions(self.lr_drops, "--lr-drops"))
        return dataclasses.replace(recipe, grad_clip=None) if self.grad_clip == 0 else recipe

    @property
    def network_size(self) -> tuple[int, int]:
        return data.network_size(self.size)

    def train_loader(self, batch_size: int, rank: int, positions: dict[int, int] | None = None):
        """The loader of the training shards for the process ``rank``, its streams
        continuing from ``positions`` (records consumed per stream; none: from the start)."""
        sets = data.shard_sets(self.shards)
        if scene_stream.holds_scenes(sets):
            stream = scene_stream.pair_stream(sets, self.view_limits, batch_size, self.network_size, self.seed, rank,
                                              not self.no_augment, positions)
        else:
            stream = data.TrainStream(sets, batch_size, self.network_size, seed=self.seed, rank=rank,
                                      shuffle_buffer=self.shuffle_buffer, augmentation=not self.no_augment,
                                      positions=positions)
        return data.train_loader(stream, self.workers)

    @property
    def view_limits(self) -> ViewLimits:
        """The limits a pair drawn from scene shards satisfies (``--view-preset``, ``--view-limit``)."""
        return ViewLimits.parse(self.view_preset, self.view_limit)

    @property
    def budget_seconds(self) -> float | None:
        """``--minutes`` in seconds of ``--clock``; None without a budget."""
        return None if self.minutes is None else self.minutes * 60

    @property
    def budget_planned(self) -> bool:
        """Whether the steps come from the budget (``--minutes`` without ``--steps``)."""
        return self.minutes is not None and self.steps is None


def fractions(text: str, option: str) -> tuple[float, ...]:
    """Comma-separated fractions in [0, 1] (``--lr-drops``)."""
    try:
        values = tuple(float(v) for v in text.split(",") if v)
    except ValueError:
        raise InputError(f"{option} {text}: expected comma-separated fractions, e.g. 0.4,0.7") from None
    if not all(0 <= v <= 1 for v in values):
        raise InputError(f"{option} {text}: fractions must lie in [0, 1]")
    return values


def loss_weights(items: tuple[str, ...] | list[str]) -> dict[str, float]:
    """``--weight NAME=VALUE`` items as loss weights by name."""
    names, out = LossWeights().as_dict(), {}
    for item in items:
        name, _, value = item.partition("=")
        try:
            if name not in names:
                raise ValueError
            out[name] = float(value)
        except ValueError:
            raise InputError(f"--weight {item}: expected NAME=VALUE with NAME one of {', '.join(names)}") from None
    return out


def _listed(value):
    """Tuples (also nested) as lists."""
    return [_listed(v) for v in value] if isinstance(value, tuple) else value
