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
annotation holds one of them (``room``, the largest by default).

A scene without an enclosed room may still be a stage set (:mod:`demon_data.blendswap.stage`:
walls open on one or more sides, perhaps no ceiling) that one of its cameras looks into. The
look-at box then spans the furniture in the set's footprint, and the camera boxes cover the free
cells of the footprint and of the space in front of the open side the camera looks in through.
Scenes with neither (outdoors), or ``outdoor=True``, get the open-space proposal of steps 3
and 4.

Whatever decided, no camera box reaches farther beyond the look-at box, along either of its
horizontal axes, than the look-at box's own diagonal (at least ``min_reach``; see :func:`reach`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..annotations.format import Annotation, Box
from .rooms import Grid, Room, RoomOptions, cover_with_rectangles, find_rooms, shrink_to_free
from .space import SceneSpace
from .stage import StageOptions, StageSet, find_stage_set, level

if TYPE_CHECKING:
    import trimesh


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
    max_boxes: int = 3  # camera boxes per room or stage set at most
    min_box_share: float = 0.15  # a further camera box must cover this share of the room's free cells
    min_reach: float = 2.0  # camera boxes end at most the look-at box's diagonal, and at least this, from it


def weighted_percentiles(values, weights, low=2.0, high=98.0) -> tuple[float, float]:
    """The ``low`` and ``high`` percentiles of ``values`` counted by ``weights``."""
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
    stage: StageSet | None = None  # the stage set the annotation holds (found from a camera of the scene)

    @property
    def evidence(self) -> str:
        """What decided the camera volumes: ``room``, ``stage set seen from camera NAME`` or ``open space``."""
        if self.rooms:
            return "room"
        if self.stage is not None:
            return f"stage set seen from camera {self.stage.camera.name}"
        return "open space"


def propose(mesh: trimesh.Trimesh, scene_file: str, sha256: str | None, metres_per_unit: float | None = None,
            options: ProposalOptions | None = None, space: SceneSpace | None = None, room: int = 0,
            outdoor: bool = False, room_options: RoomOptions | None = None, cameras=(),
            stage_options: StageOptions | None = None) -> Proposal:
    """Volumes for the scene in ``mesh``: of its ``room``-th largest room; else of the stage set the
    first of ``cameras`` (:class:`~demon_data.blendswap.stage.SceneCamera`, the active one first)
    that shows one looks at; else of the open space above its floor (always so with ``outdoor``)."""
    o = options or ProposalOptions()
    space = space or SceneSpace(mesh)
    up = mesh.face_normals[:, 2] > 0.9
    floor = level(mesh.triangles_center[up, 2], mesh.area_faces[up], o.level_step)
    if floor is None:
        raise ValueError("no upward-facing surface to stand on")
    stage = None if outdoor or not cameras else find_stage_set(space, cameras, o.camera_high, o.level_step, stage_options)
    if stage is not None:
        floor = stage.floor  # the level the artist's camera looks at, not a landscape's around the set
    ceiling, yaw = _ceiling_and_yaw(mesh, floor, o)
    rotation = Box((0, 0, 0), (1, 1, 1), yaw).rotation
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
    staged = None if stage is None else _stage_volumes(space, stage, o)
    if staged is not None:
        boxes, target = staged
        annotation = Annotation(scene_file, sha256, metres_per_unit, boxes, (target,),
                                notes=f"volumes proposed by demon-data annotate for the stage set seen from camera "
                                      f"{stage.camera.name}; check the preview and adjust")
        return Proposal(annotation, stage.floor, stage.ceiling, 1.0, stage=stage)
    return _open_space(space, floor, ceiling, rotation, yaw, o, scene_file, sha256, metres_per_unit)


