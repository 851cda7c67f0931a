"""Random Scenes11-style scenes: textured primitives and assets on a ground plane under a sun.

DeMoN's Scenes11 (paper, supplementary) put "randomly generated geometry and objects
from ShapeNet" on "a ground plane which makes the scenes look like outdoor scenes".
Every distribution here is a field of :class:`Scenes11SceneOptions`, recorded with each sample.
"""

from __future__ import annotations

import colorsys
import functools
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from demon_data.errors import InputError
from demon_data.setting_fields import FRACTION, NON_NEGATIVE, POSITIVE, check_min_max, limited

from .description import Material, MeshObject, SceneDescription, Sun, World

if TYPE_CHECKING:
    import trimesh

#: Degrees above the horizon.
SUN_ELEVATION = {"minimum": 0, "maximum": 90}
PROCEDURAL_PATTERNS = ("noise", "voronoi", "checker", "wave", "brick", "magic")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")


@dataclass
class Scenes11SceneOptions:
    """The scene distributions; the limits are those of their options (objects are needed:
    camera 1 looks at one)."""

    objects_min: int = limited(8, {"minimum": 1})
    objects_max: int = limited(20, {"minimum": 1})
    layout_radius: float = limited(5.0, POSITIVE)  # objects are placed uniformly in a disc of this radius
    size_median: float = limited(1.0, POSITIVE)  # log-normal object size (largest extent, scene units)
    size_sigma: float = limited(0.5, NON_NEGATIVE)
    floating_fraction: float = limited(0.3, FRACTION)
    float_height_min: float = limited(0.3, NON_NEGATIVE)
    float_height_max: float = limited(3.0, NON_NEGATIVE)
    asset_fraction: float = limited(0.5, FRACTION)  # share of objects drawn from --assets, when given
    ground_size: float = limited(200.0, POSITIVE)
    ground_texture_scale_max: float = limited(2.0, POSITIVE)  # the ground is seen at grazing angles: coarser
    texture_scale_min: float = limited(0.5, POSITIVE)  # texture frequency, log-uniform, cycles per unit
    texture_scale_max: float = limited(8.0, POSITIVE)
    image_fraction: float = limited(0.7, FRACTION)  # share of materials using --textures images, when given
    roughness_min: float = limited(0.4, FRACTION)
    specular_max: float = limited(0.4, FRACTION)
    sun_elevation_min: float = limited(20.0, SUN_ELEVATION)  # degrees
    sun_elevation_max: float = limited(80.0, SUN_ELEVATION)
    sun_strength_min: float = limited(2.0, NON_NEGATIVE)
    sun_strength_max: float = limited(5.0, NON_NEGATIVE)
    sky_strength_min: float = limited(0.3, NON_NEGATIVE)
    sky_strength_max: float = limited(1.0, NON_NEGATIVE)

    def __post_init__(self):
        check_min_max(self)


@functools.lru_cache(maxsize=4)
def find_textures(directory) -> tuple[Path, ...]:
    """Sorted image files under ``directory`` (cached per process)."""
    root = Path(directory)
    if not root.is_dir():
        raise InputError(f"{root}: --textures is not a directory")
    files = sorted(p for p in root.rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
    if not files:
        raise InputError(f"{root}: no image files ({', '.join(IMAGE_SUFFIXES)}) found")
    return tuple(files)


def check_textures(files) -> None:
    """Decode every texture once, so that a broken file stops the run with its name.

    (Blender would otherwise render it as a placeholder and carry on.)
    """
    from PIL import Image

    for path in files:
        try:
            with Image.open(path) as image:
                image.load()
        except Exception as error:  # Pillow raises several types for broken files
            raise InputError(f"{path}: cannot decode texture image ({error})") from error


def _colour(rng) -> tuple[float, float, float]:
    """A random colour, uniform in HSV, converted from sRGB to linear."""
    rgb = np.array(colorsys.hsv_to_rgb(rng.uniform(), rng.uniform(0.1, 0.9), rng.uniform(0.15, 0.95)))
    linear = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    return tuple(float(v) for v in linear)


def sample_material(rng, options: Scenes11SceneOptions, textures=(), scale_max=None) -> Material:
    high = options.texture_scale_max if scale_max is None else scale_max
    scale = float(np.exp(rng.uniform(np.log(options.texture_scale_min), np.log(high))))
    common = dict(
        color1=_colour(rng),
        color2=_colour(rng),
        scale=scale,
        roughness=float(rng.uniform(options.roughness_min, 1.0)),
        specular=float(rng.uniform(0.0, options.specular_max)),
        offset=tuple(float(v) for v in rng.uniform(0, 100, 3)),
    )
    if textures and rng.uniform() < options.image_fraction:
        image = str(textures[int(rng.integers(len(textures)))])
        return Material("image", image=image, **{**common, "scale": scale / 4})
    return Material(PROCEDURAL_PATTERNS[int(rng.integers(len(PROCEDURAL_PATTERNS)))], **common)


def _rotation(rng, floating: bool) -> np.ndarray:
    """A random 4x4 rotation: any orientation when floating, a turn about z when resting."""
    import trimesh  # trimesh, the shapes and assets where used: every command's parser imports this module

    if floating:
        return trimesh.transformations.random_rotation_matrix(rng.uniform(size=3))
    return trimesh.transformations.rotation_matrix(rng.uniform(0, 2 * np.pi), [0, 0, 1])


def _place(rng, mesh: trimesh.Trimesh, options: Scenes11SceneOptions, floating: bool) -> np.ndarray:
    """Object-to-world pose: random rotation, random spot in the disc, resting or floating."""
    pose = _rotation(rng, floating)
    rotated = mesh.vertices @ pose[:3, :3].T
    radius = options.layout_radius * np.sqrt(rng.uniform())
    angle = rng.uniform(0, 2 * np.pi)
    lift = rng.uniform(options.float_height_min, options.float_height_max) if floating else 0.0
    pose[:3, 3] = [radius * np.cos(angle), radius * np.sin(angle), lift - rotated[:, 2].min()]
    return pose


def _ground(options: Scenes11SceneOptions) -> MeshObject:
    h = options.ground_size / 2
    vertices = np.array([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]])
    return MeshObject("ground", vertices, np.array([[0, 1, 2], [0, 2, 3]]), material=0)


