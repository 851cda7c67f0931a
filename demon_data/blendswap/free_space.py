"""Where a camera can stand in a scene: one measured notion of free space.

Real scenes are triangle soups: one-sided planes, normals that point either way, walls without
thickness, objects that are not closed. Which side of a triangle is "inside" cannot be read
from its normal, so nothing here looks at normals. Free space is measured on a voxel grid
(``cell`` edge, world frame turned by ``yaw_deg`` about +z):

1. **Surfaces**: the triangles inside the grid's box, cut finer until no edge is longer than
   half a cell (:mod:`.halving`); every cell holding a point of them is a surface cell.
2. **Clearance**: each cell's distance to the nearest surface cell (a Euclidean distance
   transform), less half a cell for the surface's place inside its cell. A cell is *clear* at
   ``clearance`` or more.
3. **Connected spaces**: clear cells joined through their faces. The inside of a closed object,
   the space behind a wall and a room are different spaces as long as a wall is thicker than
   nothing, whatever its normals say: a camera in one sees nothing of the others' insides.
4. **Standing**: a clear cell stands over the ground when it is ``eye_low`` to ``eye_high`` above
   the lowest surface of its column (a person's eye over the floor, not on a shelf or a wall's top).
5. **The cameras' space**: where the scene's own cameras stand (perspective and panoramic; the
   renderer leaves out Blender's startup camera nobody moved, and a camera that sees nothing
   farther than twice the clearance decides nothing), the spaces that hold them, cut to the
   rectangle (seen from above) between each camera and what it shows, to cells within ``rise`` of
   its height and ``reach`` times the median distance it sees, in columns it sees (a straight
   line from the camera meets no surface): an author may frame a table-top set from mid-air, so
   nothing need lie below. Where no camera stands in a clear cell, the largest room a person could
   stand in: connected columns whose lowest standing cell is enclosed (``min_enclosure`` of 9 rays,
   8 horizontal and one up, meet a surface within ``enclosure_reach``), else the clear space with
   the largest standing floor.

The grid's box is what the cameras see (their points and positions) where they see anything;
else the scene without its enclosing shells (:func:`without_shells`: a sky dome); where that
box needs cells coarser than ``cell``, the space found there is measured again at ``cell``.
Lengths are scene units; the options are metres, divided by the scene's metres per unit where it
states one. The sampler measures the same grid over an annotation's volumes
(:meth:`FreeSpace.holding`, :meth:`FreeSpace.seeing`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..scenes.raycast import hit_distances
from ..setting_fields import NON_NEGATIVE, limited
from .halving import halved_points
from .scene_cameras import SceneCamera, image_grid


@dataclass(frozen=True)
class FreeSpaceOptions:
    """How free space is measured (lengths in metres; scene units where the unit is unknown)."""

    clearance: float = limited(0.25, NON_NEGATIVE)  # a camera keeps this far from every surface
    cell: float = limited(0.1, {"above": 0})  # grid cell edge; grown where the grid would exceed max_cells
    max_cells: int = limited(4_000_000, {"minimum": 1000})
    eye_low: float = limited(1.0, NON_NEGATIVE)  # a standing camera is this to eye_high above the surface below it
    eye_high: float = limited(2.2, NON_NEGATIVE)
    enclosure_reach: float = limited(25.0, {"above": 0})  # rays from a room meet its walls and ceiling within this
    min_enclosure: float = limited(0.75, {"minimum": 0, "maximum": 1})  # a space with this share of such rays is a room
    min_floor: float = limited(0.5, NON_NEGATIVE)  # square metres: a smaller standing floor is an object's inside
    reach: float = limited(2.0, {"above": 0})  # camera space reaches this many times the median distance cameras see
    rise: float = limited(0.5, NON_NEGATIVE)  # a scene camera's space holds cells within this height of it
    margin: float = limited(0.5, NON_NEGATIVE)  # the grid's box reaches this far beyond what decides it


@dataclass
class FreeSpace:
    """The measured free space of one scene: a voxel grid and the cells a camera may stand in."""

    origin: np.ndarray  # [3] frame coordinates of cell (0, 0, 0)'s low corner
    cell: float
    rotation: np.ndarray  # [3, 3] frame -> world (a turn about +z)
    clearance_grid: np.ndarray  # [nx, ny, nz] distance to the nearest surface (scene units)
    spaces: np.ndarray  # [nx, ny, nz] int: connected clear space of each cell (0: not clear)
    camera_space: np.ndarray  # [nx, ny, nz] bool: where a camera may stand
    evidence: str  # what decided the camera space, in words
    cameras: tuple[str, ...] = ()  # the scene cameras whose space it is
    unused: tuple[str, ...] = field(default=())  # "NAME: why" for cameras that decided nothing
    floor: float | None = None  # frame height of the ground under the camera space (median; None: none under it)

    def index(self, points) -> tuple[np.ndarray, np.ndarray]:
        """``(cells [N, 3], inside [N])``: the grid cell of each world point, and whether it lies in the grid."""
        local = np.atleast_2d(np.asarray(points, float)) @ self.rotation
        cells = np.floor((local - self.origin) / self.cell).astype(np.int64)
        inside = np.all((cells >= 0) & (cells < self.camera_space.shape), axis=1)
        return np.clip(cells, 0, np.array(self.camera_space.shape) - 1), inside

    def holding(self, boxes, probes: int = 512, share: float = 0.1) -> np.ndarray:
        """The spaces (labels) that hold at least ``share`` of the clear points drawn in ``boxes``
        (:class:`~demon_data.annotations.format.Box`: an annotation's camera volumes)."""
        points = np.concatenate([box.sample(np.random.default_rng(0), probes) for box in boxes])
        cells, inside = self.index(points)
        labels = self.spaces[tuple(cells[inside].T)]
        labels = labels[labels > 0]
        if not len(labels):
            return np.zeros(0, np.int64)
        return np.flatnonzero(np.bincount(labels) >= share * len(labels))

    def seeing(self, space, labels, boxes, looking_at, rays: int = 32) -> np.ndarray:
        """Those of the spaces ``labels`` from which a ray towards a look-at volume (``looking_at``) meets
        nothing until it is about there (within the volume grown by its half diagonal): a closed box's
        inside may hold a camera volume drawn in it, and shows nothing of what lies outside."""
        rng = np.random.default_rng(2)
        starts = np.concatenate([box.sample(rng, 8 * rays) for box in boxes])
        cells, inside = self.index(starts)
        found = self.spaces[tuple(cells.T)] * inside
        targets = [(box, box.sample(rng, rays)) for box in looking_at]
        kept = []
        for label in labels:
            origins = starts[found == label][:rays]
            if any(_seen(space, origins, box, points) for box, points in targets):
                kept.append(label)
        return np.array(kept, np.int64)

    def admits(self, points, spaces) -> np.ndarray:
        """Which world points ``[N, 3]`` lie in a clear cell of one of ``spaces`` (labels, :meth:`holding`)."""
        cells, inside = self.index(points)
        return inside & np.isin(self.spaces[tuple(cells.T)], spaces) & (self.spaces[tuple(cells.T)] > 0)

    def clearance(self, points) -> np.ndarray:
        """Each point's distance to the nearest surface, at the grid's resolution (0 outside the grid)."""
        cells, inside = self.index(points)
        return np.where(inside, self.clearance_grid[tuple(cells.T)], 0.0)

    def centres(self, cells) -> np.ndarray:
        """World centres ``[N, 3]`` of the cells ``[N, 3]``."""
        return (self.origin + (np.asarray(cells) + 0.5) * self.cell) @ self.rotation.T

    @property
    def floor_area(self) -> float:
        """Square scene units of ground a camera may stand over (the camera space seen from above)."""
        return float(self.camera_space.any(2).sum() * self.cell ** 2)


def measure(space, cameras=(), options: FreeSpaceOptions | None = None, metres_per_unit: float | None = None,
            yaw_deg: float = 0.0, boxes=()) -> FreeSpace:
    """The free space of ``space`` (:class:`~demon_data.blendswap.space.SceneSpace`: every triangle that
    stops a camera, window panes included) and where a camera may stand, decided by ``cameras``
    (:class:`SceneCamera`) where one stands in clear space. With ``boxes`` (an annotation's volumes)
    the grid covers those instead of what the cameras see."""
    o = _in_scene_units(options or FreeSpaceOptions(), metres_per_unit)
    rotation = _turn(yaw_deg)
    low, high = _boxes_bounds(boxes, rotation, o) if boxes else _grid_box(space, cameras, rotation, o)
    found = _measured(space, cameras, o, rotation, low, high)
    if found.cell > 1.5 * o.cell and found.camera_space.any() and not found.cameras:
        # A grid over a sky dome is too coarse for a room: measure again over the space it found.
        local = found.centres(np.argwhere(found.camera_space)) @ rotation
        reach = found.cell + o.margin + np.array([0.0, 0.0, o.eye_high])  # down to the floor it stands over
        found = _measured(space, cameras, o, rotation, local.min(0) - reach, local.max(0) + reach)
    return found


def _measured(space, cameras, o: FreeSpaceOptions, rotation, low, high) -> FreeSpace:
    """Steps 1 to 5 of the module docstring on the grid over the frame-coordinate box ``low``..``high``."""
    from scipy import ndimage  # where used: every command's parser imports the options

    cell = max(o.cell, float(np.prod(high - low) / o.max_cells) ** (1 / 3))
    shape = tuple(int(v) for v in np.maximum(np.ceil((high - low) / cell), 1))
    surface = _surface_cells(space.mesh, low, cell, shape, rotation)
    clearance_grid = np.maximum(ndimage.distance_transform_edt(~surface) * cell - cell / 2, 0.0)
    clear = clearance_grid >= o.clearance
    spaces, _ = ndimage.label(clear)
    standing = clear & _height_over_surface(surface, cell, o)
    grid = _camera_space(FreeSpace(low, cell, rotation, clearance_grid, spaces, np.zeros(shape, bool), ""),
                         space, standing, cameras, o)
    columns = np.argwhere(grid.camera_space.any(2))
    ground = surface[columns[:, 0], columns[:, 1]]
    if ground.any():
        grid.floor = float(low[2] + (np.median(np.argmax(ground[ground.any(1)], axis=1)) + 1) * cell)
    return grid


def _seen(space, origins, box, points) -> bool:
    """Whether a ray from one of ``origins`` towards its point of ``points`` (in ``box``) gets about there."""
    count = min(len(origins), len(points))
    if not count:
        return False
    offsets = points[:count] - origins[:count]
    distance = np.linalg.norm(offsets, axis=1)
    hits = hit_distances(space.caster, origins[:count], offsets / np.maximum(distance, 1e-12)[:, None])
    ends = origins[:count] + offsets / np.maximum(distance, 1e-12)[:, None] * np.minimum(hits, distance)[:, None]
    return bool(box.contains(ends, margin=float(np.linalg.norm(box.size)) / 2).any())


def _in_scene_units(o: FreeSpaceOptions, metres_per_unit: float | None) -> FreeSpaceOptions:
    scale = 1.0 / metres_per_unit if metres_per_unit else 1.0
    lengths = ("clearance", "cell", "eye_low", "eye_high", "enclosure_reach", "rise", "margin")
    values = {name: getattr(o, name) * scale for name in lengths}
    return FreeSpaceOptions(**values, min_floor=o.min_floor * scale ** 2, max_cells=o.max_cells, reach=o.reach,
                            min_enclosure=o.min_enclosure)


def _turn(yaw_deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def seen_points(space, camera: SceneCamera) -> tuple[np.ndarray, np.ndarray]:
    """``(points [N, 3], image points [N, 2])``: where a scene camera's rays through a 32 x 24 grid over
    its image (all around for a panoramic camera) meet the scene, and the image points of those rays."""
    image = image_grid()
    directions = camera.ray_directions(image)
    origins = np.broadcast_to(np.asarray(camera.position, float), directions.shape)
    locations, rays, _ = space.caster.intersects_location(origins, directions, multiple_hits=False)
    return locations, image[rays]


def _grid_box(space, cameras, rotation, o: FreeSpaceOptions) -> tuple[np.ndarray, np.ndarray]:
    """The frame-coordinate box the grid covers (see the module docstring)."""
    points = [np.asarray(c.position, float)[None] for c in cameras]
    for camera in cameras:
        seen = seen_points(space, camera)[0]
        if len(seen):
            distance = np.linalg.norm(seen - np.asarray(camera.position), axis=1)
            points.append(seen[distance <= o.reach * np.median(distance)])
    if sum(len(p) for p in points) <= len(cameras):  # no camera sees anything: the scene within its shells
        points = [without_shells(space.mesh)]
    local = np.concatenate(points) @ rotation
    low, high = local.min(0) - o.margin - o.clearance, local.max(0) + o.margin + o.clearance
    high[2] += o.eye_high  # room above what the cameras see to stand over it
    return low, high


def without_shells(mesh, ratio: float = 1000.0) -> np.ndarray:
    """``[2, 3]``: the bounds of ``mesh`` without its enclosing shells: a connected part whose bounding box
    holds everything else's and is ``ratio`` times its volume or more (ten times as wide, deep and high on
    average: a sky dome; a room around its furniture is not)."""
    import trimesh

    labels = trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=len(mesh.faces))
    corners = mesh.triangles
    parts = [np.array([corners[labels == label].reshape(-1, 3).min(0), corners[labels == label].reshape(-1, 3).max(0)])
             for label in np.unique(labels)]
    while len(parts) > 1:
        largest = max(range(len(parts)), key=lambda i: np.prod(parts[i][1] - parts[i][0]))
        rest = [part for i, part in enumerate(parts) if i != largest]
        low, high = np.min([part[0] for part in rest], 0), np.max([part[1] for part in rest], 0)
        shell = parts[largest]
        if not (np.all(shell[0] <= low) and np.all(shell[1] >= high)
                and np.prod(shell[1] - shell[0]) >= ratio * np.prod(np.maximum(high - low, 1e-9))):
            break
        parts = rest
    return np.array([np.min([part[0] for part in parts], 0), np.max([part[1] for part in parts], 0)])


def _boxes_bounds(boxes, rotation, o: FreeSpaceOptions) -> tuple[np.ndarray, np.ndarray]:
    local = np.concatenate([box.corners() for box in boxes]) @ rotation
    return local.min(0) - o.margin - o.clearance, local.max(0) + o.margin + o.clearance


def _surface_cells(mesh, low, cell: float, shape, rotation) -> np.ndarray:
    """``[nx, ny, nz]`` bool: the cells a triangle passes through (step 1 of the module docstring)."""
    import trimesh

    vertices = mesh.vertices @ rotation - low
    triangles = vertices[mesh.faces]
    extent = np.array(shape) * cell
    near = np.all(triangles.max(1) >= -cell, 1) & np.all(triangles.min(1) <= extent + cell, 1)
    faces = mesh.faces[near]
    for axis in range(3):  # cut to the grid's box first: a landscape's few huge triangles would be cut finely for nothing
        for sign, origin in ((1.0, -cell), (-1.0, extent[axis] + cell)):
            if len(faces):
                normal = np.zeros(3)
                normal[axis] = sign
                point = np.zeros(3)
                point[axis] = origin
                vertices, faces = trimesh.intersections.slice_faces_plane(vertices, faces, normal, point)[:2]
    surface = np.zeros(shape, bool)
    if not len(faces):
        return surface
    for points in halved_points(vertices, faces, cell / 2):
        cells = np.floor(points / cell).astype(np.int64)
        cells = cells[np.all((cells >= 0) & (cells < shape), 1)]
        surface[tuple(cells.T)] = True
    return surface


def _height_over_surface(surface: np.ndarray, cell: float, o: FreeSpaceOptions) -> np.ndarray:
    """Cells ``eye_low`` to ``eye_high`` above the lowest surface cell of their column: over the ground
    or a floor, not on a shelf or a wall's top."""
    z = np.arange(surface.shape[2])
    has = surface.any(2)
    lowest = np.argmax(surface, axis=2)
    height = (z[None, None, :] - lowest[:, :, None]) * cell
    return has[:, :, None] & (height >= o.eye_low) & (height <= o.eye_high)


def _camera_space(grid: FreeSpace, space, standing, cameras, o: FreeSpaceOptions) -> FreeSpace:
    """Step 5 of the module docstring."""
    unused, used, mask = [], [], np.zeros(grid.spaces.shape, bool)
    for camera in cameras:
        cell = _nearest_clear(grid, np.asarray(camera.position, float), o)
        if cell is None:
            unused.append(f"{camera.name}: stands inside geometry or closer than the clearance to it")
            continue
        seen = seen_points(space, camera)[0]
        median = float(np.median(np.linalg.norm(seen - np.asarray(camera.position), axis=1))) if len(seen) else 0.0
        if median < 2 * o.clearance:
            unused.append(f"{camera.name}: sees nothing farther than {median:.3g} units (half its rays' hits)")
            continue
        reach = o.reach * median
        shown = seen[np.linalg.norm(seen - np.asarray(camera.position), axis=1) <= reach]
        mask |= _seen_from(grid, space, camera, grid.spaces == grid.spaces[tuple(cell)], shown, reach, o)
        used.append(camera.name)
    if mask.any():
        grid.camera_space, grid.cameras = mask, tuple(used)
        grid.evidence = f"the space the scene's cameras {', '.join(used)} stand in and see"
    else:
        grid.camera_space, grid.evidence = _walkable(grid, space, standing, o)
    grid.unused = tuple(unused)
    return grid


def _nearest_clear(grid: FreeSpace, position, o: FreeSpaceOptions):
    """The clear cell nearest ``position`` within the clearance (None: it stands in geometry)."""
    cells, inside = grid.index(position[None])
    if not inside[0]:
        return None
    radius = max(1, int(np.ceil(o.clearance / grid.cell)))
    lo = np.maximum(cells[0] - radius, 0)
    hi = np.minimum(cells[0] + radius + 1, grid.spaces.shape)
    window = grid.spaces[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
    found = np.argwhere(window > 0)
    if not len(found):
        return None
    offsets = found + lo - cells[0]
    return tuple(found[np.argmin((offsets ** 2).sum(1))] + lo)


def _seen_from(grid: FreeSpace, space, camera: SceneCamera, connected, shown, reach: float,
               o: FreeSpaceOptions) -> np.ndarray:
    """Cells of the ``connected`` space within ``reach`` of ``camera`` and ``rise`` of its height, over the
    ground between it and what it shows (``shown``: the rectangle around both, seen from above), in columns
    it sees (the line from the camera to the column's middle candidate meets no surface)."""
    position = np.asarray(camera.position, float)
    heights = grid.origin[2] + (np.arange(grid.spaces.shape[2]) + 0.5) * grid.cell
    local = np.vstack([shown, position[None]]) @ grid.rotation
    xs, ys = (grid.origin[axis] + (np.arange(grid.spaces.shape[axis]) + 0.5) * grid.cell for axis in (0, 1))
    within_x = (xs >= local[:, 0].min()) & (xs <= local[:, 0].max())
    within_y = (ys >= local[:, 1].min()) & (ys <= local[:, 1].max())
    candidates = (connected & (np.abs(heights - position[2]) <= o.rise)[None, None, :]
                  & within_x[:, None, None] & within_y[None, :, None])
    columns = np.argwhere(candidates.any(2))
    if not len(columns):
        return candidates
    counts = candidates[columns[:, 0], columns[:, 1]]
    middle = [np.flatnonzero(row)[len(np.flatnonzero(row)) // 2] for row in counts]
    offsets = grid.centres(np.column_stack([columns, middle])) - position
    distance = np.linalg.norm(offsets, axis=1)
    sight = (distance <= reach) & (distance > 1e-9)
    sight[sight] = hit_distances(space.caster, position, offsets[sight] / distance[sight, None]) >= distance[sight]
    mask = np.zeros(grid.spaces.shape, bool)
    mask[columns[sight, 0], columns[sight, 1]] = True
    return mask & candidates


def _walkable(grid: FreeSpace, space, standing, o: FreeSpaceOptions) -> tuple[np.ndarray, str]:
    """The standing cells of the largest room (connected columns whose lowest standing cell is
    enclosed, :func:`_enclosure`), else of the clear space with the largest standing floor."""
    from scipy import ndimage

    if not standing.any():
        return np.zeros(grid.spaces.shape, bool), "no clear space over the ground"
    columns = np.argwhere(standing.any(2))
    lowest = np.argmax(standing[columns[:, 0], columns[:, 1]], axis=1)
    enclosed = np.zeros(standing.shape[:2], bool)
    enclosed[columns[:, 0], columns[:, 1]] = _enclosure(grid, space, np.column_stack([columns, lowest]), o)
    rooms, count = ndimage.label(enclosed)
    areas = np.bincount(rooms.ravel(), minlength=count + 1)[1:] * grid.cell ** 2
    if count and areas.max() >= o.min_floor:
        room = rooms == 1 + int(np.argmax(areas))
        return standing & room[:, :, None], "the largest room (clear space walled and covered) a person could stand in"
    labels = np.where(standing, grid.spaces, 0)
    return labels == int(np.argmax(_floor_areas(labels, grid.cell))), \
        "the largest clear space a person could stand in (no room: nothing walls and covers it)"


#: Directions of the enclosure probes: 8 horizontal ones and straight up.
_PROBES = np.array([[np.cos(a), np.sin(a), 0.0] for a in np.arange(8) * np.pi / 4] + [[0.0, 0.0, 1.0]])


def _enclosure(grid: FreeSpace, space, cells, o: FreeSpaceOptions) -> np.ndarray:
    """Which ``cells`` ``[N, 3]`` are enclosed: at least ``min_enclosure`` of 9 rays from each (8 horizontal, 1 up)
    meet a surface within ``enclosure_reach`` (walls and a ceiling around a room, sky above a roof)."""
    origins = np.repeat(grid.centres(cells), len(_PROBES), axis=0)
    directions = np.tile(_PROBES @ grid.rotation.T, (len(cells), 1))
    hits = hit_distances(space.caster, origins, directions) <= o.enclosure_reach
    return hits.reshape(len(cells), len(_PROBES)).mean(1) >= o.min_enclosure


def _floor_areas(labels: np.ndarray, cell: float) -> np.ndarray:
    """Square scene units of ground under each label's cells (seen from above), by label (0: none)."""
    found = np.argwhere(labels > 0)
    columns = np.unique(np.column_stack([labels[tuple(found.T)], found[:, :2]]), axis=0)
    areas = np.bincount(columns[:, 0], minlength=int(labels.max()) + 1) * cell ** 2
    areas[0] = 0
    return areas.astype(float)
