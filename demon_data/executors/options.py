"""How a job runs, as one object: never what it makes (the shards are the same for any of these)."""

from __future__ import annotations

import dataclasses
from pathlib import Path


@dataclasses.dataclass(frozen=True)
class ExecutorOptions:
    """``workers``: local worker processes (None: one per core, 0: in this process);
    ``task_index`` of ``num_tasks``: this task's place in a job array; ``executor``: ``local``
    or ``ray`` (at ``ray_address``); ``unit_timeout``: seconds a unit may run on a worker;
    ``progress``: show a progress bar; ``decisions``: the decision record to write, if any;
    ``staging``: where a run to an object store stages its files (None: under the user's cache,
    :func:`demon_data.shards.store_output.staging_folder`).
    A command's are read from its options by :func:`demon_data.commands.common.executor_options`."""

    workers: int | None = None
    task_index: int = 0
    num_tasks: int = 1
    executor: str = "local"
    ray_address: str | None = None
    unit_timeout: float | None = None
    progress: bool = True
    decisions: Path | None = None
    staging: Path | None = None
