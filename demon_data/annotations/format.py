"""Scene annotations for ``render-blendswap``: where cameras may stand and what they look at.

One JSON file per scene (documented in ``annotations/README.md``, JSON Schema in
``annotations/schema.json``). Volumes are boxes standing upright in the scene (the scene's
+z is up), turned about the vertical by ``yaw_deg``: rooms and furniture are upright, and a
yaw is what a person can read off a top view and adjust by hand.

Loading checks every field and raises :class:`AnnotationError`, which names the file and the
field (``camera_volumes[1].size``), so a bad annotation is one clear line on the command line.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError

FORMAT = "demon-data-scene-annotation"
VERSION = 1


class AnnotationError(InputError):
    """An annotation that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class Box:
    """An upright box: ``center`` and edge lengths ``size`` in scene units, turned by ``yaw_deg`` about +z."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw_deg: float = 0.0
    name: str = ""

    @property
    def rotation(self) -> np.ndarray:
        """Box-to-world rotation (columns are the box axes in world coordinates)."""
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    @property
    def volume(self) -> float:
        return float(np.prod(self.size))

    def to_local(self, points) -> np.ndarray:
        """World points ``[N, 3]`` in box coordinates (origin at the centre, axes along the edges)."""
        return (np.asarray(points, float) - np.asarray(self.center)) @ self.rotation

    def to_world(self, local) -> np.ndarray:
        return np.asarray(local, float) @ self.rotation.T + np.asarray(self.center)

    def contains(self, points, margin: float = 0.0) -> np.ndarray:
        """Which points ``[N, 3]`` lie inside the box grown by ``margin`` on every side."""
        half = np.asarray(self.size) / 2 + margin
        return np.all(np.abs(self.to_local(np.atleast_2d(points))) <= half, axis=1)

    def sample(self, rng, count: int) -> np.ndarray:
        """``count`` points uniformly distributed in the box."""
        half = np.asarray(self.size) / 2
        return self.to_world(rng.uniform(-half, half, size=(count, 3)))

    def corners(self) -> np.ndarray:
        """The 8 corners ``[8, 3]`` in world coordinates."""
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        return self.to_world(signs * np.asarray(self.size) / 2)

    def to_json(self) -> dict:
        result = {"center": [round(v, 4) for v in self.center], "size": [round(v, 4) for v in self.size],
                  "yaw_deg": round(self.yaw_deg, 3)}
        if self.name:
            result["name"] = self.name
        return result


@dataclass(frozen=True)
class Overrides:
    """Per-scene changes to the command's defaults; ``None`` keeps the default."""

    noise_factor: float | None = None  # target noise half-width per unit of camera-target distance
    pairs: int | None = None  # pairs of this scene when the run gives no --n
    exposure: float | None = None  # exposure in stops (Cycles' film exposure 2**exposure)
    light_scale: float | None = None  # multiplies the energy of every lamp
    world_scale: float | None = None  # multiplies the strength of the world (sky) light

    def to_json(self) -> dict:
        return {key: value for key, value in self.__dict__.items() if value is not None}


@dataclass(frozen=True)
class Framing:
    """Views must share ``min_shared`` of their pixels with what one of the scene's ``cameras``
    (names in the .blend, the active one first) sees (:mod:`demon_data.blendswap.framing`)."""

    cameras: tuple[str, ...]
    min_shared: float

    def to_json(self) -> dict:
        return {"cameras": list(self.cameras), "min_shared": round(self.min_shared, 4)}


@dataclass(frozen=True)
class Annotation:
    """Everything ``render-blendswap`` needs to know about one scene besides the scene itself."""

    scene_file: str  # relative to the scene directory
    sha256: str | None  # of the scene file's bytes; None only in templates
    metres_per_unit: float | None  # None: unknown scale (samples say metric_scale false)
    camera_volumes: tuple[Box, ...]
    look_at_volumes: tuple[Box, ...]
    exclusion_volumes: tuple[Box, ...] = ()
    overrides: Overrides = field(default_factory=Overrides)
    name: str = ""  # the scene's name in sample keys; defaults to the file's stem
    notes: str = ""
    framing: Framing | None = None  # None: no criterion from the scene's cameras

    @property
    def scene_name(self) -> str:
        return self.name or Path(self.scene_file).stem

    def to_json(self) -> dict:
        result = {
            "format": FORMAT,
            "version": VERSION,
            "name": self.scene_name,
            "scene": {"file": self.scene_file, "sha256": self.sha256, "metres_per_unit": self.metres_per_unit},
            "camera_volumes": [box.to_json() for box in self.camera_volumes],
            "look_at_volumes": [box.to_json() for box in self.look_at_volumes],
            "exclusion_volumes": [box.to_json() for box in self.exclusion_volumes],
            "overrides": self.overrides.to_json(),
        }
        if self.framing is not None:
            result["framing"] = self.framing.to_json()
        if self.notes:
            result["notes"] = self.notes
        return result

    def dumps(self) -> str:
        """Indented JSON with each vector on one line (easy to read and edit by hand)."""
        text = json.dumps(self.to_json(), indent=2)
        return re.sub(r"\[\s+([-0-9.e,\s]+?)\s+\]", lambda m: "[" + re.sub(r",\s+", ", ", m[1]) + "]", text) + "\n"




