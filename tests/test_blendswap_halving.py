"""The free space's surface points (demon_data/blendswap/halving.py) against trimesh's own
subdivision, which cuts a mesh by the same rules with its edges shared."""

import numpy as np
import pytest
import trimesh

from demon_data.blendswap.halving import halved_points


def _points(points) -> set:
    return {tuple(row) for row in np.concatenate(list(points))}


def _soup(seed: int):
    rng = np.random.default_rng(seed)
    box = trimesh.creation.box((2.0, 1.5, 1.2))  # a room's walls: long edges, shared
    strip = np.array([[0, 0, 0], [4.0, 0.0, 0.0], [4.0, 0.02, 0.0]])  # a thin strip: one or two long edges
    loose = rng.uniform(-3, 3, (30, 3, 3))  # a triangle soup of every shape
    triangles = np.concatenate([box.vertices[box.faces], strip[None], loose])
    vertices = triangles.reshape(-1, 3)
    return np.concatenate([vertices, rng.uniform(-1, 1, (3, 3))]), np.arange(len(vertices)).reshape(-1, 3)


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("max_edge", [pytest.param(0.1, marks=pytest.mark.slow), 0.4])
def test_the_points_are_those_of_trimesh_subdivision(seed, max_edge):
    vertices, faces = _soup(seed)
    shared = trimesh.Trimesh(vertices, faces, process=False)
    shared.merge_vertices()  # trimesh halves an edge two faces share once
    expected, _ = trimesh.remesh.subdivide_to_size(shared.vertices, shared.faces, max_edge=max_edge, max_iter=40)
    unshared, _ = trimesh.remesh.subdivide_to_size(vertices, faces, max_edge=max_edge, max_iter=40)
    ours = _points(halved_points(vertices, faces, max_edge))
    assert ours == {tuple(row) for row in unshared}
    assert _points(halved_points(shared.vertices, shared.faces, max_edge)) == {tuple(row) for row in expected}
    assert len(ours) > 10 * len(vertices)  # cut, not left as it was


def test_every_edge_of_the_result_is_short():
    """Every point of a cut triangle lies within max_edge of another one."""
    vertices, faces = _soup(2)
    vertices = vertices[:faces.max() + 1]  # every vertex a triangle's corner
    points = np.concatenate(list(halved_points(vertices, faces, 0.2)))
    from scipy.spatial import cKDTree

    distances, _ = cKDTree(points).query(points, k=2)
    assert distances[:, 1].max() <= 0.2
