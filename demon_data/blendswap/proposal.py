"""Camera and look-at volumes proposed from a scene's measured free space, for a person to check.

``annotate`` measures where a camera may stand (:mod:`demon_data.blendswap.free_space`: the space
the scene's own cameras stand in and see, else the largest room a person could stand in), then:

1. **The frame** is turned by the walls' yaw (the area-weighted direction of the upright
   triangles, modulo a quarter turn, whichever way their normals point), so boxes line up with walls.
2. **Camera volumes**: the camera space seen from above, covered by up to ``max_boxes``
   rectangles (the largest first; a further one must cover ``min_box_share`` of it), each from the
   lowest to the highest camera-space cell inside it. An L-shaped room gets two.
3. **Look-at volumes**: what each scene camera that decided shows: the box over the weighted
   10th to 90th percentiles (in the frame) of the points its rays meet within ``seen_near`` times
   their median distance (a landscape behind the window is not what it shows), counted by a
   Gaussian of ``seen_framing`` image half-widths around the image centre (what its author framed
   counts most; evenly all around for a panoramic camera). Without such a camera: the furnished
   region, the box over the area-weighted 10th to 90th percentiles of the triangles above the
   camera space's floor, below its top and inside its footprint.
4. **Framing**: where perspective cameras decided, the annotation names them, and
   ``render-blendswap`` keeps only views that share at least ``min_shared`` of their pixels with
   what one of them sees (:mod:`demon_data.blendswap.framing`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..annotations.format import Annotation, Box, Framing
from ..setting_fields import FRACTION, limited
from . import free_space
from .scene_cameras import SceneCamera, wall_yaw


@dataclass(frozen=True)
class ProposalOptions:
    """How volumes are proposed from the free space."""

    max_boxes: int = limited(3, {"minimum": 1})  # camera boxes at most
    min_box_share: float = limited(0.15, FRACTION)  # a further camera box covers this share of the camera space
    seen_near: float = limited(2.0, {"above": 0})  # what a camera shows lies within this many times its median hit
    seen_framing: float = limited(0.5, {"above": 0})  # Gaussian width (image half-widths) of what counts most
    min_shared: float = limited(0.3, FRACTION)  # sampled views share at least this much with the scene's cameras


@dataclass
class Proposal:
    annotation: Annotation
    free_space: free_space.FreeSpace
    yaw_deg: float


def weighted_percentiles(values, weights, low=2.0, high=98.0) -> tuple[float, float]:
    """The ``low`` and ``high`` percentiles of ``values`` counted by ``weights``."""
    order = np.argsort(values)
    cumulative = np.cumsum(weights[order])
    cumulative /= cumulative[-1]
    return (float(values[order][np.searchsorted(cumulative, low / 100)]),
            float(values[order][min(np.searchsorted(cumulative, high / 100), len(values) - 1)]))


def walls_yaw(mesh, largest: float) -> float:
    """Step 1: the yaw (degrees) of the scene's upright triangles, counted by area up to ``largest`` square
    units each (a sky dome's few huge triangles do not turn a room)."""
    normals = mesh.face_normals
    upright = np.abs(normals[:, 2]) < 0.3
    if not upright.any():
        return 0.0
    return round(wall_yaw(normals[upright], np.minimum(mesh.area_faces[upright], largest)), 1)


def propose(space, bounds, cameras, scene_file: str, sha256: str | None, metres_per_unit: float | None = None,
            options: ProposalOptions | None = None, free_options: free_space.FreeSpaceOptions | None = None) -> Proposal:
    """Volumes for a scene: ``space`` what camera rays meet, ``bounds`` what stops a camera (window panes
    too), ``cameras`` its own (:class:`SceneCamera`, the active one first). ValueError where no camera can stand."""
    o = options or ProposalOptions()
    yaw = walls_yaw(bounds.mesh, (1.0 / metres_per_unit if metres_per_unit else 1.0) ** 2)
    free = free_space.measure(bounds, cameras, free_options, metres_per_unit, yaw)
    if not free.camera_space.any():
        raise ValueError(f"no place where a camera can stand ({free.evidence})")
    boxes = camera_boxes(free, yaw, o)
    deciding = [camera for camera in cameras if camera.name in free.cameras]
    if deciding:
        look_at = tuple(shown_box(space, camera, free.rotation, yaw, o) for camera in deciding)
    else:
        look_at = (furnished_box(space.mesh, free, yaw),)
    framed = tuple(camera.name for camera in deciding if camera.kind == "perspective")
    annotation = Annotation(scene_file, sha256, metres_per_unit, boxes, look_at,
                            framing=Framing(framed, o.min_shared) if framed else None,
                            notes=f"volumes proposed by demon-data annotate in {free.evidence}; check the preview "
                                  f"and adjust")
    return Proposal(annotation, free, yaw)


def camera_boxes(free: free_space.FreeSpace, yaw: float, o: ProposalOptions) -> tuple[Box, ...]:
    """Step 2 of the module docstring."""
    from .rectangles import cover_with_rectangles

    footprint = free.camera_space.any(2)
    boxes = []
    for x0, x1, y0, y1 in cover_with_rectangles(footprint, o.max_boxes, o.min_box_share):
        layers = np.flatnonzero(free.camera_space[x0:x1, y0:y1].any((0, 1)))
        low = free.origin + np.array([x0, y0, layers[0]]) * free.cell
        high = free.origin + np.array([x1, y1, layers[-1] + 1]) * free.cell
        boxes.append(_box(low, high, free.rotation, yaw, "camera space (proposed)"))
    return tuple(boxes)


def shown_box(space, camera: SceneCamera, rotation, yaw: float, o: ProposalOptions) -> Box:
    """Step 3 of the module docstring for one scene camera."""
    locations, image = free_space.seen_points(space, camera)
    distance = np.linalg.norm(locations - np.asarray(camera.position, float), axis=1)
    shown = distance <= o.seen_near * np.median(distance)
    if camera.kind == "panoramic":
        weights = np.ones(int(shown.sum()))
    else:
        weights = np.exp(-np.sum(image[shown] ** 2, 1) / (2 * o.seen_framing ** 2))
    local = locations[shown] @ rotation
    low, high = np.array([weighted_percentiles(local[:, axis], weights, 10.0, 90.0) for axis in range(3)]).T
    return _box(low, np.maximum(high, low + 0.1), rotation, yaw, f"seen from camera {camera.name} (proposed)")


def furnished_box(mesh, free: free_space.FreeSpace, yaw: float) -> Box:
    """Step 3 of the module docstring without a scene camera: what stands in the camera space's room."""
    cells = np.argwhere(free.camera_space)
    low = free.origin + cells.min(0) * free.cell
    high = free.origin + (cells.max(0) + 1) * free.cell
    floor = free.floor if free.floor is not None else low[2]
    local = mesh.triangles_center @ free.rotation
    inside = (np.all((local[:, :2] > low[:2]) & (local[:, :2] < high[:2]), 1) & (local[:, 2] > floor + 0.05)
              & (local[:, 2] < high[2]))
    if inside.sum() < 4:
        return _box(np.array([low[0], low[1], floor]), high, free.rotation, yaw, "camera space (proposed)")
    weights = mesh.area_faces[inside]
    box_low, box_high = np.array([weighted_percentiles(local[inside, axis], weights, 10.0, 90.0)
                                  for axis in range(3)]).T
    return _box(box_low, np.maximum(box_high, box_low + 0.1), free.rotation, yaw, "furnished region (proposed)")


def _box(low, high, rotation, yaw: float, name: str) -> Box:
    """The upright box over the frame-coordinate corners ``low``..``high``."""
    centre = rotation @ ((np.asarray(low) + np.asarray(high)) / 2)
    return Box(tuple(float(v) for v in centre), tuple(float(v) for v in np.asarray(high) - np.asarray(low)), yaw, name)
