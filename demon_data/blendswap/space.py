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


def scene_meshes(renderer, opened) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """``(what camera rays meet, what stops a camera)`` of a scene ``renderer`` opened (``opened``:
    :class:`~demon_data.scenes.renderer.OpenedFile`), as ``annotate``, its checks and the sampler all take
    them. Camera rays pass window panes and the back faces of culled materials. A camera is stopped by
    the panes, and, where the scene has panes, not by the culled faces (EEVEE's black box around a room
    with windows, which its author's camera stands behind); where it has none, the culled faces are the
    scene's walls (a room built of one-sided walls seen from inside)."""
    state, culled = opened.state, opened.see_through - opened.panes
    rays = renderer.triangles(state, opened.panes, culled)
    if not opened.panes:
        return rays, rays
    return rays, renderer.triangles(state, culled)