def _ceiling_and_yaw(mesh, floor: float, o: ProposalOptions) -> tuple[float | None, float]:
    """Steps 1 and 2 of the module docstring above ``floor``: the ceiling (None: open sky) and the room's yaw."""
    import trimesh  # trimesh and scipy where used: every command's parser imports this module's options

    normals, areas, centres = mesh.face_normals, mesh.area_faces, mesh.triangles_center
    up, down = normals[:, 2] > 0.9, normals[:, 2] < -0.9
    above = down & (centres[:, 2] > floor + 1.5)
    ceiling = level(centres[above, 2], areas[above], o.level_step)
    floor_faces = up & (np.abs(centres[:, 2] - floor) < o.level_step)
    floor_points = mesh.vertices[np.unique(mesh.faces[floor_faces])][:, :2]
    transform, _ = trimesh.bounds.oriented_bounds_2D(floor_points)
    yaw = math.degrees(math.atan2(transform[0, 1], transform[0, 0]))  # room frame -> world is a turn by yaw
    return ceiling, (yaw + 45.0) % 90.0 - 45.0  # a rectangle looks the same turned by 90 degrees: the smallest turn


def _camera_heights(floor: float, ceiling: float | None, o: ProposalOptions) -> tuple[float, float]:
    low, high = floor + o.camera_low, floor + o.camera_high
    return low, high if ceiling is None else min(high, ceiling - o.ceiling_margin)


def reach(look_at: Box, o: ProposalOptions) -> float:
    """How far (along either horizontal axis, scene units) a camera volume may reach beyond the look-at volume: the
    diagonal of the look-at volume's floor rectangle, at least ``min_reach``. The scene's own scale
    is the size of what it shows: from farther away the look-at volume fills a small part of the
    view and whatever lies between (a landscape, a car park) makes the images."""
    return max(o.min_reach, math.hypot(look_at.size[0], look_at.size[1]))


def _within_reach(low, high, look_at: Box, o: ProposalOptions):
    """The room-frame rectangle ``low``..``high`` cut to the look-at volume's rectangle grown by :func:`reach`."""
    centre = np.asarray(look_at.center)[:2] @ look_at.rotation[:2, :2]
    half = np.asarray(look_at.size[:2]) / 2 + reach(look_at, o)
    return np.maximum(low, centre - half), np.minimum(high, centre + half)


def _box_within_reach(box: Box, look_at: Box, o: ProposalOptions) -> Box | None:
    """``box`` (turned as ``look_at`` is) cut by :func:`_within_reach` (None: nothing is left)."""
    centre = np.asarray(box.center) @ box.rotation
    half = np.asarray(box.size) / 2
    low, high = _within_reach(centre[:2] - half[:2], centre[:2] + half[:2], look_at, o)
    if np.any(high <= low):
        return None
    return _box(low, high, centre[2] - half[2], centre[2] + half[2], box.rotation, box.yaw_deg, box.name)


