"""Free space of a scene's triangles: clearance to the nearest surface and "inside geometry".

A point is inside geometry when most rays from it first hit the back of a triangle (the
inside of a closed object, or the outside of a room's walls). This works on the triangle
soups of real scenes, which are rarely watertight, where an inside/outside test by
winding numbers does not.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..scenes import raycast

if TYPE_CHECKING:
    import trimesh


def _directions() -> np.ndarray:
    """26 unit directions: to the faces, edges and corners of a cube."""
    grid = np.array([[x, y, z] for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1) if (x, y, z) != (0, 0, 0)], float)
    return grid / np.linalg.norm(grid, axis=1, keepdims=True)


class SceneSpace:
    """Queries on one scene mesh (world coordinates, +z up)."""

    def __init__(self, mesh: trimesh.Trimesh):
        import trimesh  # where used: every command's parser imports this module (the writers' options)

        self.mesh = mesh
        self.caster = raycast.intersector(mesh)
        self._proximity = trimesh.proximity.ProximityQuery(mesh)
        self._directions = _directions()

    def clearance(self, points) -> np.ndarray:
        """Distance of each point ``[N, 3]`` to the nearest surface."""
        return self._proximity.on_surface(np.atleast_2d(np.asarray(points, float)))[1]

    def back_facing(self, points) -> np.ndarray:
        """Share of the rays from each point whose first hit is a back face (rays that escape count as not)."""
        points = np.atleast_2d(np.asarray(points, float))
        origins = np.repeat(points, len(self._directions), axis=0)
        directions = np.tile(self._directions, (len(points), 1))
        _, rays, triangles = self.caster.intersects_location(origins, directions, multiple_hits=False)
        back = np.zeros(len(origins))
        back[rays] = (self.mesh.face_normals[triangles] * directions[rays]).sum(1) > 0
        return back.reshape(len(points), -1).mean(1)

    def inside(self, points, threshold: float = 0.5) -> np.ndarray:
        return self.back_facing(points) > threshold

    def free(self, points, clearance: float) -> np.ndarray:
        """Points that are neither inside geometry nor closer than ``clearance`` to a surface."""
        points = np.atleast_2d(np.asarray(points, float))
        return ~self.inside(points) & (self.clearance(points) >= clearance)
