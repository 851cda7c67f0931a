"""Views judged by what they show: the sampler's content criterion.

A view a person would keep shows the scene: depth spread across the frame, several surfaces,
not a wall or a shelf from a hand's width, not mostly sky or backdrop. Each is measured on the
sampler's check ray cast (:mod:`demon_data.scenes.raycast`, planar depth):

- ``backdrop``: the share of rays that escape, or meet something farther than
  ``backdrop_distance`` (a sky dome, a landscape around the set; see :func:`backdrop_distance`);
- ``near``: the share of pixels nearer than ``near`` metres;
- ``depth_span``: the 90th over the 10th percentile of the depth of the other pixels;
- ``surfaces``: how many orientations (normals folded to one hemisphere, as real scenes' normals
  point either way, in bins of about 30 degrees) each hold at least ``surface_share`` of them.

A view is rejected as ``mostly_backdrop``, ``close_up``, ``flat_depth`` or ``one_surface``
beyond the options' limits. Where the scene has cameras of its own, their views are the
reference (:meth:`ContentLimits.relaxed_by`): a limit an author's view itself breaks is
loosened to what that view measures, so an author who frames the sky or a close shelf keeps it.

The defaults were chosen on two of the real scenes (docs/blendswap.md, "Views judged by what
they show") and are reported on the others.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..scenes import raycast
from ..setting_fields import FRACTION, NON_NEGATIVE, limited

#: Normal bins: the 26 directions to a cube's faces, edges and corners, folded to one hemisphere (13).
_BINS = np.array([[x, y, z] for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1)
                  if (x, y, z) > (0, 0, 0)], float)
_BINS /= np.linalg.norm(_BINS, axis=1, keepdims=True)


@dataclass
class ContentLimits:
    """The content criterion's limits (``near`` in metres, scene units where the unit is unknown)."""

    max_backdrop: float = limited(0.5, FRACTION)  # reject a view with a larger share of sky or backdrop
    near: float = limited(0.5, NON_NEGATIVE)  # metres: nearer pixels count as close
    max_near: float = limited(0.5, FRACTION)  # reject a view with a larger share of close pixels
    min_depth_span: float = limited(2.0, {"minimum": 1})  # reject a view whose depth spans less (90th / 10th percentile)
    min_surfaces: int = limited(2, {"minimum": 0})  # reject a view showing fewer orientations
    surface_share: float = limited(0.1, FRACTION)  # an orientation counts when it holds this share of the hits

    def relaxed_by(self, references: list[dict]) -> ContentLimits:
        """The limits loosened to what the scene's own cameras' views measure (``references``, :func:`measure`)."""
        if not references:
            return self
        return replace(self,
                       max_backdrop=max(self.max_backdrop, *(r["backdrop"] for r in references)),
                       max_near=max(self.max_near, *(r["near"] for r in references)),
                       min_depth_span=min(self.min_depth_span, *(r["depth_span"] or 1.0 for r in references)),
                       min_surfaces=min(self.min_surfaces, *(r["surfaces"] for r in references)))


def backdrop_distance(free_space, factor: float = 2.0) -> float:
    """What lies farther than ``factor`` times the diagonal of the free space's grid box (what the scene's
    cameras see, or the scene without its enclosing shells) is backdrop."""
    extent = np.array(free_space.spaces.shape) * free_space.cell
    return factor * float(np.linalg.norm(extent))


def measure(cast: raycast.RayCast, mesh, backdrop: float, near_units: float, surface_share: float = 0.1) -> dict:
    """The content measures of one check view (see the module docstring)."""
    depth = cast.depth.ravel()
    scene = np.isfinite(depth) & (cast.distance.ravel() <= backdrop)
    shown = depth[scene]
    measures = {"backdrop": float(1 - scene.mean()), "near": float((shown < near_units).sum() / depth.size),
                "depth_span": None, "surfaces": 0}
    if len(shown):
        low, high = np.percentile(shown, [10, 90])
        measures["depth_span"] = float(high / max(low, 1e-9))
        normals = mesh.face_normals[cast.triangle.ravel()[scene]]
        bins = np.argmax(np.abs(normals @ _BINS.T), axis=1)
        measures["surfaces"] = int((np.bincount(bins, minlength=len(_BINS)) >= surface_share * len(shown)).sum())
    return measures


def rejection(measures: dict, limits: ContentLimits) -> str | None:
    """Why a view's content makes it one a person would not keep, or None."""
    if measures["backdrop"] > limits.max_backdrop:
        return "mostly_backdrop"
    if measures["near"] > limits.max_near:
        return "close_up"
    if measures["depth_span"] is not None and measures["depth_span"] < limits.min_depth_span:
        return "flat_depth"
    if measures["surfaces"] < limits.min_surfaces:
        return "one_surface"
    return None
