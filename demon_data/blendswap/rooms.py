"""Rooms of a scene: enclosed free space found on its triangles, split at doors.

Real interiors often come with an outside: a terrace behind the window, a landscape, a
backdrop. Free space above the floor then reaches far beyond the room, so ``annotate``
first asks which free space is *inside* something:

1. A grid over the floor (in the room frame given by the caller) is probed at
   ``probe_height`` above the floor, about where cameras stand.
2. A probe is *covered* when a ray straight up hits geometry within ``max_ceiling`` of the
   floor, and *walled* when at least ``enclosure`` of ``directions`` horizontal rays hit
   geometry within ``wall_reach``. Covered, walled and free probes (not inside geometry,
   ``clearance`` from every surface) are enclosed.
3. Enclosed cells are split into rooms where they narrow to less than ``door_width`` (an
   erosion by half that width separates the rooms' cores; every enclosed cell then joins the
   nearest core of its connected region); strips one cell wide (window reveals) are dropped
   first. Rooms smaller than ``min_area`` are dropped, the rest ranked by area.

A scene with no enclosed cell is outdoor: the caller keeps its open-space proposal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..scenes.raycast import hit_distances


@dataclass
class RoomOptions:
    """How rooms are found (scene units)."""

    cell: float = 0.2  # grid cell edge; grown when the grid would exceed max_cells
    max_cells: int = 60000
    probe_height: float = 1.5  # above the floor: where enclosure is probed
    max_ceiling: float = 4.5  # geometry above within this height over the floor covers a cell
    wall_reach: float = 15.0  # horizontal rays hitting within this distance count as walls
    enclosure: float = 0.5  # share of horizontal directions that must hit a wall (a set without its 4th wall passes)
    directions: int = 16
    door_width: float = 0.8  # enclosed space narrower than this separates two rooms
    min_area: float = 2.0  # rooms with a smaller floor area (square units) are dropped


@dataclass
class Grid:
    """Cells of a floor grid in a frame turned by ``rotation`` (room frame -> world)."""

    origin: np.ndarray  # [2] room-frame xy of the low corner of cell (0, 0)
    step: float
    shape: tuple[int, int]
    rotation: np.ndarray  # [3, 3]

    def centres_local(self) -> np.ndarray:
        """Room-frame xy of every cell centre, ``[nx, ny, 2]``."""
        xs = self.origin[0] + (np.arange(self.shape[0]) + 0.5) * self.step
        ys = self.origin[1] + (np.arange(self.shape[1]) + 0.5) * self.step
        return np.stack(np.meshgrid(xs, ys, indexing="ij"), -1)

    def points(self, mask: np.ndarray, z: float) -> np.ndarray:
        """World points ``[M, 3]`` at height ``z`` above the centres of the cells in ``mask``."""
        local = self.centres_local()[mask]
        return np.concatenate([local, np.full((len(local), 1), z)], 1) @ self.rotation.T

    def cells_of(self, points_local_xy) -> tuple[np.ndarray, np.ndarray]:
        """``(i, j, inside)`` cell indices of room-frame xy points and whether they fall on the grid."""
        index = np.floor((np.asarray(points_local_xy) - self.origin) / self.step).astype(np.int64)
        inside = np.all((index >= 0) & (index < np.array(self.shape)), axis=1)
        return np.clip(index, 0, np.array(self.shape) - 1), inside


@dataclass
class Room:
    cells: np.ndarray  # [nx, ny] bool: the room's enclosed free cells
    grid: Grid
    ceiling: float  # median height of what covers the room
    area: float  # enclosed free floor area (square units)

    @property
    def centre(self) -> np.ndarray:
        """World xy of the room's cells' centroid."""
        local = self.grid.centres_local()[self.cells].mean(0)
        return (self.grid.rotation[:2, :2] @ local)


def grid_over(mesh, floor: float, rotation: np.ndarray, options: RoomOptions) -> Grid | None:
    """A grid over whatever may cover a room: downward-facing triangles between the probe height
    and ``max_ceiling`` above the floor (None when there are none: an outdoor scene)."""
    normals, centres = mesh.face_normals, mesh.triangles_center
    height = centres[:, 2] - floor
    covers = (normals[:, 2] < -0.3) & (height > options.probe_height) & (height <= options.max_ceiling)
    if not covers.any():
        return None
    corners = mesh.vertices[np.unique(mesh.faces[covers])] @ rotation  # world -> room frame
    low, high = corners[:, :2].min(0), corners[:, :2].max(0)
    extent = np.maximum(high - low, 1e-6)
    step = max(options.cell, math.sqrt(float(np.prod(extent)) / options.max_cells))
    shape = tuple(int(v) for v in np.maximum(np.ceil(extent / step), 1))
    return Grid(low, step, shape, rotation)


def enclosed_cells(space, grid: Grid, floor: float, clearance: float, options: RoomOptions):
    """``(enclosed [nx, ny] bool, cover_height [nx, ny])``: cells that are covered, walled and free."""
    everywhere = np.ones(grid.shape, bool)
    points = grid.points(everywhere, floor + options.probe_height)
    up = hit_distances(space.caster, points, (0.0, 0.0, 1.0))
    cover_height = options.probe_height + up
    covered = cover_height <= options.max_ceiling
    walled = np.zeros(len(points))
    candidates = np.flatnonzero(covered)
    for angle in np.arange(options.directions) * 2 * math.pi / options.directions:
        direction = grid.rotation @ np.array([math.cos(angle), math.sin(angle), 0.0])
        walled[candidates] += hit_distances(space.caster, points[candidates], direction) <= options.wall_reach
    enclosed = covered & (walled >= options.enclosure * options.directions)
    probe = np.flatnonzero(enclosed)
    enclosed[probe] = space.free(points[probe], clearance)
    return enclosed.reshape(grid.shape), (floor + cover_height).reshape(grid.shape)


def split_rooms(enclosed: np.ndarray, step: float, door_width: float, min_area: float) -> list[np.ndarray]:
    """Masks of the rooms in ``enclosed``, largest first (see the module docstring)."""
    from scipy import ndimage  # where used: every command's parser imports this module's options

    radius = max(1, int(round(door_width / 2 / step)))
    structure = ndimage.generate_binary_structure(2, 1)
    cores = ndimage.binary_erosion(enclosed, structure, iterations=radius)
    core_labels, count = ndimage.label(cores)
    # Each core counts by the area it spans once grown back by the erosion radius.
    grown = [ndimage.binary_dilation(core_labels == k, structure, iterations=radius) & enclosed for k in range(1, count + 1)]
    seeds = [k + 1 for k, mask in enumerate(grown) if mask.sum() * step * step >= min_area]
    if not seeds:
        return []
    regions, _ = ndimage.label(enclosed)
    seeded = np.where(np.isin(core_labels, seeds), core_labels, 0)
    _, (nearest_i, nearest_j) = ndimage.distance_transform_edt(seeded == 0, return_indices=True)
    assigned = seeded[nearest_i, nearest_j]
    same_region = regions[nearest_i, nearest_j] == regions
    assigned = np.where(enclosed & same_region, assigned, 0)
    rooms = [assigned == k for k in seeds]
    rooms = [room for room in rooms if room.sum() * step * step >= min_area]
    return sorted(rooms, key=lambda room: -int(room.sum()))


def find_rooms(space, floor: float, rotation: np.ndarray, clearance: float,
               options: RoomOptions | None = None) -> list[Room]:
    """The scene's rooms at the level of ``floor``, largest first (empty: an outdoor scene)."""
    from scipy import ndimage

    o = options or RoomOptions()
    grid = grid_over(space.mesh, floor, rotation, o)
    if grid is None:
        return []
    enclosed, cover_height = enclosed_cells(space, grid, floor, clearance, o)
    # Cells one wide (window and door reveals, gaps behind furniture) belong to no room.
    enclosed = ndimage.binary_opening(enclosed, ndimage.generate_binary_structure(2, 1))
    rooms = []
    for cells in split_rooms(enclosed, grid.step, o.door_width, o.min_area):
        rooms.append(Room(cells, grid, float(np.median(cover_height[cells])), float(cells.sum() * grid.step ** 2)))
    return rooms