def _open_space(space, floor, ceiling, rotation, yaw, o: ProposalOptions, scene_file, sha256, metres_per_unit) -> Proposal:
    """Steps 3 and 4 of the module docstring over the whole floor, the camera box within reach of the look-at box."""
    mesh = space.mesh
    low, high = _camera_heights(floor, ceiling, o)
    if high <= low:
        raise ValueError(f"no room for cameras between floor {floor:.2f} and ceiling {ceiling:.2f}")
    up = mesh.face_normals[:, 2] > 0.9
    floor_faces = up & (np.abs(mesh.triangles_center[:, 2] - floor) < o.level_step)
    local = mesh.vertices[np.unique(mesh.faces[floor_faces])][:, :2] @ rotation[:2, :2]  # world xy -> room frame
    extent = local.max(0) - local.min(0)
    step = float(extent.max()) / o.grid
    xs = np.arange(local[:, 0].min() + step / 2, local[:, 0].max(), step)
    ys = np.arange(local[:, 1].min() + step / 2, local[:, 1].max(), step)
    zs = np.linspace(low, high, 3)
    gx, gy, gz = np.meshgrid(xs, ys, zs, indexing="ij")
    points = np.stack([gx, gy, gz], -1).reshape(-1, 3) @ rotation.T
    free_levels = space.free(points, o.clearance).reshape(len(xs), len(ys), len(zs))
    free, free_any = free_levels.all(-1), free_levels.any(-1)
    if not free.any():
        raise ValueError("no free space for cameras above the floor")
    walls = _strip_walls(free_any, o.wall_free)

    # Furniture: triangles inside the walls' free rectangle, off the floor and ceiling planes.
    inner_low = np.array([xs[walls[0]] - step / 2, ys[walls[2]] - step / 2])
    inner_high = np.array([xs[walls[1] - 1] + step / 2, ys[walls[3] - 1] + step / 2])
    target = _furniture_inside(mesh, floor, ceiling, inner_low, inner_high, rotation, yaw, o)

    near_low, near_high = _within_reach(np.array([xs[0], ys[0]]) - step, np.array([xs[-1], ys[-1]]) + step, target, o)
    near = (int(np.searchsorted(xs, near_low[0])), int(np.searchsorted(xs, near_high[0], "right")),
            int(np.searchsorted(ys, near_low[1])), int(np.searchsorted(ys, near_high[1], "right")))
    start = (max(walls[0], near[0]), min(walls[1], near[1]), max(walls[2], near[2]), min(walls[3], near[3]))
    if start[1] <= start[0] or start[3] <= start[2]:
        raise ValueError("no free space for cameras within reach of the furnished region")
    x0, x1, y0, y1 = shrink_to_free(free, o.min_free, start)
    share = float(free[x0:x1, y0:y1].mean())
    corner_low = np.array([xs[x0] - step / 2, ys[y0] - step / 2])
    corner_high = np.array([xs[x1 - 1] + step / 2, ys[y1 - 1] + step / 2])
    corner_low, corner_high = _within_reach(corner_low, corner_high, target, o)
    camera = _box(corner_low, corner_high, low, high, rotation, yaw, "free space (proposed)")
    annotation = Annotation(scene_file, sha256, metres_per_unit, (camera,), (target,),
                            notes="volumes proposed by demon-data annotate; check the preview and adjust")
    return Proposal(annotation, floor, ceiling, share)


def _stage_volumes(space, stage: StageSet, o: ProposalOptions):
    """Camera boxes over the free cells of the stage set's region within reach of the look-at box
    (over the furnished part of its footprint); None when no cell is free."""
    low, high = _camera_heights(stage.floor, stage.ceiling, o)
    if high <= low:
        return None
    rotation, yaw = stage.rotation, stage.yaw_deg
    footprint_low, footprint_high = stage.footprint
    target = _furniture_inside(space.mesh, stage.floor, stage.ceiling, footprint_low + o.clearance,
                            footprint_high - o.clearance, rotation, yaw, o)
    region_low, region_high = _within_reach(*stage.region, target, o)
    extent = region_high - region_low
    if np.any(extent <= 0):
        return None
    step = float(extent.max()) / o.grid
    grid = Grid(region_low, step, tuple(int(v) for v in np.maximum(np.round(extent / step), 1)), rotation)
    boxes = _camera_boxes(space, grid, np.ones(grid.shape, bool), low, high, yaw, o, "stage set free space")
    return (boxes[0], target) if boxes[0] else None


def _camera_boxes(space, grid: Grid, cells, low: float, high: float, yaw: float, o: ProposalOptions, name: str):
    """Up to ``max_boxes`` boxes over the ``cells`` of ``grid`` free at every camera height between
    ``low`` and ``high``; returns the boxes, the free cells and the rectangles (cell ranges)."""
    free = cells.copy()
    for z in np.linspace(low, high, 3):
        free[free] = space.free(grid.points(free, z), o.clearance)
    rectangles = cover_with_rectangles(free, o.max_boxes, o.min_box_share) if free.any() else []
    boxes = []
    for x0, x1, y0, y1 in rectangles:
        corner_low = grid.origin + np.array([x0, y0]) * grid.step
        corner_high = grid.origin + np.array([x1, y1]) * grid.step
        boxes.append(_box(corner_low, corner_high, low, high, grid.rotation, yaw, f"{name} {len(boxes)} (proposed)"))
    return tuple(boxes), free, rectangles


