"""One scene mesh and the queries on it: a ray caster and the exact clearance to the nearest surface.

Where a camera may stand is measured once per scene on a grid (:mod:`demon_data.blendswap.free_space`).
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np

from ..scenes import raycast

if TYPE_CHECKING:
    import trimesh


class SceneSpace:
    """Queries on one scene mesh (world coordinates, +z up)."""

    def __init__(self, mesh: trimesh.Trimesh):
        import trimesh  # where used: every command's parser imports this module (the writers' options)

        self.mesh = mesh
        self._proximity = trimesh.proximity.ProximityQuery(mesh)

    @functools.cached_property
    def caster(self):
        """The ray intersector (built where first cast: the free space needs only the triangles)."""
        return raycast.intersector(self.mesh)

    def clearance(self, points) -> np.ndarray:
        """Distance of each point ``[N, 3]`` to the nearest surface."""
        return self._proximity.on_surface(np.atleast_2d(np.asarray(points, float)))[1]
