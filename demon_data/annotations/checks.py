"""An annotation against its scene: the file, its sha256, and the volumes against the geometry."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..hashing import sha256_of
from .format import Annotation

#: Volumes may reach this many of the scene's diagonals beyond its bounding box: a camera may frame a
#: set from outside it, a box thousands of units off is a mistake (a unit, a sign).
BOUNDS_TOLERANCE = 1.0
#: Points drawn per camera volume to find its free space.
FREE_PROBES = 64


@dataclass(frozen=True)
class Problem:
    reason: str  # a short identifier, used as a counter name in multi-scene runs
    message: str  # one line naming the file and the field


def file_problems(annotation: Annotation, origin: str, scene_dir) -> list[Problem]:
    """The scene file exists, looks like a .blend and has the annotated sha256."""
    path = Path(scene_dir) / annotation.scene_file
    if not path.is_file():
        return [Problem("missing_scene", f"{origin}: scene.file: {path} not found")]
    if annotation.sha256 is None:
        return [Problem("no_sha256", f"{origin}: scene.sha256: not set (a template); put `sha256sum {path}` there")]
    if not looks_like_blend(path):
        return [Problem("unreadable_blend", f"{path}: not a .blend file (named by {origin})")]
    actual = sha256_of(path)
    if actual != annotation.sha256:
        return [Problem("sha256_mismatch", f"{origin}: scene.sha256: {path} has sha256 {actual}, "
                                           f"the annotation says {annotation.sha256}")]
    return []


def looks_like_blend(path) -> bool:
    """A .blend starts with ``BLENDER``, or is gzip or zstd compressed (Blender's two compressions)."""
    with open(path, "rb") as handle:
        head = handle.read(7)
    return head.startswith((b"BLENDER", b"\x1f\x8b", b"\x28\xb5\x2f\xfd"))


def scene_problems(annotation: Annotation, space, free_space, origin: str = "") -> list[Problem]:
    """Volumes near the scene's bounds; every camera volume partly in clear space from which a look-at
    volume is seen.

    ``space`` is what camera rays meet (:class:`~demon_data.blendswap.space.SceneSpace`, None for a
    scene without triangles), ``free_space`` the scene's
    :class:`~demon_data.blendswap.free_space.FreeSpace` over the annotation's volumes.
    """
    prefix = f"{origin}: " if origin else ""
    if space is None:
        return [Problem("empty_scene", f"{prefix}the scene has no render-visible geometry")]
    bounds = np.asarray(space.mesh.bounds, float)
    slack = BOUNDS_TOLERANCE * float(np.linalg.norm(bounds[1] - bounds[0]))
    problems = []
    for key, reason in (("camera_volumes", "camera_volume_outside_scene"), ("look_at_volumes", "look_at_outside_scene"),
                        ("exclusion_volumes", "exclusion_outside_scene")):
        for index, box in enumerate(getattr(annotation, key)):
            corners = box.corners()
            if np.any(corners < bounds[0] - slack) or np.any(corners > bounds[1] + slack):
                problems.append(Problem(reason, f"{prefix}{key}[{index}]: reaches outside the scene's bounds "
                                                f"{np.round(bounds, 3).tolist()} by more than their diagonal"))
    for index, box in enumerate(annotation.camera_volumes):
        if not len(free_space.seeing(space, free_space.holding([box], FREE_PROBES), [box], annotation.look_at_volumes)):
            problems.append(Problem("camera_volume_in_geometry", f"{prefix}camera_volumes[{index}]: entirely inside geometry "
                                                                 f"(no clear space in it from which a look-at volume "
                                                                 f"can be seen)"))
    return problems
