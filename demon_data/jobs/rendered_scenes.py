"""The renderers' scene records (``render-scenes11`` and ``render-blendswap --scene-views K``;
docs/scenes.md, "Rendered scenes").

A scene's cameras are an N-view sample's, N = K: a key camera and its first source camera
drawn as a pair is, each further source drawn like camera 2 against the key camera with the
same checks and kept apart from the other sources; where a source runs out of attempts the
scene keeps the ones that grew (at most K views, at least two:
:meth:`demon_data.scenes.camera_sampler.CameraSampler.sample_scenes`). Each camera is rendered
once, with its depth, and every ordered pair of the views is measured
(:func:`demon_data.pairs.scene_measures.measure_rendered`); the verdict is the sampler's
visibility check (``min_visible``, occlusion tested) on the stored views.
"""

from __future__ import annotations

import numpy as np

from ..pairs.scene_measures import measure_rendered
from ..sample import Sample, View
from ..scene_record import SceneRecord

#: The verdict of a pair the visibility check rejects: the samplers' counter name for it.
LOW_VISIBILITY = "low visibility"


def scene_record(group, rendered, generator: dict, *, min_visible: float, normals: bool, frame: str = "",
                 scale: float | None = None, **sample) -> Sample:
    """The scene record of the pairs ``group`` (the key camera's with each source) rendered as
    ``rendered`` (key view first): every view with its depth, named ``{frame}00``,
    ``{frame}01``, ..., the key view with its normals where ``normals`` asks (as for a pair's
    view 1); depths and camera positions times ``scale`` where given (metres per scene unit).
    ``sample``: the record's ``source``, ``scene`` and ``metric_scale``."""
    cameras = [group[0].camera1, *(pair.camera2 for pair in group)]
    views = [_view(f"{frame}{number:02d}", camera, view, normals and number == 0, scale)
             for number, (camera, view) in enumerate(zip(cameras, rendered))]
    matrices, verdict = measure_rendered(views, min_visible, LOW_VISIBILITY)
    return Sample(views=views, motion_known=True, generator=generator, scene_record=SceneRecord(matrices, verdict),
                  **sample)


def _view(frame: str, camera, rendered, normals: bool, scale: float | None) -> View:
    depth, t = rendered.depth, np.asarray(camera.t)
    if scale is not None:
        depth, t = (depth * scale).astype(np.float32), t * scale
    return View(rendered.image, np.asarray(camera.K), frame, np.asarray(camera.R), t, depth,
                rendered.normals if normals else None)
