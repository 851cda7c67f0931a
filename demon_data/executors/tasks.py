"""Which task of a job array this process is: options first, then the scheduler's variables.

Slurm arrays set ``SLURM_ARRAY_TASK_ID``, ``SLURM_ARRAY_TASK_MIN`` and
``SLURM_ARRAY_TASK_COUNT``; a Kubernetes Indexed Job sets ``JOB_COMPLETION_INDEX`` (its
count must be given with ``--num-tasks``).
"""

from __future__ import annotations

import os

from ..errors import InputError


def resolve_task(task_index: int | None, num_tasks: int | None, environ=os.environ) -> tuple[int, int]:
    if task_index is None:
        if "SLURM_ARRAY_TASK_ID" in environ:
            task_index = int(environ["SLURM_ARRAY_TASK_ID"]) - int(environ.get("SLURM_ARRAY_TASK_MIN", 0))
            if num_tasks is None and "SLURM_ARRAY_TASK_COUNT" in environ:
                num_tasks = int(environ["SLURM_ARRAY_TASK_COUNT"])
        elif "JOB_COMPLETION_INDEX" in environ:
            task_index = int(environ["JOB_COMPLETION_INDEX"])
    if task_index is None:
        task_index = 0
        num_tasks = 1 if num_tasks is None else num_tasks
    if num_tasks is None:
        raise InputError(f"--task-index {task_index} needs --num-tasks (the size of the job array)")
    if not 0 <= task_index < num_tasks:
        raise InputError(f"--task-index {task_index} is outside 0..{num_tasks - 1}")
    return task_index, num_tasks
