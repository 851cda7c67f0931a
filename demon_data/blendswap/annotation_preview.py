"""The annotation preview: a top view of the scene with its volumes, next to one sampled view.

The top view is a height map ray-cast straight down from just above the camera volumes (so a
room's ceiling does not hide its furniture), with camera volumes in white, look-at volumes
in orange, exclusions in red, and sampled cameras as dots with a line to their target.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..annotations.format import Annotation

COLOURS = {"camera_volumes": "white", "look_at_volumes": "orange", "exclusion_volumes": "red"}


def height_map(space, annotation: Annotation, resolution: int = 320, others=()):
    """``(heights [H, W], extent (x0, x1, y0, y1))``: the first surface below the volumes' top
    (the annotation's and the boxes in ``others``)."""
    boxes = [*annotation.camera_volumes, *annotation.look_at_volumes, *others]
    corners = np.concatenate([box.corners() for box in boxes])
    bounds = space.mesh.bounds
    low = np.minimum(corners.min(0), bounds[0])[:2]
    high = np.maximum(corners.max(0), bounds[1])[:2]
    pad = 0.05 * float((high - low).max())
    low, high = low - pad, high + pad
    step = float((high - low).max()) / resolution
    xs = np.arange(low[0], high[0], step) + step / 2
    ys = np.arange(low[1], high[1], step) + step / 2
    gx, gy = np.meshgrid(xs, ys)
    top = float(max(box.corners()[:, 2].max() for box in (*annotation.camera_volumes, *others))) + 0.05
    origins = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, top)], 1)
    directions = np.broadcast_to([0.0, 0.0, -1.0], origins.shape)
    locations, rays, _ = space.caster.intersects_location(origins, directions, multiple_hits=False)
    heights = np.full(gx.size, np.nan)
    heights[rays] = locations[:, 2]
    return heights.reshape(gx.shape), (low[0], low[0] + step * len(xs), low[1], low[1] + step * len(ys))


def write_preview(path, space, annotation: Annotation, pairs=(), view: np.ndarray | None = None, title: str = "",
                  other_rooms=(), room_views=()) -> Path:
    """Write the preview PNG: top view (+ ``pairs``' cameras and targets), and ``view`` when given.

    ``other_rooms`` (``(label, boxes)`` pairs) are drawn dashed with their label; ``room_views``
    (``(title, image)`` pairs) add one panel each beside ``view``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    from ..geometry import np as geometry

    views = ([("a sampled view (camera 1 of the first pair)", view)] if view is not None else []) + list(room_views)
    columns = 1 + len(views)
    figure, axes = plt.subplots(1, columns, figsize=(6.5 * columns, 6), squeeze=False)
    top = axes[0, 0]
    heights, extent = height_map(space, annotation, others=[box for _, boxes in other_rooms for box in boxes])
    image = top.imshow(heights, origin="lower", extent=extent, cmap="viridis")
    figure.colorbar(image, ax=top, fraction=0.04, label="surface height")
    for key, colour in COLOURS.items():
        for index, box in enumerate(getattr(annotation, key)):
            outline = box.corners()[[0, 2, 6, 4], :2]  # the bottom rectangle, in order
            top.add_patch(Polygon(outline, closed=True, fill=False, edgecolor=colour, linewidth=2,
                                  label=key.replace("_", " ") if index == 0 else None))
    for label, boxes in other_rooms:
        for box in boxes:
            outline = box.corners()[[0, 2, 6, 4], :2]
            top.add_patch(Polygon(outline, closed=True, fill=False, edgecolor="white", linewidth=1.2, linestyle="--"))
        centre = np.mean([box.center for box in boxes], 0)
        top.text(centre[0], centre[1], label, color="white", fontsize=8, ha="center", va="center")
    for pair in pairs:
        for camera in (pair.camera1, pair.camera2):
            centre = geometry.camera_center(np.asarray(camera.R), np.asarray(camera.t))
            top.plot([centre[0], pair.target[0]], [centre[1], pair.target[1]], color="cyan", linewidth=0.6)
            top.plot(centre[0], centre[1], "o", color="cyan", markersize=3)
        top.plot(pair.target[0], pair.target[1], "x", color="orange", markersize=5)
    top.set_aspect("equal")
    top.set_xlabel("x")
    top.set_ylabel("y")
    top.set_title(title or f"{annotation.scene_name}: top view")
    top.legend(loc="upper right", fontsize=7, facecolor="grey")
    for axis, (view_title, image) in zip(axes[0, 1:], views):
        axis.imshow(image)
        axis.set_title(view_title, fontsize=9)
        axis.axis("off")
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=90)
    plt.close(figure)
    return path