def load_annotation(path) -> Annotation:
    """Read and validate one annotation file; :class:`AnnotationError` names file and field."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise AnnotationError(f"{path}: no such annotation file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise AnnotationError(f"{path}: cannot read: {error}") from None
    except json.JSONDecodeError as error:
        raise AnnotationError(f"{path}: not JSON: {error}") from None
    return parse_annotation(data, str(path))


def parse_annotation(data, origin: str = "<annotation>") -> Annotation:
    """Validate a decoded annotation (``origin`` names it in errors)."""
    return _Parser(origin).annotation(data)


class _Parser:
    def __init__(self, origin: str):
        self.origin = origin

    def fail(self, where: str, message: str):
        raise AnnotationError(f"{self.origin}: {where}: {message}")

    def mapping(self, value, where, required, optional=()):
        if not isinstance(value, dict):
            self.fail(where, f"must be an object, not {type(value).__name__}")
        for key in required:
            if key not in value:
                self.fail(f"{where}.{key}" if where != "(top level)" else key, "missing")
        unknown = sorted(set(value) - set(required) - set(optional))
        if unknown:
            self.fail(where, f"unknown field {unknown[0]!r} (allowed: {', '.join(sorted((*required, *optional)))})")
        return value

    def number(self, value, where, positive=False, allow_none=False):
        if value is None and allow_none:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.fail(where, f"must be a finite number, not {value!r}")
        if positive and value <= 0:
            self.fail(where, f"must be > 0, not {value!r}")
        return float(value)

    def vector(self, value, where, positive=False):
        if not isinstance(value, list) or len(value) != 3:
            self.fail(where, f"must be a list of 3 numbers, not {value!r}")
        return tuple(self.number(v, f"{where}[{i}]", positive) for i, v in enumerate(value))

    def string(self, value, where):
        if not isinstance(value, str):
            self.fail(where, f"must be a string, not {value!r}")
        return value

    def box(self, value, where) -> Box:
        self.mapping(value, where, ("center", "size"), ("yaw_deg", "name"))
        return Box(
            self.vector(value["center"], f"{where}.center"),
            self.vector(value["size"], f"{where}.size", positive=True),
            self.number(value.get("yaw_deg", 0.0), f"{where}.yaw_deg"),
            self.string(value.get("name", ""), f"{where}.name"),
        )

    def boxes(self, data, key, required) -> tuple[Box, ...]:
        value = data.get(key, [])
        if not isinstance(value, list):
            self.fail(key, "must be a list of boxes")
        if required and not value:
            self.fail(key, "needs at least one box")
        return tuple(self.box(item, f"{key}[{i}]") for i, item in enumerate(value))

    def scene(self, value):
        self.mapping(value, "scene", ("file", "sha256"), ("metres_per_unit",))
        file = self.string(value["file"], "scene.file")
        if not file or Path(file).is_absolute() or ".." in Path(file).parts:
            self.fail("scene.file", f"must be a path relative to the scene directory, not {file!r}")
        sha = value["sha256"]
        if sha is not None and (not isinstance(sha, str) or len(sha) != 64 or any(c not in "0123456789abcdef" for c in sha)):
            self.fail("scene.sha256", f"must be 64 lower-case hex digits (or null in a template), not {sha!r}")
        unit = self.number(value.get("metres_per_unit"), "scene.metres_per_unit", positive=True, allow_none=True)
        return file, sha, unit

    def overrides(self, value) -> Overrides:
        names = tuple(Overrides.__dataclass_fields__)
        self.mapping(value, "overrides", (), names)
        result = {}
        for key, item in value.items():
            where = f"overrides.{key}"
            if key == "pairs":
                if isinstance(item, bool) or not isinstance(item, int) or item < 1:
                    self.fail(where, f"must be a whole number >= 1, not {item!r}")
                result[key] = item
            elif key == "exposure":
                result[key] = self.number(item, where)
            else:
                result[key] = self.number(item, where, positive=key != "noise_factor")
                if key == "noise_factor" and item < 0:
                    self.fail(where, f"must be >= 0, not {item!r}")
        return Overrides(**result)

    def framing(self, value) -> Framing | None:
        if value is None:
            return None
        self.mapping(value, "framing", ("cameras", "min_shared"))
        cameras = value["cameras"]
        if not isinstance(cameras, list) or not cameras:
            self.fail("framing.cameras", f"must be a list of one or more camera names, not {cameras!r}")
        names = tuple(self.string(name, f"framing.cameras[{i}]") for i, name in enumerate(cameras))
        shared = self.number(value["min_shared"], "framing.min_shared")
        if not 0 <= shared <= 1:
            self.fail("framing.min_shared", f"must be between 0 and 1, not {shared!r}")
        return Framing(names, shared)

    def annotation(self, data) -> Annotation:
        self.mapping(data, "(top level)", ("format", "version", "scene", "camera_volumes", "look_at_volumes"),
                     ("name", "exclusion_volumes", "overrides", "notes", "framing"))
        if data["format"] != FORMAT:
            self.fail("format", f"must be {FORMAT!r}, not {data['format']!r}")
        if data["version"] != VERSION:
            self.fail("version", f"this version of demon-data reads version {VERSION}, not {data['version']!r}")
        file, sha, unit = self.scene(data["scene"])
        return Annotation(
            scene_file=file,
            sha256=sha,
            metres_per_unit=unit,
            camera_volumes=self.boxes(data, "camera_volumes", required=True),
            look_at_volumes=self.boxes(data, "look_at_volumes", required=True),
            exclusion_volumes=self.boxes(data, "exclusion_volumes", required=False),
            overrides=self.overrides(data.get("overrides", {})),
            name=self.string(data.get("name", ""), "name"),
            notes=self.string(data.get("notes", ""), "notes"),
            framing=self.framing(data.get("framing")),
        )


def find_annotations(directory) -> list[Path]:
    """The annotation files (``*.json``) directly in ``directory``, sorted."""
    root = Path(directory)
    if not root.is_dir():
        raise InputError(f"{root}: annotation directory not found")
    files = sorted(p for p in root.glob("*.json") if p.is_file())
    if not files:
        raise InputError(f"{root}: no annotation files (*.json)")
    return files