def largest_rectangle(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """Cell range ``(x0, x1, y0, y1)`` of the largest all-true rectangle in ``mask`` (None: empty)."""
    best, best_area = None, 0
    heights = np.zeros(mask.shape[1], np.int64)
    for x in range(mask.shape[0]):
        heights = np.where(mask[x], heights + 1, 0)
        stack: list[int] = []  # column indices with increasing heights
        for y in range(mask.shape[1] + 1):
            h = heights[y] if y < mask.shape[1] else 0
            while stack and heights[stack[-1]] >= h:
                top = stack.pop()
                left = stack[-1] + 1 if stack else 0
                area = int(heights[top]) * (y - left)
                if area > best_area:
                    best_area, best = area, (x - int(heights[top]) + 1, x + 1, left, y)
            stack.append(y)
    return best


def cover_with_rectangles(mask: np.ndarray, max_boxes: int, min_share: float) -> list[tuple[int, int, int, int]]:
    """Up to ``max_boxes`` disjoint all-true rectangles covering ``mask``, largest first; a
    rectangle smaller than ``min_share`` of the mask's cells is left out."""
    remaining, total, rectangles = mask.copy(), int(mask.sum()), []
    while len(rectangles) < max_boxes and remaining.any():
        rectangle = largest_rectangle(remaining)
        x0, x1, y0, y1 = rectangle
        if rectangles and (x1 - x0) * (y1 - y0) < min_share * total:
            break
        rectangles.append(rectangle)
        remaining[x0:x1, y0:y1] = False
    return rectangles


def shrink_to_free(free: np.ndarray, min_free: float, start) -> tuple[int, int, int, int]:
    """Cell range ``(x0, x1, y0, y1)`` shrunk edge by edge from ``start`` until ``min_free`` is reached."""
    x0, x1, y0, y1 = start
    while x1 - x0 > 1 and y1 - y0 > 1 and free[x0:x1, y0:y1].mean() < min_free:
        edges = {"x0": free[x0, y0:y1].mean(), "x1": free[x1 - 1, y0:y1].mean(),
                 "y0": free[x0:x1, y0].mean(), "y1": free[x0:x1, y1 - 1].mean()}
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
