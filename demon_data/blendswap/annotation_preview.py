"""The annotation preview: a top view of the scene with its volumes, next to sampled views.

The top view is framed on the region the camera and look-at volumes span, with a margin of
:data:`MARGIN` of its larger side, not on the scene's bounds: a landscape hundreds of units
wide around a room would make the room a dot. It is a height map ray-cast straight down from
just above the camera volumes (so a room's ceiling does not hide its furniture) through every
cell of that frame, so it shows the scene's triangles clipped to the frame (grey where nothing
is below), with camera volumes in white, look-at volumes in orange, exclusions in red, and
sampled cameras as dots with a line to their target. Beside it: the rendered view given, and
the ray-cast depth of the first views of up to :data:`DEPTH_VIEWS` sampled pairs (inverse
depth, as the contact sheets show it: near is bright, sky dark blue), so a wall filling the
view or a view out into the sky shows without a render, each titled with what the sampler's
content criterion measures of it (depth span, surfaces, share near and share of sky).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..annotations.format import Annotation

COLOURS = {"camera_volumes": "white", "look_at_volumes": "orange", "exclusion_volumes": "red"}
#: The top view's margin around the volumes, a share of the larger side of the region they span.
MARGIN = 0.2
#: Sampled pairs whose first view's ray-cast depth the preview shows.
DEPTH_VIEWS = 4
#: The size of those ray casts.
DEPTH_SIZE = (128, 96)
#: The top view's colours span at least this share of its width in height, so that a flat floor is
#: one colour, not its rounding noise stretched over the whole colour map.
MIN_RELIEF = 0.01


def frame(boxes) -> tuple[np.ndarray, np.ndarray]:
    """``(low [2], high [2])``: the top view's frame, the region ``boxes`` span with its margin."""
    corners = np.concatenate([box.corners() for box in boxes])[:, :2]
    low, high = corners.min(0), corners.max(0)
    pad = MARGIN * float((high - low).max())
    return low - pad, high + pad


def height_map(space, annotation: Annotation, resolution: int = 320):
    """``(heights [H, W], extent (x0, x1, y0, y1))``: the first surface below the camera volumes'
    top, over the volumes' :func:`frame`."""
    low, high = frame([*annotation.camera_volumes, *annotation.look_at_volumes])
    step = float((high - low).max()) / resolution
    xs = np.arange(low[0], high[0], step) + step / 2
    ys = np.arange(low[1], high[1], step) + step / 2
    gx, gy = np.meshgrid(xs, ys)
    top = float(max(box.corners()[:, 2].max() for box in annotation.camera_volumes)) + 0.05
    origins = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, top)], 1)
    directions = np.broadcast_to([0.0, 0.0, -1.0], origins.shape)
    locations, rays, _ = space.caster.intersects_location(origins, directions, multiple_hits=False)
    heights = np.full(gx.size, np.nan)
    heights[rays] = locations[:, 2]
    return heights.reshape(gx.shape), (low[0], low[0] + step * len(xs), low[1], low[1] + step * len(ys))


def write_preview(path, space, annotation: Annotation, pairs=(), view: np.ndarray | None = None) -> Path:
    """Write the preview PNG: top view (+ ``pairs``' cameras and targets), ``view`` when given, and
    the ray-cast depth of the first views of ``pairs`` (up to :data:`DEPTH_VIEWS`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    views = [("a sampled view (camera 1 of the first pair)", view)] if view is not None else []
    depths = [depth_view(space, pair.camera1, f"pair {index}: view 1", annotation.metres_per_unit)
              for index, pair in enumerate(list(pairs)[:DEPTH_VIEWS])]
    columns = 1 + len(views)
    thumbnails = 2 if depths else 0  # a 2 x 2 block of half-size panels
    figure = plt.figure(figsize=(6.5 * (columns + thumbnails / 2), 6))
    grid = figure.add_gridspec(2, columns + thumbnails, width_ratios=[2] * columns + [1] * thumbnails)
    top = figure.add_subplot(grid[:, 0])
    _draw_top_view(figure, top, space, annotation, pairs)
    for column, (view_title, image) in enumerate(views, 1):
        _show(figure.add_subplot(grid[:, column]), image, view_title)
    for index, (depth_title, image) in enumerate(depths):
        _show(figure.add_subplot(grid[index // 2, columns + index % 2]), image, depth_title, fontsize=7)
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=90)
    plt.close(figure)
    return path


def depth_view(space, camera, label: str, metres_per_unit: float | None) -> tuple[str, np.ndarray]:
    """``(title, image)``: ``camera``'s view as an RGB image of its ray-cast depth at :data:`DEPTH_SIZE` (the
    contact sheets' colours), titled with what the sampler's content criterion measures of it
    (:mod:`demon_data.blendswap.view_content`)."""
    from ..inspection.contact_sheet import colour_depth
    from ..scenes import raycast
    from .view_content import ContentLimits, measure

    cast = raycast.cast(space.caster, camera, *DEPTH_SIZE)
    shown = measure(cast, space.mesh, np.inf, ContentLimits().near / (metres_per_unit or 1.0))
    span = "-" if shown["depth_span"] is None else f"{shown['depth_span']:.1f}"
    title = (f"{label}: depth span {span}, {shown['surfaces']} surfaces, {100 * shown['near']:.0f}% near, "
             f"{100 * shown['backdrop']:.0f}% sky")
    return title, colour_depth(cast.depth)


def _show(axis, image, title: str, fontsize: int = 9) -> None:
    axis.imshow(image)
    axis.set_title(title, fontsize=fontsize)
    axis.axis("off")


def _draw_top_view(figure, top, space, annotation: Annotation, pairs) -> None:
    """The height map of the volumes' frame with the volumes and the sampled pairs."""
    from matplotlib import colormaps
    from matplotlib.patches import Polygon

    from ..geometry import np as geometry

    heights, extent = height_map(space, annotation)
    hit = heights[np.isfinite(heights)]
    low, high = (float(hit.min()), float(hit.max())) if len(hit) else (0.0, 0.0)
    colours = colormaps["viridis"].with_extremes(bad="0.35")  # grey: nothing below (the white boxes show on it)
    image = top.imshow(heights, origin="lower", extent=extent, cmap=colours, vmin=low,
                       vmax=max(high, low + MIN_RELIEF * (extent[1] - extent[0])))
    figure.colorbar(image, ax=top, fraction=0.04, label="surface height")
    for key, colour in COLOURS.items():
        for index, box in enumerate(getattr(annotation, key)):
            outline = box.corners()[[0, 2, 6, 4], :2]  # the bottom rectangle, in order
            top.add_patch(Polygon(outline, closed=True, fill=False, edgecolor=colour, linewidth=2,
                                  label=key.replace("_", " ") if index == 0 else None))
    for pair in pairs:
        for camera in (pair.camera1, pair.camera2):
            centre = geometry.camera_center(np.asarray(camera.R), np.asarray(camera.t))
            top.plot([centre[0], pair.target[0]], [centre[1], pair.target[1]], color="cyan", linewidth=0.6)
            top.plot(centre[0], centre[1], "o", color="cyan", markersize=3)
        top.plot(pair.target[0], pair.target[1], "x", color="orange", markersize=5)
    top.set_xlim(extent[:2])
    top.set_ylim(extent[2:])
    top.set_aspect("equal")
    top.set_xlabel("x")
    top.set_ylabel("y")
    top.set_title(f"{annotation.scene_name}: top view")
    top.legend(loc="upper right", fontsize=7, facecolor="grey")
