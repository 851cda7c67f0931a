"""``render-scenes11 --scene-views K``: one scene record per procedural scene (docs/scenes.md,
"Rendered scenes").

The scene's cameras are an N-view sample's, N = K: a key camera and its first source camera
drawn as a pair is, each further source drawn like camera 2 against the key camera with the
same checks and kept apart from the other sources (:mod:`demon_data.scenes.cameras`); where a
source runs out of attempts the scene keeps the ones that grew (at most K views, at least
two). Each camera is rendered once, with its depth, and every ordered pair of the views is
measured (:func:`demon_data.pairs.scene_measures.measure_rendered`); the verdict is the
sampler's visibility check (``min_visible``, occlusion tested) on the stored views.
"""

from __future__ import annotations

import numpy as np

from ..pairs.scene_measures import measure_rendered
from ..sample import Sample, View
from ..scene_record import SceneRecord
from ..scenes.camera_sampler import draw_pairs

#: The verdict of a pair the visibility check rejects: the sampler's counter name for it.
LOW_VISIBILITY = "low visibility"


def scene_cameras(sampler, rng, params) -> list[list]:
    """The one group of a scene's checked pairs (key camera first in each), or none where its
    first pair gave up; drawn, counted and recorded as one sample draw."""
    return draw_pairs(lambda generator: sampler.grown_sources(generator, params.scene_views,
                                                              params.source_separation)[0] or None,
                      rng, 1, sampler.rejections)


def scene_record(params, scene, group, rendered, generator: dict, source: str) -> Sample:
    """The scene record of the pairs ``group`` (the key camera's with each source) rendered as
    ``rendered`` (key view first): every view with its depth, the key view with its normals
    where ``render.normals`` asks (as for a pair's view 1)."""
    cameras = [group[0].camera1, *(pair.camera2 for pair in group)]
    views = [View(view.image, np.asarray(camera.K), f"{number:02d}", np.asarray(camera.R), np.asarray(camera.t),
                  view.depth, view.normals if params.render.normals and number == 0 else None)
             for number, (camera, view) in enumerate(zip(cameras, rendered))]
    matrices, verdict = measure_rendered(views, params.cameras.min_visible, LOW_VISIBILITY)
    return Sample(views=views, source=source, scene=scene.name, metric_scale=False, motion_known=True,
                  generator=generator, scene_record=SceneRecord(matrices, verdict))
