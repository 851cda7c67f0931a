"""How long a scene's free space takes to measure, against the same measuring with its surface
cells cut by ``trimesh.remesh.subdivide_to_size`` (what it used before ``halving.py``), in the
same run, on the same meshes; both grids are checked equal first.

The meshes: the three demo interiors (``demon_data.blendswap.demo``) over their annotations'
volumes, as the sampler and ``check-annotations`` measure them (``measure_free_space``). One row,
the CPU seconds of measuring all three, the median of interleaved rounds.

Run: ``.venv/bin/python bench/free_space.py [--rounds N]``
"""

from __future__ import annotations

import contextlib
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _trimesh_points(vertices, faces, max_edge):
    """The baseline: every point of trimesh's subdivision, at once."""
    import trimesh

    yield trimesh.remesh.subdivide_to_size(vertices, faces, max_edge=max_edge, max_iter=40)[0]


@contextlib.contextmanager
def _cut_by_trimesh():
    from demon_data.blendswap import free_space

    ours = free_space.halved_points
    free_space.halved_points = _trimesh_points
    try:
        yield
    finally:
        free_space.halved_points = ours


def _scenes():
    from demon_data.blendswap.demo import annotation, description, rooms
    from demon_data.blendswap.sampling import PairOptions
    from demon_data.blendswap.space import SceneSpace

    return [(SceneSpace(description(room).world_mesh()), annotation(room)) for room in rooms()], PairOptions()


def _measured(scenes, options) -> tuple[float, list]:
    from demon_data.blendswap.sampling import measure_free_space

    start = time.process_time()
    found = [measure_free_space(space, annotation, options) for space, annotation in scenes]
    return time.process_time() - start, found


def measure(quick: bool = True, rounds: int | None = None) -> list[dict]:
    """The row (stage, ours, baseline) for bench/run.py, CPU seconds: lower is better."""
    import numpy as np

    rounds = rounds or (3 if quick else 7)
    scenes, options = _scenes()
    ours, old = [], []
    for _ in range(rounds):
        with _cut_by_trimesh():
            seconds, before = _measured(scenes, options)
        old.append(seconds)
        seconds, after = _measured(scenes, options)
        ours.append(seconds)
        for a, b in zip(before, after):
            if not (np.array_equal(a.clearance_grid, b.clearance_grid) and np.array_equal(a.spaces, b.spaces)):
                raise AssertionError("the free space differs from trimesh's subdivision's")
    return [{"stage": "free space of the three demo interiors, CPU seconds (vs surface cells cut by trimesh's "
                      "subdivide_to_size, same run; grids equal)",
             "ours": statistics.median(ours), "baseline": statistics.median(old), "higher_is_better": False}]


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from run import print_table

    from demon_data.cli import OneLineErrorParser
    from demon_data.commands.common import count

    parser = OneLineErrorParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=count, default=7, help="interleaved rounds, the median kept (default 7)")
    print_table(measure(quick=False, rounds=parser.parse_args().rounds))
