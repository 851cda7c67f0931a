"""Random primitive meshes for Scenes11 (trimesh), in local coordinates with +z up.

Each function takes a numpy ``Generator`` and a characteristic ``size`` (scene units) and
returns a closed triangle mesh whose bounding box is centred on the origin.
"""

from __future__ import annotations

import numpy as np
import trimesh


def box(rng, size):
    return trimesh.creation.box(size * rng.uniform(0.3, 1.0, 3))


def sphere(rng, size):
    return trimesh.creation.icosphere(subdivisions=3, radius=size / 2)


def cylinder(rng, size):
    return trimesh.creation.cylinder(radius=size * rng.uniform(0.1, 0.4), height=size * rng.uniform(0.4, 1.0), sections=32)


def cone(rng, size):
    return _centred(trimesh.creation.cone(radius=size * rng.uniform(0.2, 0.5), height=size * rng.uniform(0.5, 1.0), sections=32))


def torus(rng, size):
    major = size * rng.uniform(0.25, 0.4)
    return trimesh.creation.torus(major_radius=major, minor_radius=major * rng.uniform(0.15, 0.5))


def extrusion(rng, size):
    """A random star-shaped polygon (fan-triangulated around its centre) extruded along z."""
    corners = int(rng.integers(3, 10))
    angles = np.linspace(0, 2 * np.pi, corners, endpoint=False) + rng.uniform(-0.3, 0.3, corners) * (2 * np.pi / corners)
    radii = size / 2 * rng.uniform(0.4, 1.0, corners)
    ring = np.stack([radii * np.cos(angles), radii * np.sin(angles)], 1)
    vertices = np.concatenate([[[0.0, 0.0]], ring])
    faces = np.array([[0, 1 + i, 1 + (i + 1) % corners] for i in range(corners)])
    mesh = trimesh.creation.extrude_triangulation(vertices, faces, height=size * rng.uniform(0.1, 0.8))
    return _centred(mesh)


def blob(rng, size):
    """An icosphere pushed in and out along its normals by a smooth random field."""
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    directions = rng.normal(size=(6, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    frequencies = rng.uniform(1.0, 4.0, 6)
    phases = rng.uniform(0, 2 * np.pi, 6)
    amplitudes = rng.uniform(0.05, 0.25, 6)
    unit = mesh.vertices
    field = (amplitudes * np.sin(unit @ directions.T * frequencies + phases)).sum(1)
    vertices = unit * (1 + field)[:, None] * size / 2
    return _centred(trimesh.Trimesh(vertices, mesh.faces, process=False))


def _centred(mesh):
    mesh.apply_translation(-mesh.bounds.mean(0))
    return mesh


#: name -> (generator, smooth shading)
SHAPES = {
    "box": (box, False),
    "sphere": (sphere, True),
    "cylinder": (cylinder, False),
    "cone": (cone, False),
    "torus": (torus, True),
    "extrusion": (extrusion, False),
    "blob": (blob, True),
}
