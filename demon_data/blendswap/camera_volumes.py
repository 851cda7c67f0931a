"""Camera and look-at volumes from the scene's own cameras: where its author framed it from.

A real scene's walls are hard to guess from its triangles (windows, open fronts, one-sided or
thin walls, furniture against them), but its cameras say where it is meant to be seen from
and what it is meant to show. Each perspective camera, the active one first, gives:

1. **What it shows**: rays through a 32 x 24 grid over its image meet the triangles camera rays
   meet; hits farther than ``seen_near`` times their median distance ``m`` (a landscape behind
   the window, a sky dome) are left out. A camera whose rays hit less than ``seen_min_hits`` of
   the time shows nothing and gives no volumes.
2. **A look-at volume** on those points: in the camera's horizontal frame (x ahead, y to its
   left), the 10th to 90th percentiles of the points, weighted by a Gaussian of ``seen_framing``
   image half-widths around the image centre (what the author framed counts most).
3. **A camera volume** in the free space the camera stands in, in the same frame: it reaches
   ``ahead`` of the way to what the camera shows (``ahead * m``, not into it); behind the camera
   and to each side it reaches as far as geometry bounds the space there, less ``clearance``
   (the median hit of seven horizontal rays fanned over 70 degrees, where most of them hit
   within ``around * m``: a wall behind, a hallway's sides). Where nothing does, the camera
   stands in the open (outside a set): the volume does not reach behind it, and to the sides
   no wider than the camera's own view at the volume's front. Its height is the camera's, ``rise`` up and down, kept ``clearance`` off
   what lies straight above and below. A grid over the box marks the points that are free
   (:class:`~demon_data.blendswap.space.SceneSpace`, ``clearance`` from every surface) at
   three heights and in the camera's sight (the ray from the camera meets nothing before them:
   a window pane, a wall); the box loses its worst edge row or column until ``min_free`` of its
   points and its four corners are marked. Window panes bound the volume (camera rays pass
   them, cameras do not); the culled back faces of a box around a room (EEVEE's trick to keep
   the sky's light out) do not.

The volumes of all cameras that show something make the annotation; the sampler then rejects
views that share less than ``min_shared`` of their pixels with what the cameras see
(:mod:`demon_data.blendswap.framing`).

``min_shared`` (0.3) was chosen on the scenes ``tests/stage_sets.py`` builds (stage sets with the
camera inside, at the open side and outside, a closed room, a hallway and an open scene;
``bench/framing.py``): the highest threshold, in steps of 0.1, at which the sampler still keeps at
least 90 % of the camera proposals it keeps without the criterion, on every one of them. It is
reported on scenes not used to choose it: a Blender interior with windows and an open front, a
hallway whose camera a linked set brings, and a real bedroom (docs/blendswap.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..annotations.format import Annotation, Box, Framing
from ..scenes.raycast import hit_distances
from ..setting_fields import FRACTION, NON_NEGATIVE, limited
from .proposal import weighted_percentiles
from .rooms import shrink_to_free
from .stage import SceneCamera, image_grid

#: Horizontal rays per direction that decide whether geometry bounds the space there, fanned over +-35 degrees.
FAN = np.radians(np.linspace(-35.0, 35.0, 7))


@dataclass(frozen=True)
class CameraVolumeOptions:
    """How the scene's cameras give volumes (lengths in scene units, ``m``: the median distance to what a camera shows)."""

    seen_near: float = limited(2.0, {"above": 0})  # hits within this many m are what a camera shows
    seen_min_hits: float = limited(0.25, FRACTION)  # share of a camera's rays that must hit something
    seen_framing: float = limited(0.5, {"above": 0})  # what it shows counts by a Gaussian of this width (image half-widths)
    ahead: float = limited(0.5, FRACTION)  # the camera volume reaches this share of m towards what it shows
    around: float = limited(1.0, NON_NEGATIVE)  # and this many m behind and beside it, where geometry bounds it
    rise: float = limited(0.3, NON_NEGATIVE)  # half height of the camera volume
    min_shared: float = limited(0.3, FRACTION)  # sampled views share at least this much with the scene's cameras
    cells: int = limited(12, {"minimum": 2})  # grid points along each horizontal side of a camera volume


@dataclass
class CameraVolumes:
    """The volumes one scene camera gives."""

    camera: SceneCamera
    camera_volume: Box
    look_at: Box
    distance: float  # median distance to what the camera shows
    free_share: float  # share of the camera volume's grid points that are free and in sight