def _room_proposal(space, room: Room, floor: float, yaw: float, o: ProposalOptions) -> RoomProposal | None:
    """Camera boxes over the room's cells free at every camera height, look-at box over its furniture."""
    low, high = _camera_heights(floor, room.ceiling, o)
    if high <= low:
        return None
    cameras, free, rectangles = _camera_boxes(space, room.grid, room.cells, low, high, yaw, o, "room free space")
    if not cameras:
        return None
    camera_cells = np.array([[x0, y0] for x0, _, y0, _ in rectangles] + [[x1, y1] for _, x1, _, y1 in rectangles])
    look_at = _room_look_at(space.mesh, room, camera_cells, floor, yaw, o)
    cameras = tuple(box for box in (_box_within_reach(box, look_at, o) for box in cameras) if box is not None)
    covered = sum(box.size[0] * box.size[1] for box in cameras) / room.grid.step ** 2
    return RoomProposal(room, cameras, look_at, covered / int(free.sum()))


def _room_look_at(mesh, room: Room, camera_cells, floor: float, yaw: float, o: ProposalOptions) -> Box:
    """The box over the furnished part of ``room``: triangles above its cells (and one cell beyond,
    where furniture meets the walls), off the floor and the ceiling, no further out than the
    walls (the camera boxes' extent grown by ``clearance``, which cameras keep from them)."""
    from scipy import ndimage

    grid = room.grid
    around = ndimage.binary_dilation(ndimage.binary_fill_holes(room.cells), iterations=1)
    centres = mesh.triangles_center
    local = centres @ grid.rotation
    index, on_grid = grid.cells_of(local[:, :2])
    furniture = on_grid & around[index[:, 0], index[:, 1]]
    furniture &= (centres[:, 2] > floor + 0.01) & (centres[:, 2] < room.ceiling - 0.01)
    inner_low = grid.origin + camera_cells.min(0) * grid.step - o.clearance
    inner_high = grid.origin + camera_cells.max(0) * grid.step + o.clearance
    return _furniture_box(local, mesh.area_faces, furniture, inner_low, inner_high, floor, grid.rotation, yaw, o)


def _furniture_inside(mesh, floor, ceiling, inner_low, inner_high, rotation, yaw, o: ProposalOptions) -> Box:
    """The look-at box over the triangles strictly inside the room-frame rectangle ``inner_low``..``inner_high``,
    off the floor and the ceiling planes (furniture, not walls, floor or ceiling)."""
    centres = mesh.triangles_center
    local = centres @ rotation
    top = ceiling if ceiling is not None else np.inf
    furniture = (np.all((local[:, :2] > inner_low) & (local[:, :2] < inner_high), 1)
                 & (centres[:, 2] > floor + 0.01) & (centres[:, 2] < top - 0.01))
    return _furniture_box(local, mesh.area_faces, furniture, inner_low, inner_high, floor, rotation, yaw, o)


def _furniture_box(local, areas, furniture, inner_low, inner_high, floor, rotation, yaw, o: ProposalOptions) -> Box:
    """The look-at box: area-weighted 2nd to 98th percentiles of the ``furniture`` triangles'
    room-frame centres ``local``, within ``inner_low``..``inner_high``, from just above the floor
    to at most ``target_high`` (the whole inner rectangle when there is hardly any furniture)."""
    if furniture.sum() >= 4:
        weights = areas[furniture]
        bounds = [weighted_percentiles(local[furniture, axis], weights) for axis in range(3)]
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
