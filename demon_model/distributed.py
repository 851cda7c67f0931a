"""The training processes as one of them sees them: one process, or several started by
torchrun (``WORLD_SIZE``, ``RANK``, ``LOCAL_RANK``), joined in a process group (NCCL on
GPUs, gloo on CPUs); and the collective steps the trainer takes so that every process
decides alike (all of them must call these at the same points), a loader's bad input
included (:func:`agreed`)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Iterable, Iterator

import torch
import torch.distributed as dist
from torch import nn

from demon_data.errors import InputError


class StoppedElsewhere(Exception):
    """This process stops because bad input stopped the run; the first process names it."""


@dataclass(frozen=True)
class Processes:
    rank: int
    world: int
    device: torch.device

    @property
    def first(self) -> bool:
        """Whether this is the process that writes the logs and the checkpoint."""
        return self.rank == 0

    def gather(self, obj) -> list:
        """``obj`` of every process, in rank order."""
        if self.world == 1:
            return [obj]
        out = [None] * self.world
        dist.all_gather_object(out, obj)
        return out

    def mean(self, values: dict[str, torch.Tensor]) -> dict[str, float]:
        """Each value averaged over the processes."""
        names = sorted(values)
        stacked = torch.stack([values[n].detach().float() for n in names])
        if self.world > 1:
            dist.all_reduce(stacked)
            stacked /= self.world
        return dict(zip(names, stacked.tolist()))

    def most(self, values: torch.Tensor) -> torch.Tensor:
        """Each element's maximum over the processes."""
        if self.world > 1:
            dist.all_reduce(values, op=dist.ReduceOp.MAX)
        return values

    def problems(self, problem: str | None) -> list[str]:
        """Every process's ``problem`` (None: it has none), each distinct one once, in rank
        order; one all-reduce of a flag when no process has any."""
        if self.world == 1:
            return [problem] if problem else []
        if not self.most(torch.tensor(float(problem is not None), device=self.device)):
            return []
        return list(dict.fromkeys(p for p in self.gather(problem) if p))

    def wrap(self, module: nn.Module) -> nn.Module:
        """``module`` as it trains: wrapped by DistributedDataParallel when there are several
        processes, so that their gradients are averaged."""
        if self.world == 1:
            return module
        from torch.nn.parallel import DistributedDataParallel

        ids = [self.device.index] if self.device.type == "cuda" else None
        return DistributedDataParallel(module, device_ids=ids)

    def close(self, finished: bool = False) -> None:
        """Leave the process group; ``finished``: every process ended its run, and they meet
        once more first, so that none tears the group down while another still works in it
        (gloo's threads abort a process that exits under them)."""
        if self.world > 1:
            if finished:
                dist.barrier()
            dist.destroy_process_group()


def agreed(batches: Iterable, processes: Processes) -> Iterator:
    """``batches`` of each process, step by step in agreement: where the loader of one process
    fails with an :class:`InputError` (a shard named by its URL), every process stops at that
    step instead of waiting in the next collective for it, the first raising the distinct
    errors as one :class:`InputError` and the others :class:`StoppedElsewhere`."""
    batches = iter(batches)
    while True:
        try:
            batch, problem = next(batches), None
        except InputError as error:
            batch, problem = None, str(error)
        problems = processes.problems(problem)
        if problems and processes.first:
            raise InputError("; ".join(problems))
        if problems:
            raise StoppedElsewhere
        yield batch


def start(device: str) -> Processes:
    """This process's rank, the number of processes and its device (``auto``: a GPU when
    there is one); the process group when started by torchrun."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    chosen = torch.device(device)
    if chosen.type == "cuda" and world > 1:
        chosen = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        torch.cuda.set_device(chosen)
    if world > 1:
        dist.init_process_group("nccl" if chosen.type == "cuda" else "gloo")
    return Processes(rank, world, chosen)
