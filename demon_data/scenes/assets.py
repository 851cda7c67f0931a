"""Mesh assets from a directory: OBJ, PLY, GLB/glTF, STL or OFF files, ShapeNet included.

In ShapeNet's layout (``{synset}/{model}/models/model_normalized.obj``) only the
normalised models are used and each is named ``{synset}-{model}``; elsewhere every mesh
file counts and is named by its path. Meshes are centred on their bounding box, scaled to
a largest extent of 1 and turned z-up (ShapeNet and glTF are y-up; other files are taken
as z-up). Their own materials are ignored: Scenes11 assigns random ones.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import trimesh

from demon_data.errors import InputError

MESH_SUFFIXES = (".obj", ".ply", ".glb", ".gltf", ".stl", ".off")
SHAPENET_MODEL = "models/model_normalized.obj"
_Y_UP_TO_Z_UP = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])


@functools.lru_cache(maxsize=4)
def find_assets(directory) -> tuple[Path, ...]:
    """Sorted mesh files under ``directory`` (ShapeNet's normalised models where present).

    Cached per process: every scene of a worker draws from the same listing.
    """
    root = Path(directory)
    if not root.is_dir():
        raise InputError(f"{root}: --assets is not a directory")
    shapenet = sorted(root.glob(f"*/*/{SHAPENET_MODEL}")) or sorted(root.glob(f"*/{SHAPENET_MODEL}"))
    files = shapenet or sorted(p for p in root.rglob("*") if p.suffix.lower() in MESH_SUFFIXES and p.is_file())
    if not files:
        raise InputError(f"{root}: no mesh files ({', '.join(MESH_SUFFIXES)}) found")
    return tuple(files)


def asset_name(path: Path, root) -> str:
    relative = Path(path).relative_to(root)
    if relative.as_posix().endswith(SHAPENET_MODEL):
        return "-".join(relative.parts[:-2])
    return relative.with_suffix("").as_posix()


@functools.lru_cache(maxsize=64)
def load_asset(path: str) -> trimesh.Trimesh:
    """The normalised, z-up mesh of one asset file (cached per process)."""
    try:
        loaded = trimesh.load(path, force="mesh", skip_materials=True)
    except Exception as error:  # trimesh raises many types on malformed files
        raise InputError(f"{path}: cannot read mesh ({error})") from error
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InputError(f"{path}: no triangles")
    vertices = np.asarray(loaded.vertices, float)
    if path.endswith(SHAPENET_MODEL) or Path(path).suffix.lower() in (".glb", ".gltf"):
        vertices = vertices @ _Y_UP_TO_Z_UP.T
    low, high = vertices.min(0), vertices.max(0)
    extent = float((high - low).max())
    if not np.isfinite(extent) or extent <= 0:
        raise InputError(f"{path}: degenerate mesh")
    vertices = (vertices - (low + high) / 2) / extent
    return trimesh.Trimesh(vertices, np.asarray(loaded.faces), process=False)
