"""What ``annotate`` and ``check-annotations`` share: a scene opened by the scene-file renderer
``render-blendswap`` renders with (:func:`demon_data.jobs.renderers.scene_file_renderer_for`), its
free space, and a preview with sampled pairs and one rendered view (renders in this process)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from render.render_settings import PRESETS

from ..annotations.format import Annotation
from ..errors import InputError
from ..jobs.renderers import scene_file_renderer_for
from ..scenes.renderer import SceneLoadError
from .exposure import scene_exposure
from .framing import framing_of
from .annotation_preview import write_preview
from .sampling import PairOptions, PairSampler, SampledPair
from .space import SceneSpace
from .stage import SceneCamera

PREVIEW_SIZE = (256, 192)


@dataclass
class OpenedScene:
    state: object  # the renderer's state of the scene
    space: SceneSpace | None  # what camera rays meet (the checks); None when the scene has no triangles
    changes: str = ""  # what was changed so that it renders as its author meant (OpenedFile.changes)
    structure: SceneSpace | None = None  # every render-visible triangle, panes and culled boxes too (finds rooms)
    cameras: tuple = ()  # SceneCamera: the scene's own perspective cameras, the active one first
    other_cameras: tuple = ()  # "NAME (orthographic)": cameras not used
    bounds: SceneSpace | None = None  # what camera rays meet, and window panes (bounds the cameras' volumes)


def open_scene(path) -> OpenedScene:
    """Open ``path`` (InputError when it does not open) the way ``render-blendswap`` does, and export
    its triangles."""
    renderer = scene_file_renderer_for(PRESETS["blendswap"].defaults)
    try:
        opened = renderer.open(path)
    except SceneLoadError as error:
        raise InputError(str(error)) from None
    state, see_through = opened.state, opened.see_through
    mesh = renderer.triangles(state, see_through)
    space = SceneSpace(mesh) if len(mesh.faces) else None
    structure = SceneSpace(renderer.triangles(state)) if see_through and space is not None else space
    culled = see_through - opened.panes
    bounds = (space if not opened.panes or space is None else structure if not culled
              else SceneSpace(renderer.triangles(state, culled)))
    cameras = tuple(SceneCamera(*camera) for camera in renderer.cameras(state))
    return OpenedScene(state, space, opened.changes, structure, cameras, tuple(renderer.other_cameras(state)), bounds)


def preview_sampler(scene: OpenedScene, annotation: Annotation) -> PairSampler:
    """The sampler ``render-blendswap`` would use, at the preview size (framed by the scene cameras
    the annotation names; InputError where the scene lacks one)."""
    try:
        framing = framing_of(annotation, scene.space, scene.cameras)
    except ValueError as error:
        raise InputError(f"{annotation.scene_file}: {error}") from None
    return PairSampler(scene.space, annotation, *PREVIEW_SIZE, PairOptions(), framing=framing)


def sample_preview_pairs(scene: OpenedScene, annotation: Annotation, count: int, seed: int = 0):
    """Up to ``count`` checked pairs at the preview size, and the sampler (its rejection counts)."""
    sampler = preview_sampler(scene, annotation)
    return sampler.sample_pairs(np.random.default_rng(seed), count), sampler


def preview(path, scene: OpenedScene, annotation: Annotation, pairs: list[SampledPair], samples: int = 16,
            rooms=()):
    """Write the preview PNG; the views are rendered as ``render-blendswap`` renders, at ``samples``
    Cycles samples per pixel.

    ``rooms`` (``(label, annotation)`` pairs, the other proposed rooms) are drawn in the top view,
    each with one view rendered from a pair sampled in it.
    """
    settings = PRESETS["blendswap"].settings(samples=samples)
    view = render_view(scene.state, pairs[0].camera1, settings, exposed(scene, annotation, settings)) if pairs else None
    room_views = []
    for label, room in rooms:
        room_pairs, _ = sample_preview_pairs(scene, room, 1)
        if room_pairs:
            room_views.append((f"a view from {label}", render_view(scene.state, room_pairs[0].camera1, settings,
                                                                    exposed(scene, room, settings))))
    return write_preview(path, scene.space, annotation, pairs, view,
                         other_rooms=[(label, room.camera_volumes) for label, room in rooms], room_views=room_views)


def exposed(scene: OpenedScene, annotation: Annotation, settings):
    """The annotation's overrides with the exposure ``render-blendswap`` would use (probes unless set)."""
    sampler = preview_sampler(scene, annotation)
    exposure = scene_exposure(scene_file_renderer_for(settings), scene.state, sampler, annotation, 0, 0, True)
    return replace(annotation.overrides, exposure=exposure["stops"])


def render_view(state, camera, settings, overrides):
    """One 8-bit view of the opened scene ``state`` with the annotation's ``overrides``, rendered with
    ``settings`` as ``render-blendswap`` renders (for previews)."""
    renderer = scene_file_renderer_for(settings)
    renderer.configure(state, camera.width, camera.height, overrides)
    return renderer.render(state, [camera])[0].image
