"""Propose camera and look-at volumes from a scene's triangles, for a person to check.

1. The floor is the lowest height with a large area of upward-facing triangles; the ceiling
   the lowest large area of downward-facing ones at least 1.5 units above it (none: open sky).
2. The room's yaw is that of the smallest rectangle around the floor (so volumes line up
   with the walls).
3. Cameras: a grid over the floor, at a few heights between ``camera_low`` and
   ``camera_high`` above the floor (kept ``ceiling_margin`` under the ceiling), marks the
   free cells (not inside geometry, ``clearance`` from every surface). The camera box starts
   as the floor's rectangle and loses its worst edge row or column until ``min_free`` of its
   cells are free.
4. Targets ("the furnished region"): the triangles strictly inside the free rectangle,
   between floor and ceiling (furniture, not walls, floor or ceiling); the box spans their
   area-weighted 2nd to 98th percentiles, from just above the floor to at most
   ``target_high``.

Where the scene has rooms (:mod:`demon_data.blendswap.rooms`: enclosed free space, split at
doors) steps 3 and 4 are done per room instead: the room's free cells at the camera heights
are covered by up to ``max_boxes`` rectangles (a room that is not a box gets several), and
the look-at box spans the furnished part of that room. Rooms are ranked by area; the
annotation holds one of them (``room``, the largest by default). Scenes without an enclosed
cell (outdoors), or ``outdoor=True``, get the open-space proposal of steps 3 and 4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy import ndimage

from ..annotations.format import Annotation, Box
from .rooms import Room, RoomOptions, cover_with_rectangles, find_rooms
from .space import SceneSpace


@dataclass
class ProposalOptions:
    camera_low: float = 1.2  # camera heights above the floor (scene units)
    camera_high: float = 2.0
    ceiling_margin: float = 0.4
    clearance: float = 0.25
    min_free: float = 0.9  # share of free grid cells the camera box must reach
    wall_free: float = 0.3  # an edge row of the floor grid with fewer free cells is a wall
    grid: int = 28  # cells along the floor's longer side
    target_high: float = 1.6  # top of the look-at box above the floor, at most
    level_step: float = 0.05  # height resolution of the floor and ceiling search
    max_boxes: int = 3  # camera boxes per room at most
    min_box_share: float = 0.15  # a further camera box must cover this share of the room's free cells


def _level(heights, areas, step, share=0.3):
    """The lowest height bin holding at least ``share`` of the largest bin's area."""
    if len(heights) == 0:
        return None
    bins = np.floor(heights / step).astype(np.int64)
    unique, inverse = np.unique(bins, return_inverse=True)
    totals = np.bincount(inverse, weights=areas)
    first = unique[np.flatnonzero(totals >= share * totals.max())[0]]
    chosen = bins == first
    return float(np.average(heights[chosen], weights=areas[chosen]))


def _weighted_percentiles(values, weights, low=2.0, high=98.0):
    order = np.argsort(values)
    cumulative = np.cumsum(weights[order])
    cumulative /= cumulative[-1]
    return (float(values[order][np.searchsorted(cumulative, low / 100)]),
            float(values[order][min(np.searchsorted(cumulative, high / 100), len(values) - 1)]))


@dataclass
class RoomProposal:
    """The volumes proposed for one room."""

    room: Room
    camera_volumes: tuple[Box, ...]
    look_at: Box
    coverage: float  # share of the room's free cells (free at every camera height) inside the camera boxes


@dataclass
class Proposal:
    annotation: Annotation
    floor: float
    ceiling: float | None
    free_share: float  # share of free grid cells inside the camera box (1 in rooms: boxes hold free cells only)
    rooms: tuple[RoomProposal, ...] = ()  # every room found, largest first (empty: open space)
    room: int | None = None  # the room the annotation holds


