"""How units of work run: in process, on a local process pool, as job-array tasks, on Ray.

Every writer (renderers, filters, importers, synth) describes its work as a :class:`Job` of
numbered units and calls :func:`run_job`; shard ``k`` always holds the samples of units
``[k * units_per_shard, (k + 1) * units_per_shard)``, whatever runs them.
"""

from ..timing import timed
from .job import BY_SCENE, Job, Unit, UnitResult, counters_of_scene, rejection_counters, scene_counters, unit_rng
from .options import ExecutorOptions
from .run import RunReport, run_job
from .tasks import resolve_task

__all__ = ["BY_SCENE", "ExecutorOptions", "Job", "Unit", "UnitResult", "counters_of_scene", "rejection_counters",
           "scene_counters", "timed", "unit_rng", "RunReport", "run_job", "resolve_task"]
