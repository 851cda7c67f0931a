"""Mesh assets from a directory, with their own materials where they have them.

Recognised layouts (``docs/assets.md`` says how to get them):

- ShapeNetCore v2: ``{synset}/{model}/models/model_normalized.obj`` (y-up);
- ShapeNetCore v1: ``{synset}/{model}/model.obj`` (y-up);
- Google Scanned Objects: ``{name}/meshes/model.obj`` with ``materials/textures/texture.png``
  (z-up);
- pybullet's ``pybullet_data`` (``--assets pybullet``): its 1000 ``random_urdfs`` meshes and
  the textured :data:`PYBULLET_TEXTURED` models (z-up);
- anything else: every OBJ, PLY, GLB/glTF, STL or OFF file, named by its path (glTF is
  y-up, the others are taken as z-up); a folder of GLB files (Objaverse) is this case.

ShapeNet models are named ``{synset}-{model}``, Scanned Objects by their folder. Meshes are
centred on their bounding box, scaled to a largest extent of 1 and turned z-up. An asset
keeps its own materials when its file gives it any (an OBJ's MTL with its ``map_Kd`` image
textures, glTF's base colour factor and texture) and falls back to Scenes11's random ones
otherwise. Textures are kept at most :data:`MAX_TEXTURE_SIZE` pixels on a side: objects
cover a small part of a 256 x 192 view, and a worker caches many assets.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from PIL import Image

from demon_data.errors import InputError

MESH_SUFFIXES = (".obj", ".ply", ".glb", ".gltf", ".stl", ".off")
SHAPENET_V2_MODEL = "models/model_normalized.obj"
SHAPENET_V1_MODEL = "model.obj"
SCANNED_OBJECTS_MODEL = "meshes/model.obj"
MAX_TEXTURE_SIZE = 512
#: The textured models of pybullet's data folder used besides its 1000 ``random_urdfs``.
PYBULLET_TEXTURED = ("duck.obj", "cube.obj", "soccerball.obj", "textured_sphere_smooth.obj")
_Y_UP_TO_Z_UP = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])


@dataclass(frozen=True)
class AssetMaterial:
    """An asset's own surface: a linear-RGB colour factor and an optional sRGB texture.

    ``texture`` is ``[H, W, 4]`` uint8, first row at the top, addressed by the mesh's UVs
    (origin at the bottom left, as in OBJ); the colour is ``texture * factor`` (glTF) or the
    texture alone (OBJ, as Blender's importer does).
    """

    factor: tuple[float, float, float, float]
    texture: np.ndarray | None = None


@dataclass(frozen=True)
class Asset:
    """A normalised z-up mesh, its per-vertex ``uv [N, 2]`` (None without textures), and
    for every face the index of its material in ``materials`` (empty: no own materials)."""

    mesh: trimesh.Trimesh
    uv: np.ndarray | None
    face_materials: np.ndarray
    materials: tuple[AssetMaterial, ...]


def pybullet_folder() -> str:
    """The ``pybullet_data`` folder of the installed pybullet package (``--assets pybullet``)."""
    try:
        import pybullet_data
    except ImportError as error:
        raise InputError("--assets pybullet needs pybullet (pip install 'demon-data[pybullet]')") from error
    return pybullet_data.getDataPath()


def _layout(root: Path) -> tuple[str, list[Path]]:
    if (root / "random_urdfs").is_dir() and (root / PYBULLET_TEXTURED[0]).is_file():
        files = sorted(root.glob("random_urdfs/*/*.obj")) + [root / name for name in PYBULLET_TEXTURED]
        return "pybullet", [p for p in files if p.is_file()]
    for name, pattern in (("shapenet-v2", f"*/*/{SHAPENET_V2_MODEL}"), ("shapenet-v2", f"*/{SHAPENET_V2_MODEL}"),
                          ("scanned-objects", f"*/{SCANNED_OBJECTS_MODEL}"),
                          ("shapenet-v1", f"*/*/{SHAPENET_V1_MODEL}")):
        files = sorted(root.glob(pattern))
        if files:
            return name, files
    return "files", sorted(p for p in root.rglob("*") if p.suffix.lower() in MESH_SUFFIXES and p.is_file())


@functools.lru_cache(maxsize=4)
def find_assets(directory) -> tuple[Path, ...]:
    """Sorted mesh files under ``directory`` in the first layout that matches.

    Cached per process: every scene of a worker draws from the same listing.
    """
    root = Path(directory)
    if not root.is_dir():
        raise InputError(f"{root}: --assets is not a directory")
    files = _layout(root)[1]
    if not files:
        raise InputError(f"{root}: no mesh files ({', '.join(MESH_SUFFIXES)}) found")
    return tuple(files)


def check_some_load(files, tries: int = 20) -> None:
    """Raise the first file's error when none of the first ``tries`` files loads.

    A few broken files in a large collection are skipped during rendering; a folder where
    nothing loads is a wrong folder, reported before any work starts.
    """
    first = None
    for path in files[:tries]:
        try:
            load_asset(str(path))
            return
        except InputError as error:
            first = first or error
    raise first


def _model_folder(path: Path) -> tuple[Path, bool]:
    """The folder holding one model's files, and whether its mesh is y-up."""
    posix = path.as_posix()
    if posix.endswith("/" + SHAPENET_V2_MODEL):
        return path.parents[1], True
    if posix.endswith("/" + SCANNED_OBJECTS_MODEL):
        return path.parents[1], False
    if path.name == SHAPENET_V1_MODEL and path.parent.parent.name.isdigit():
        return path.parent, True  # {synset}/{model}/model.obj, synsets are numeric ids
    return path.parent, path.suffix.lower() in (".glb", ".gltf")


def asset_name(path: Path, root) -> str:
    relative = Path(path).relative_to(root)
    posix = relative.as_posix()
    if posix.endswith(SHAPENET_V2_MODEL) and len(relative.parts) > 2:
        return "-".join(relative.parts[:-2])
    if posix.endswith(SCANNED_OBJECTS_MODEL) and len(relative.parts) > 2:
        return relative.parts[-3]
    if relative.name == SHAPENET_V1_MODEL and len(relative.parts) == 3 and relative.parts[0].isdigit():
        return "-".join(relative.parts[:2])
    return relative.with_suffix("").as_posix()


class _TextureFiles(trimesh.resolvers.Resolver):
    """Finds the files a mesh refers to inside its model folder, also where the layout moved
    them (ShapeNet's ``images/``, Scanned Objects' ``materials/textures/``); nothing outside."""

    def __init__(self, mesh_file: Path, model_folder: Path):
        self.root = model_folder.resolve()
        self.folders = (mesh_file.parent, model_folder, model_folder / "images", model_folder / "materials" / "textures")

    def get(self, key):
        name = str(key).strip().replace("\\", "/")
        for folder in self.folders:
            for candidate in (folder / name, folder / Path(name).name):
                path = candidate.resolve()
                if path.is_relative_to(self.root) and path.is_file():
                    return path.read_bytes()
        raise FileNotFoundError(name)

    def write(self, name, data):
        raise PermissionError("assets are read-only")

    def namespaced(self, namespace):
        return self

    def keys(self):
        return (str(p.relative_to(self.root)) for p in self.root.rglob("*") if p.is_file())


def _texture(image) -> np.ndarray | None:
    if image is None:
        return None
    image = image.convert("RGBA")
    if max(image.size) > MAX_TEXTURE_SIZE:
        image.thumbnail((MAX_TEXTURE_SIZE, MAX_TEXTURE_SIZE), Image.Resampling.LANCZOS)
    return np.asarray(image, np.uint8).copy()


def _own_material(visual) -> AssetMaterial | None:
    """The material of one part of a loaded asset, or None where the file gives none."""
    material = getattr(visual, "material", None)
    if material is None:
        return None
    if isinstance(material, trimesh.visual.material.PBRMaterial):
        factor = material.baseColorFactor  # linear, stored by trimesh as 0-255
        rgba = np.ones(4) if factor is None else np.asarray(factor, float) / 255.0
        return AssetMaterial(tuple(float(v) for v in rgba), _texture(material.baseColorTexture))
    image = getattr(material, "image", None)
    if image is not None:
        return AssetMaterial((1.0, 1.0, 1.0, 1.0), _texture(image))
    diffuse = np.asarray(getattr(material, "diffuse", [204, 204, 204, 255]), float) / 255.0  # Kd, taken as linear
    return AssetMaterial((*(float(v) for v in diffuse[:3]), 1.0))


def _parts(path: Path, model_folder: Path) -> list[trimesh.Trimesh]:
    try:
        loaded = trimesh.load(str(path), force="scene", resolver=_TextureFiles(path, model_folder))
        parts = [g for g in loaded.dump(concatenate=False) if isinstance(g, trimesh.Trimesh) and len(g.faces)]
    except Exception as error:  # trimesh raises many types on malformed files
        raise InputError(f"{path}: cannot read mesh ({type(error).__name__}: {error})") from error
    if not parts:
        raise InputError(f"{path}: no triangles")
    return parts


@functools.lru_cache(maxsize=64)
def load_asset(path: str) -> Asset:
    """The normalised, z-up asset of one mesh file with its own materials (cached per process).

    Raises :class:`InputError` naming the file when it cannot be read or has no usable triangles.
    """
    file = Path(path)
    folder, y_up = _model_folder(file)
    parts = _parts(file, folder)
    materials = [_own_material(part.visual) for part in parts]
    textured = any(m is not None and m.texture is not None for m in materials)
    vertices = np.concatenate([np.asarray(p.vertices, float) for p in parts])
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
    faces = np.concatenate([np.asarray(p.faces) + o for p, o in zip(parts, offsets)])
    if y_up:
        vertices = vertices @ _Y_UP_TO_Z_UP.T
    low, high = vertices.min(0), vertices.max(0)
    extent = float((high - low).max())
    if not np.isfinite(vertices).all() or not np.isfinite(extent) or extent <= 0:
        raise InputError(f"{path}: degenerate mesh")
    mesh = trimesh.Trimesh((vertices - (low + high) / 2) / extent, faces, process=False)
    if all(m is None for m in materials):
        return Asset(mesh, None, np.zeros(len(faces), np.int64), ())
    fallback = AssetMaterial((0.8, 0.8, 0.8, 1.0))
    uv = None
    if textured:
        uv = np.concatenate([_uv(p) for p in parts])
    face_materials = np.repeat(np.arange(len(parts)), [len(p.faces) for p in parts])
    return Asset(mesh, uv, face_materials, tuple(m or fallback for m in materials))


def _uv(part: trimesh.Trimesh) -> np.ndarray:
    uv = getattr(part.visual, "uv", None)
    if uv is None or len(uv) != len(part.vertices):
        return np.zeros((len(part.vertices), 2))
    return np.nan_to_num(np.asarray(uv, float))