def propose(mesh: trimesh.Trimesh, scene_file: str, sha256: str | None, metres_per_unit: float | None = None,
            options: ProposalOptions | None = None, space: SceneSpace | None = None, room: int = 0,
            outdoor: bool = False, room_options: RoomOptions | None = None) -> Proposal:
    """Volumes for the scene in ``mesh``: of its ``room``-th largest room, or of the open space
    above its floor when it has no room or ``outdoor`` is set."""
    o = options or ProposalOptions()
    space = space or SceneSpace(mesh)
    normals, areas, centres = mesh.face_normals, mesh.area_faces, mesh.triangles_center
    up, down = normals[:, 2] > 0.9, normals[:, 2] < -0.9
    floor = _level(centres[up, 2], areas[up], o.level_step)
    if floor is None:
        raise ValueError("no upward-facing surface to stand on")
    above = down & (centres[:, 2] > floor + 1.5)
    ceiling = _level(centres[above, 2], areas[above], o.level_step)
    floor_faces = up & (np.abs(centres[:, 2] - floor) < o.level_step)
    floor_points = mesh.vertices[np.unique(mesh.faces[floor_faces])][:, :2]
    transform, _ = trimesh.bounds.oriented_bounds_2D(floor_points)
    yaw = math.degrees(math.atan2(transform[0, 1], transform[0, 0]))  # room frame -> world is a turn by yaw
    yaw = (yaw + 45.0) % 90.0 - 45.0  # a rectangle looks the same turned by 90 degrees: keep the smallest turn
    rotation = Box((0, 0, 0), (1, 1, 1), yaw).rotation
    local = floor_points @ rotation[:2, :2]  # world xy -> room frame
    low, high = floor + o.camera_low, floor + o.camera_high
    if ceiling is not None:
        high = min(high, ceiling - o.ceiling_margin)
    if high <= low:
        raise ValueError(f"no room for cameras between floor {floor:.2f} and ceiling {ceiling:.2f}")
    rooms = () if outdoor else tuple(
        proposal for found in find_rooms(space, floor, rotation, o.clearance, room_options)
        if (proposal := _room_proposal(space, found, floor, yaw, o)) is not None)
    if rooms:
        if not 0 <= room < len(rooms):
            raise ValueError(f"room {room} asked for, the scene has {len(rooms)} (0 to {len(rooms) - 1})")
        chosen = rooms[room]
        annotation = Annotation(scene_file, sha256, metres_per_unit, chosen.camera_volumes, (chosen.look_at,),
                                notes=f"volumes proposed by demon-data annotate for room {room} of {len(rooms)} "
                                      f"({chosen.room.area:.1f} square units); check the preview and adjust")
        return Proposal(annotation, floor, chosen.room.ceiling, 1.0, rooms, room)

    extent = local.max(0) - local.min(0)
    step = float(extent.max()) / o.grid
    xs = np.arange(local[:, 0].min() + step / 2, local[:, 0].max(), step)
    ys = np.arange(local[:, 1].min() + step / 2, local[:, 1].max(), step)
    zs = np.linspace(low, high, 3)
    gx, gy, gz = np.meshgrid(xs, ys, zs, indexing="ij")
    points_local = np.stack([gx, gy, gz], -1).reshape(-1, 3)
    points = points_local @ rotation.T
    free_levels = space.free(points, o.clearance).reshape(len(xs), len(ys), len(zs))
    free, free_any = free_levels.all(-1), free_levels.any(-1)
    if not free.any():
        raise ValueError("no free space for cameras above the floor")
    room = _strip_walls(free_any, o.wall_free)
    rect = _free_rectangle(free, o.min_free, room)
    x0, x1, y0, y1 = rect
    share = float(free[x0:x1, y0:y1].mean())
    corner_low = np.array([xs[x0] - step / 2, ys[y0] - step / 2])
    corner_high = np.array([xs[x1 - 1] + step / 2, ys[y1 - 1] + step / 2])
    camera = _box(corner_low, corner_high, low, high, rotation, yaw, "free space (proposed)")

    # Furniture: triangles inside the walls' free rectangle, off the floor and ceiling planes.
    inner_low = np.array([xs[room[0]] - step / 2, ys[room[2]] - step / 2])
    inner_high = np.array([xs[room[1] - 1] + step / 2, ys[room[3] - 1] + step / 2])
    centres_local = centres @ rotation
    top = ceiling if ceiling is not None else np.inf
    furniture = (np.all((centres_local[:, :2] > inner_low) & (centres_local[:, :2] < inner_high), 1)
                 & (centres[:, 2] > floor + 0.01) & (centres[:, 2] < top - 0.01))
    target = _furniture_box(centres_local, areas, furniture, inner_low, inner_high, floor, rotation, yaw, o)
    annotation = Annotation(scene_file, sha256, metres_per_unit, (camera,), (target,),
                            notes="volumes proposed by demon-data annotate; check the preview and adjust")
    return Proposal(annotation, floor, ceiling, share)


def _room_proposal(space, room: Room, floor: float, yaw: float, o: ProposalOptions) -> RoomProposal | None:
    """Camera boxes over the room's cells free at every camera height, look-at box over its furniture."""
    grid = room.grid
    low, high = floor + o.camera_low, min(floor + o.camera_high, room.ceiling - o.ceiling_margin)
    if high <= low:
        return None
    free = room.cells.copy()
    for z in np.linspace(low, high, 3):
        free[free] = space.free(grid.points(free, z), o.clearance)
    if not free.any():
        return None
    cameras = []
    covered = 0
    rectangles = cover_with_rectangles(free, o.max_boxes, o.min_box_share)
    for x0, x1, y0, y1 in rectangles:
        corner_low = grid.origin + np.array([x0, y0]) * grid.step
        corner_high = grid.origin + np.array([x1, y1]) * grid.step
        cameras.append(_box(corner_low, corner_high, low, high, grid.rotation, yaw, f"room free space {len(cameras)} (proposed)"))
        covered += (x1 - x0) * (y1 - y0)
    camera_cells = np.array([[x0, y0] for x0, _, y0, _ in rectangles] + [[x1, y1] for _, x1, _, y1 in rectangles])
    return RoomProposal(room, tuple(cameras), _room_look_at(space.mesh, room, camera_cells, floor, yaw, o),
                        covered / int(free.sum()))