def camera_volumes(bounds, space, cameras, clearance: float = 0.25, min_free: float = 0.9,
                   options: CameraVolumeOptions | None = None) -> list[CameraVolumes]:
    """The volumes of each of ``cameras`` (:class:`SceneCamera`, the active one first) that shows
    something: seen on ``space`` (what camera rays meet), bounded on ``bounds`` (that and the
    window panes; not the culled back faces camera rays pass)."""
    o = options or CameraVolumeOptions()
    found = []
    for camera in cameras:
        volumes = _from_camera(bounds, space, camera, clearance, min_free, o)
        if volumes is not None:
            found.append(volumes)
    return found


def _frame(camera: SceneCamera) -> tuple[float, np.ndarray]:
    """The camera's horizontal frame: its yaw (degrees) and rotation (x ahead, y to its left, z up)."""
    rotation = np.asarray(camera.rotation, float)
    ahead = -rotation[:, 2] if np.linalg.norm(rotation[:2, 2]) > 0.2 else rotation[:, 1]  # looking down: image up
    yaw = math.degrees(math.atan2(ahead[1], ahead[0]))
    return yaw, Box((0, 0, 0), (1, 1, 1), yaw).rotation


def _from_camera(bounds, space, camera: SceneCamera, clearance, min_free, o: CameraVolumeOptions):
    image = image_grid()
    directions = camera.ray_directions(image)
    position = np.asarray(camera.position, float)
    locations, rays, _ = space.caster.intersects_location(np.broadcast_to(position, directions.shape), directions,
                                                          multiple_hits=False)
    if len(rays) < o.seen_min_hits * len(directions):
        return None
    distance = np.linalg.norm(locations - position, axis=1)
    median = float(np.median(distance))
    shown = distance <= o.seen_near * median
    weights = np.exp(-np.sum(image[rays[shown]] ** 2, 1) / (2 * o.seen_framing ** 2))
    yaw, rotation = _frame(camera)
    look_at = _look_at(locations[shown] @ rotation, weights, rotation, yaw, camera.name)
    volume = _camera_volume(bounds, camera, position, median, rotation, yaw, clearance, min_free, o)
    if volume is None:
        return None
    return CameraVolumes(camera, volume[0], look_at, median, volume[1])


def _look_at(local, weights, rotation, yaw, name) -> Box:
    """The box over the weighted 10th to 90th percentiles of the camera-frame points ``local``."""
    low, high = np.array([weighted_percentiles(local[:, axis], weights, 10.0, 90.0) for axis in range(3)]).T
    high = np.maximum(high, low + 0.1)  # a wall seen square on is a thin slab: give it depth
    return Box(tuple(float(v) for v in rotation @ ((low + high) / 2)), tuple(float(v) for v in high - low), yaw,
               f"seen from camera {name} (proposed)")


def _bounded(bounds, position, rotation, heading: float, limit: float) -> float | None:
    """How far the free space reaches along ``heading`` (radians in the camera's frame): the median
    distance, projected on the heading, of a fan of horizontal rays' hits when most hit within
    ``limit``; None when most do not (nothing bounds the space that way)."""
    angles = heading + FAN
    directions = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], 1) @ rotation.T
    reach = hit_distances(bounds.caster, position, directions) * np.cos(FAN)
    near = reach <= limit
    return float(np.median(reach[near])) if near.mean() > 0.5 else None


def _vertical(bounds, position, sign: float, rise: float, clearance: float) -> float:
    """How far the camera volume reaches up (``sign`` 1) or down (-1): ``rise``, kept ``clearance`` off what is there."""
    locations, rays, _ = bounds.caster.intersects_location(position[None], np.array([[0.0, 0.0, sign]]),
                                                              multiple_hits=False)
    if not len(rays):
        return rise
    return float(np.clip(abs(locations[0, 2] - position[2]) - clearance, 0.0, rise))


