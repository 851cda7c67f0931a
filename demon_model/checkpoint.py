"""Checkpoints: model, optimiser, scheduler, step, RNG states and data positions.

A training run's ``OUT/last.pt`` (:data:`LAST`) holds the network, the optimiser and loss
scaler, the global step and its stage, the budget used, the run's config (``run.json``'s
content) and, per process (``ranks``), its RNG state, its data streams' positions and the
iterative stage's fed-back predictions: :func:`gather_ranks` collects the processes' parts,
:func:`resumable` finds the state for a rerun of the same options and :func:`rank_state`
gives a process its part back.
"""

from __future__ import annotations

import os
import random
import sys
from pathlib import Path

import numpy as np
import torch

from demon_model import recipes
from demon_model.distributed import Processes
from demon_model.networks import DeMoN, Inputs
from demon_model.train_config import TrainConfig

LAST = "last.pt"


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


def resumable(config: TrainConfig) -> tuple[dict, recipes.Recipe] | None:
    """The state of ``OUT/last.pt`` and its recipe when it is a run of these options (its
    recipe and plan then continue; a larger ``--minutes`` extends its budget); None with
    ``--fresh`` or without one; an error when it is another run."""
    path = Path(config.out) / LAST
    if config.fresh or not path.exists():
        return None
    state = load(path)
    saved = state["config"]
    name = saved.get("recipe", {}).get("name") if config.recipe == "auto" else config.recipe
    recipe = config.resolved_recipe(name) if name in recipes.RECIPES else None
    same = (saved.get("stage") == config.stage and saved["width"] == config.width
            and recipe is not None and saved.get("recipe") == recipe.as_dict()
            and saved.get("steps") == config.steps and "plan" in saved)
    if not same:
        sys.exit(f"error: {path} is a run of stage {saved.get('stage')} at width {saved['width']} with another "
                 "recipe or other values; use another --out, --fresh, or --init to start from its weights")
    return state, recipe


def rank_state(state: dict, processes: Processes, path: Path) -> dict | None:
    """This process's part of a run's ``state`` (its RNG state restored), when as many
    processes wrote it as run now; else None, with a note that the data streams restart."""
    ranks = state["ranks"]
    if len(ranks) != processes.world:
        print(f"note: {path} was written by {len(ranks)} processes; data streams restart", file=sys.stderr)
        return None
    mine = ranks[processes.rank]
    set_rng_state(mine["rng"])
    return mine


def gather_ranks(processes: Processes, positions: dict[int, int], feedback: dict) -> list[dict]:
    """Every process's part of a run's state, in rank order: its RNG state, its streams'
    ``positions`` and the iterative stage's ``feedback`` (on the CPU); collective."""
    mine = {"rng": rng_state(), "positions": dict(positions), "feedback": moved(feedback, torch.device("cpu"))}
    return processes.gather(mine)


def moved(tree, device: torch.device):
    """Tensors (also inside Inputs, dicts, lists and tuples) moved to ``device``."""
    if isinstance(tree, dict):
        return {k: moved(v, device) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return type(tree)(moved(v, device) for v in tree)
    if isinstance(tree, Inputs):
        return Inputs(*(t.to(device) for t in (tree.image1, tree.image2, tree.K)))
    return tree.to(device) if torch.is_tensor(tree) else tree