def sample_scene(rng, options: Scenes11SceneOptions, name: str, assets=(), asset_root=None, textures=(),
                 skipped: Counter | None = None) -> SceneDescription:
    """One random scene; ``assets`` (mesh files under ``asset_root``) and ``textures`` are optional.

    An asset that cannot be loaded is replaced by a random primitive and counted in
    ``skipped`` (``assets_skipped``); without ``skipped`` its error is raised.
    """
    from .assets import asset_name
    from .shapes import SHAPES

    materials = [sample_material(rng, options, textures, options.ground_texture_scale_max)]
    objects = [_ground(options)]
    count = int(rng.integers(options.objects_min, options.objects_max + 1))
    shape_names = list(SHAPES)
    for index in range(count):
        size = float(options.size_median * np.exp(rng.normal(0, options.size_sigma)))
        smooth, asset = False, None
        if assets and rng.uniform() < options.asset_fraction:
            path = assets[int(rng.integers(len(assets)))]
            asset = _load_or_skip(path, skipped)
        if asset is not None:
            mesh = asset.mesh.copy()
            mesh.apply_scale(size)
            label = asset_name(path, asset_root) if asset_root else Path(path).stem
        else:
            label = shape_names[int(rng.integers(len(shape_names)))]
            make, smooth = SHAPES[label]
            mesh = make(rng, size)
        floating = bool(rng.uniform() < options.floating_fraction)
        pose = _place(rng, mesh, options, floating)
        materials.append(sample_material(rng, options, textures))
        obj = MeshObject(f"{index:02d}-{label}", np.asarray(mesh.vertices), np.asarray(mesh.faces), pose,
                         len(materials) - 1, smooth)
        if asset is not None and asset.materials:
            obj.uv, obj.face_materials = asset.uv, len(materials) + asset.face_materials
            materials.extend(_asset_material(m) for m in asset.materials)
        objects.append(obj)
    return SceneDescription(name, objects, materials, _sun(rng, options), _world(rng, options))


#: Assets that failed to load in this process, with their error: each is read and reported once.
_BROKEN_ASSETS: dict[str, InputError] = {}


def _load_or_skip(path, skipped: Counter | None):
    from .assets import load_asset

    path = str(path)
    if path not in _BROKEN_ASSETS:
        try:
            return load_asset(path)
        except InputError as error:
            _BROKEN_ASSETS[path] = error
            print(f"skipped asset: {error}", file=sys.stderr)
    if skipped is None:
        raise _BROKEN_ASSETS[path]
    skipped["assets_skipped"] += 1
    return None


def _asset_material(material) -> Material:
    """An asset's own material (:class:`~demon_data.scenes.assets.AssetMaterial`) for the backend."""
    colour = tuple(material.factor[:3])
    if material.texture is None:
        return Material("plain", colour, colour, roughness=0.7, specular=0.3)
    return Material("uv", colour, colour, roughness=0.7, specular=0.3, texture=material.texture)


def _sun(rng, options: Scenes11SceneOptions) -> Sun:
    elevation = np.radians(rng.uniform(options.sun_elevation_min, options.sun_elevation_max))
    azimuth = rng.uniform(0, 2 * np.pi)
    direction = (np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation))
    warmth = rng.uniform(0.0, 0.15)
    return Sun(
        direction=tuple(float(v) for v in direction),
        strength=float(rng.uniform(options.sun_strength_min, options.sun_strength_max)),
        color=(1.0, float(1 - warmth / 2), float(1 - warmth)),
    )


def _world(rng, options: Scenes11SceneOptions) -> World:
    hue = rng.uniform(0.52, 0.65)
    rgb = colorsys.hsv_to_rgb(hue, rng.uniform(0.2, 0.6), rng.uniform(0.6, 1.0))
    return World(tuple(float(v) for v in rgb), float(rng.uniform(options.sky_strength_min, options.sky_strength_max)))