def _camera_volume(bounds, camera, position, median, rotation, yaw, clearance, min_free, o: CameraVolumeOptions):
    """``(box, free share)`` of the camera volume (None: no free point around the camera)."""
    front = o.ahead * median
    limit = o.around * median
    behind = _bounded(bounds, position, rotation, math.pi, limit)
    left = _bounded(bounds, position, rotation, math.pi / 2, limit)
    right = _bounded(bounds, position, rotation, -math.pi / 2, limit)
    cone = camera.tan_half_fov[0] * front  # the camera's own view's half width at the volume's front
    low = np.array([-_extent(behind, 0.0, clearance), -_extent(right, cone, clearance)])
    high = np.array([front, _extent(left, cone, clearance)])
    if np.any(high - low < 2 * clearance):
        return None
    bottom = position[2] - _vertical(bounds, position, -1.0, o.rise, clearance)
    top = position[2] + _vertical(bounds, position, 1.0, o.rise, clearance)
    centre = position @ rotation  # camera frame coordinates of the camera itself
    # Grid points from edge to edge: the box spans marked points, its corners are points that were tested.
    xs = centre[0] + np.linspace(low[0], high[0], o.cells)
    ys = centre[1] + np.linspace(low[1], high[1], o.cells)
    marked = _in_sight(bounds, position, xs, ys, (bottom, position[2], top), rotation, clearance)
    x0, x1, y0, y1 = _shrink_to_marked_corners(marked, min_free)
    share = float(marked[x0:x1, y0:y1].mean())
    if share < min_free:
        return None
    middle = rotation @ np.array([(xs[x0] + xs[x1 - 1]) / 2, (ys[y0] + ys[y1 - 1]) / 2, 0.0])
    box = Box((float(middle[0]), float(middle[1]), float((bottom + top) / 2)),
              (float(xs[x1 - 1] - xs[x0]), float(ys[y1 - 1] - ys[y0]), float(max(top - bottom, 0.05))),
              yaw, f"around camera {camera.name} (proposed)")
    return box, share


def _shrink_to_marked_corners(marked: np.ndarray, min_free: float) -> tuple[int, int, int, int]:
    """The point range shrunk (:func:`shrink_to_free`) until ``min_free`` of its points and all four
    of its corners are marked: a wall met at a slant cuts a corner off the box, furniture need not."""
    rectangle = (0, marked.shape[0], 0, marked.shape[1])
    while True:
        x0, x1, y0, y1 = rectangle = shrink_to_free(marked, min_free, rectangle)
        unmarked = [(x, y) for x in (x0, x1 - 1) for y in (y0, y1 - 1) if not marked[x, y]]
        if not unmarked or x1 - x0 <= 2 or y1 - y0 <= 2:
            return rectangle
        x, y = unmarked[0]
        across_x = marked[x, y0:y1].mean()  # the edge row at the corner's x, and the column at its y
        across_y = marked[x0:x1, y].mean()
        if across_x <= across_y:
            rectangle = (x0 + 1, x1, y0, y1) if x == x0 else (x0, x1 - 1, y0, y1)
        else:
            rectangle = (x0, x1, y0 + 1, y1) if y == y0 else (x0, x1, y0, y1 - 1)


def _extent(bound: float | None, open_extent: float, clearance: float) -> float:
    """How far the camera volume reaches one way: to ``clearance`` short of what bounds it, else ``open_extent``."""
    return open_extent if bound is None else max(bound - clearance, 0.0)


def _in_sight(bounds, position, xs, ys, heights, rotation, clearance) -> np.ndarray:
    """``[len(xs), len(ys)]``: grid points (camera frame) free at every height and in the camera's sight."""
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    ground = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], 1) @ rotation.T  # z 0: the frame turns about z
    marked = np.ones(gx.shape, bool)
    for z in heights:
        marked &= bounds.free(np.column_stack([ground[:, :2], np.full(gx.size, z)]), clearance).reshape(gx.shape)
    points = np.column_stack([ground[:, :2], np.full(gx.size, position[2])])
    offsets = points - position
    reach = np.linalg.norm(offsets, axis=1)
    ahead = reach > 1e-6
    directions = offsets[ahead] / reach[ahead, None]
    blocked = np.zeros(gx.size, bool)
    blocked[ahead] = hit_distances(bounds.caster, position, directions) < reach[ahead]
    return marked & ~blocked.reshape(gx.shape)


def framed_annotation(found: list[CameraVolumes], scene_file: str, sha256: str | None, metres_per_unit: float | None,
                      min_shared: float) -> Annotation:
    """The annotation of the volumes ``found`` (one camera and one look-at box per scene camera),
    framed by those cameras: sampled views must share ``min_shared`` with what they see."""
    names = tuple(volumes.camera.name for volumes in found)
    return Annotation(scene_file, sha256, metres_per_unit, tuple(v.camera_volume for v in found),
                      tuple(v.look_at for v in found), framing=Framing(names, min_shared),
                      notes=f"volumes proposed by demon-data annotate from the scene's cameras ({', '.join(names)}); "
                            f"check the preview and adjust")