def _room_look_at(mesh, room: Room, camera_cells, floor: float, yaw: float, o: ProposalOptions) -> Box:
    """The box over the furnished part of ``room``: triangles above its cells (and one cell beyond,
    where furniture meets the walls), off the floor and the ceiling, no further out than the
    walls (the camera boxes' extent grown by ``clearance``, which cameras keep from them)."""
    grid = room.grid
    reach = ndimage.binary_dilation(ndimage.binary_fill_holes(room.cells), iterations=1)
    centres = mesh.triangles_center
    local = centres @ grid.rotation
    index, on_grid = grid.cells_of(local[:, :2])
    furniture = on_grid & reach[index[:, 0], index[:, 1]]
    furniture &= (centres[:, 2] > floor + 0.01) & (centres[:, 2] < room.ceiling - 0.01)
    inner_low = grid.origin + camera_cells.min(0) * grid.step - o.clearance
    inner_high = grid.origin + camera_cells.max(0) * grid.step + o.clearance
    return _furniture_box(local, mesh.area_faces, furniture, inner_low, inner_high, floor, grid.rotation, yaw, o)


def _furniture_box(local, areas, furniture, inner_low, inner_high, floor, rotation, yaw, o: ProposalOptions) -> Box:
    """The look-at box: area-weighted 2nd to 98th percentiles of the ``furniture`` triangles'
    room-frame centres ``local``, within ``inner_low``..``inner_high``, from just above the floor
    to at most ``target_high`` (the whole inner rectangle when there is hardly any furniture)."""
    if furniture.sum() >= 4:
        weights = areas[furniture]
        bounds = [_weighted_percentiles(local[furniture, axis], weights) for axis in range(3)]
        target_low = np.maximum([bounds[0][0], bounds[1][0]], inner_low)
        target_high = np.minimum([bounds[0][1], bounds[1][1]], inner_high)
        z_top = min(max(bounds[2][1], floor + 0.5), floor + o.target_high)
    else:
        target_low, target_high, z_top = inner_low, inner_high, floor + o.target_high
    return _box(target_low, target_high, floor + 0.1, z_top, rotation, yaw, "furnished region (proposed)")


def _box(low_xy, high_xy, low_z, high_z, rotation, yaw, name) -> Box:
    centre_local = np.array([(low_xy[0] + high_xy[0]) / 2, (low_xy[1] + high_xy[1]) / 2, (low_z + high_z) / 2])
    size = (float(high_xy[0] - low_xy[0]), float(high_xy[1] - low_xy[1]), float(high_z - low_z))
    return Box(tuple(float(v) for v in rotation @ centre_local), size, yaw, name)


def _strip_walls(free_any: np.ndarray, wall_free: float) -> tuple[int, int, int, int]:
    """Cell range ``(x0, x1, y0, y1)`` inside the walls: edge rows and columns with fewer than
    ``wall_free`` free cells (at any height) are walls (or outside), furniture rows are not."""
    x0, x1, y0, y1 = 0, free_any.shape[0], 0, free_any.shape[1]
    changed = True
    while changed and x1 - x0 > 1 and y1 - y0 > 1:
        changed = False
        if free_any[x0, y0:y1].mean() < wall_free:
            x0, changed = x0 + 1, True
        if free_any[x1 - 1, y0:y1].mean() < wall_free:
            x1, changed = x1 - 1, True
        if free_any[x0:x1, y0].mean() < wall_free:
            y0, changed = y0 + 1, True
        if free_any[x0:x1, y1 - 1].mean() < wall_free:
            y1, changed = y1 - 1, True
    return x0, x1, y0, y1


def _free_rectangle(free: np.ndarray, min_free: float, start) -> tuple[int, int, int, int]:
    """Cell range ``(x0, x1, y0, y1)`` shrunk edge by edge from ``start`` until ``min_free`` is reached."""
    x0, x1, y0, y1 = start
    while x1 - x0 > 1 and y1 - y0 > 1 and free[x0:x1, y0:y1].mean() < min_free:
        edges = {
            "x0": free[x0, y0:y1].mean(), "x1": free[x1 - 1, y0:y1].mean(),
            "y0": free[x0:x1, y0].mean(), "y1": free[x0:x1, y1 - 1].mean(),
        }
        worst = min(edges, key=edges.get)
        if worst == "x0":
            x0 += 1
        elif worst == "x1":
            x1 -= 1
        elif worst == "y0":
            y0 += 1
        else:
            y1 -= 1
    return x0, x1, y0, y1
