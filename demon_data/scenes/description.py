"""The scene description handed to the Blender backend (and to the ray caster).

Units are scene units (the Scenes11 sampler thinks of them as metres, but nothing is
calibrated). Poses follow docs/conventions.md (Cameras): cameras are OpenCV world-to-camera
``(R, t)``; objects carry an object-to-world 4x4 matrix applied to their local vertices.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import trimesh

#: Texture patterns the backend knows how to build (Blender texture nodes), plus a flat
#: colour ("plain"), an image file ("image", box-projected) and an asset's own texture
#: addressed by the mesh's UVs ("uv").
PATTERNS = ("noise", "voronoi", "checker", "wave", "brick", "magic", "plain", "image", "uv")


@dataclass
class Material:
    """A diffuse-ish surface: a texture pattern blending two colours (linear RGB in [0, 1])."""

    pattern: str
    color1: tuple[float, float, float]
    color2: tuple[float, float, float]
    scale: float = 1.0  # texture frequency in cycles per scene unit
    roughness: float = 0.8
    specular: float = 0.2  # Principled "Specular IOR Level"; 0 makes the surface Lambertian
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # texture-space shift, varies patterns
    image: str | None = None  # file for pattern "image"
    texture: np.ndarray | None = None  # pattern "uv": [H, W, 4] uint8 sRGB, top row first, times color1

    def __post_init__(self):
        if self.pattern not in PATTERNS:
            raise ValueError(f"unknown material pattern {self.pattern!r}; choose from {PATTERNS}")
        if self.pattern == "image" and not self.image:
            raise ValueError("material pattern 'image' needs an image file")
        if self.pattern == "uv" and self.texture is None:
            raise ValueError("material pattern 'uv' needs a texture")


@dataclass
class MeshObject:
    """A triangle mesh: local ``vertices [N, 3]``, ``faces [M, 3]``, object-to-world ``pose``."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))
    material: int = 0  # index into SceneDescription.materials
    smooth: bool = False
    uv: np.ndarray | None = None  # [N, 2] per-vertex texture coordinates (origin bottom left)
    face_materials: np.ndarray | None = None  # [M] per-face indices into SceneDescription.materials

    def material_indices(self) -> np.ndarray:
        """The material of every face, ``[M]``."""
        if self.face_materials is None:
            return np.full(len(self.faces), self.material)
        return np.asarray(self.face_materials)

    def world_vertices(self) -> np.ndarray:
        return self.vertices @ self.pose[:3, :3].T + self.pose[:3, 3]


@dataclass
class Sun:
    """A directional light; ``direction`` points from the scene towards the sun."""

    direction: tuple[float, float, float] = (0.3, 0.2, 0.9)
    strength: float = 3.0  # irradiance, W/m^2 in Blender's units
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    angle: float = 0.02  # angular diameter in radians (shadow softness)


@dataclass
class Lamp:
    """A point light (Blender watts) at ``position``, world coordinates."""

    position: tuple[float, float, float]
    energy: float
    radius: float = 0.1
    color: tuple[float, float, float] = (1.0, 0.9, 0.8)


@dataclass
class World:
    """A uniform sky at infinity: the background colour and how much light it casts."""

    color: tuple[float, float, float] = (0.45, 0.6, 0.85)
    strength: float = 0.8


@dataclass
class Camera:
    """A pinhole camera: OpenCV world-to-camera ``R [3, 3]``, ``t [3]``, intrinsics ``K`` in pixels."""

    R: np.ndarray
    t: np.ndarray
    K: np.ndarray
    width: int
    height: int

    @property
    def centre(self) -> np.ndarray:
        """The camera centre in world coordinates, ``-R^T t``."""
        return -np.asarray(self.R, np.float64).T @ np.asarray(self.t, np.float64)


@dataclass
class SceneDescription:
    """Everything the backend needs to build a scene; cameras are passed to the renderer separately."""

    name: str
    objects: list[MeshObject]
    materials: list[Material]
    sun: Sun = field(default_factory=Sun)
    world: World = field(default_factory=World)
    lamps: list[Lamp] = field(default_factory=list)  # point lights beside the sun (interiors)

    def world_mesh(self) -> trimesh.Trimesh:
        """All triangles in world coordinates as one mesh (the ray caster's view of the scene)."""
        import trimesh  # where used: the synth writer and every command's parser import this module and need no mesh

        vertices, faces, offset = [], [], 0
        for obj in self.objects:
            vertices.append(obj.world_vertices())
            faces.append(np.asarray(obj.faces) + offset)
            offset += len(obj.vertices)
        return trimesh.Trimesh(np.concatenate(vertices), np.concatenate(faces), process=False)

    def face_objects(self) -> np.ndarray:
        """For every triangle of :meth:`world_mesh`, the index of its object."""
        return np.repeat(np.arange(len(self.objects)), [len(o.faces) for o in self.objects])

    def summary(self) -> dict:
        """A small JSON-able record of the scene (for sample metadata)."""
        return {
            "name": self.name,
            "objects": [o.name for o in self.objects],
            "triangles": int(sum(len(o.faces) for o in self.objects)),
            "sun": asdict(self.sun),
            "world": asdict(self.world),
        }
