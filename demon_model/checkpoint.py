"""Checkpoints: model, optimiser, scheduler, step, RNG states and data positions."""

from __future__ import annotations

import os
import random
from pathlib import Path

import numpy as np
import torch

from demon_model.networks import DeMoN


def rng_state() -> dict:
    state = {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def save(path: str | os.PathLike, state: dict) -> None:
    """Write atomically: a crash mid-write leaves the previous checkpoint intact."""
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    torch.save(state, tmp)
    os.replace(tmp, path)


def load(path: str | os.PathLike) -> dict:
    return torch.load(path, map_location="cpu", weights_only=False)


def load_model(path: str | os.PathLike) -> tuple[DeMoN, dict]:
    """The network of a checkpoint (in eval mode) and the checkpoint's training config."""
    state = load(path)
    model = DeMoN(width=state["config"]["width"])
    model.load_state_dict(state["model"])
    return model.eval(), state["config"]
