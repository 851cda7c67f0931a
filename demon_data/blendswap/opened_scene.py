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
from .annotation_preview import write_preview
from .free_space import FreeSpace
from .sampling import PairOptions, PairSampler, SampledPair, measure_free_space, scene_sampler
from .space import SceneSpace, scene_meshes
from .scene_cameras import SceneCamera

PREVIEW_SIZE = (256, 192)


@dataclass
class OpenedScene:
    state: object  # the renderer's state of the scene
    space: SceneSpace | None  # what camera rays meet (the checks); None when the scene has no triangles
    changes: str = ""  # what was changed so that it renders as its author meant (OpenedFile.changes)
    cameras: tuple = ()  # SceneCamera: the scene's own perspective cameras, the active one first
    other_cameras: tuple = ()  # "NAME (why)": cameras not used (orthographic, the startup camera nobody placed)
    panoramic: tuple = ()  # SceneCamera: its panoramic cameras (where it is seen from, not what it shows)
    metres_per_unit: float | None = None  # as the file states it (None: it does not)
    bounds: SceneSpace | None = None  # what camera rays meet, and window panes: what stops a camera (its free space)


def open_scene(path) -> OpenedScene:
    """Open ``path`` (InputError when it does not open) the way ``render-blendswap`` does, and export
    its triangles."""
    renderer = scene_file_renderer_for(PRESETS["blendswap"].defaults)
    try:
        opened = renderer.open(path)
    except SceneLoadError as error:
        raise InputError(str(error)) from None
    state = opened.state
    rays, stops = scene_meshes(renderer, opened)
    space = SceneSpace(rays) if len(rays.faces) else None
    bounds = None if space is None else space if stops is rays else SceneSpace(stops)
    cameras = [SceneCamera(*camera) for camera in renderer.cameras(state)]
    return OpenedScene(state, space, opened.changes, cameras=tuple(c for c in cameras if c.kind == "perspective"),
                       other_cameras=tuple(renderer.other_cameras(state)), bounds=bounds,
                       panoramic=tuple(c for c in cameras if c.kind == "panoramic"),
                       metres_per_unit=opened.metres_per_unit)


def free_space_of(scene: OpenedScene, annotation: Annotation) -> FreeSpace:
    """The free space ``render-blendswap`` would measure for ``annotation`` (its checks and its sampler)."""
    return measure_free_space(scene.bounds, annotation, PairOptions())


def preview_sampler(scene: OpenedScene, annotation: Annotation, free: FreeSpace | None = None) -> PairSampler:
    """The sampler ``render-blendswap`` would use, at the preview size (framed by the scene cameras
    the annotation names; InputError where the scene lacks one), on ``free`` where it was measured
    already (:func:`free_space_of`)."""
    free = free_space_of(scene, annotation) if free is None else free
    try:
        return scene_sampler(scene.space, free, annotation, scene.cameras + scene.panoramic, *PREVIEW_SIZE)
    except ValueError as error:
        raise InputError(f"{annotation.scene_file}: {error}") from None


def sample_preview_pairs(scene: OpenedScene, annotation: Annotation, count: int, seed: int = 0,
                         free: FreeSpace | None = None):
    """Up to ``count`` checked pairs at the preview size, and the sampler (its rejection counts and free space)."""
    sampler = preview_sampler(scene, annotation, free)
    return sampler.sample_pairs(np.random.default_rng(seed), count), sampler


def preview(path, scene: OpenedScene, annotation: Annotation, pairs: list[SampledPair], samples: int = 16,
            free: FreeSpace | None = None):
    """Write the preview PNG; the view is rendered as ``render-blendswap`` renders, at ``samples``
    Cycles samples per pixel (``free``: the annotation's free space, where measured already)."""
    settings = PRESETS["blendswap"].settings(samples=samples)
    view = (render_view(scene.state, pairs[0].camera1, settings, exposed(scene, annotation, settings, free))
            if pairs else None)
    return write_preview(path, scene.space, annotation, pairs, view)


def exposed(scene: OpenedScene, annotation: Annotation, settings, free: FreeSpace | None = None):
    """The annotation's overrides with the exposure ``render-blendswap`` would use (probes unless set)."""
    sampler = preview_sampler(scene, annotation, free)
    exposure = scene_exposure(scene_file_renderer_for(settings), scene.state, sampler, annotation, 0, 0, True)
    return replace(annotation.overrides, exposure=exposure["stops"])


def render_view(state, camera, settings, overrides):
    """One 8-bit view of the opened scene ``state`` with the annotation's ``overrides``, rendered with
    ``settings`` as ``render-blendswap`` renders (for previews)."""
    renderer = scene_file_renderer_for(settings)
    renderer.configure(state, camera.width, camera.height, overrides)
    return renderer.render(state, [camera])[0].image
