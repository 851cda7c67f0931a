"""Blender behind the renderer interfaces (:mod:`demon_data.scenes.renderer`): the entry point of rendering.

``render-scenes11`` builds Blender state from a scene description
(:meth:`BlenderRenderer.build`); ``render-blendswap`` opens a .blend prepared for Cycles
(:meth:`BlenderRenderer.open`), exports what the camera sampler needs of it
(:meth:`BlenderRenderer.triangles`, :meth:`BlenderRenderer.cameras`), sets its exposure from
probe renders (:meth:`BlenderRenderer.probe_exposure`) and configures it with its annotation's
overrides (:meth:`BlenderRenderer.configure`). Either way :meth:`BlenderRenderer.render` renders
the cameras to EXR files in a scratch folder (in memory where ``/dev/shm`` exists) and reads
them back as images, planar depth and normals. Importing this module does not import bpy;
the methods do.
"""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

from demon_data.timing import timed

from . import exposure
from demon_data.scenes.renderer import OpenedFile, RenderedView
from .render_settings import RenderSettings

#: Transparent surfaces a camera ray may pass in a .blend scene (panes have two faces each).
TRANSPARENT_BOUNCES = 16


class BlenderRenderer:
    """Renders with ``settings`` (:class:`render.render_settings.RenderSettings`)."""

    def __init__(self, settings: RenderSettings):
        self.settings = settings

    def build(self, description, width: int, height: int, timings: dict | None = None):
        """Reset Blender, build the scene description, bake Workbench's textures, configure the views."""
        from . import bake, blender_render, blender_state

        timings = {} if timings is None else timings
        with timed(timings, "build"):
            state = blender_state.build_scene(description)
        if self.settings.engine == "workbench" and self.settings.workbench_texture_size:
            with timed(timings, "bake"):
                bake.bake_textures(state, description, self.settings.workbench_texture_size, self.settings.threads)
        with timed(timings, "build"):
            blender_render.configure(state, self.settings, width, height)
        return state

    def open(self, path) -> OpenedFile:
        """Open the .blend ``path`` (replacing Blender's state; :class:`demon_data.scenes.renderer.SceneLoadError`
        where it does not open) and prepare it for Cycles (:mod:`render.scene_fixes`)."""
        from .blend_file import glass_materials, open_scene
        from .scene_fixes import prepare_for_cycles

        state = open_scene(path)
        fixes = prepare_for_cycles(state)
        units = state.unit_settings
        return OpenedFile(state, fixes.summary, frozenset(fixes.see_through),
                          frozenset(glass_materials(fixes.see_through)),
                          None if units.system == "NONE" else float(units.scale_length))

    def triangles(self, state, leave_out=frozenset(), one_sided=frozenset()):
        """The render-visible triangles of the opened ``state`` but those of the materials ``leave_out``,
        those of ``one_sided`` marked (:func:`render.blend_file.scene_triangles`)."""
        from .blend_file import scene_triangles

        return scene_triangles(state, leave_out, one_sided)[0]

    def cameras(self, state) -> list[tuple]:
        """The scene's perspective cameras, the active one first (:func:`render.blend_file.scene_cameras`)."""
        from .blend_file import scene_cameras

        return scene_cameras(state)

    def other_cameras(self, state) -> list[str]:
        """The scene's other cameras, ``"NAME (kind)"`` (:func:`render.blend_file.other_cameras`)."""
        from .blend_file import other_cameras

        return other_cameras(state)

    def configure(self, state, width: int, height: int, overrides, keep_scene_settings: bool = False,
                  persistent: bool = True) -> None:
        """Output, engine and sampling of an opened .blend, then the annotation's light and exposure tweaks.

        Every property this sets comes from these settings or from the file as it was opened
        (:class:`render.blend_file.AsLoaded`), never from what configured ``state`` before (the
        exposure probes do, at their own settings). With ``keep_scene_settings`` only what reading
        the views back needs comes from these settings; the scene's own sampling, bounces,
        denoising and colour management stay as its author left them. With ``persistent`` Cycles
        keeps the synchronised scene (meshes, textures, BVH) between the views: only the camera
        moves, and a real interior takes longer to synchronise than to render.
        """
        from . import blender_render
        from .blend_file import AsLoaded, apply_overrides

        loaded = AsLoaded.of(state)
        asked = (blender_render.output_fields(width, height, "CYCLES", self.settings.normals) if keep_scene_settings
                 else blender_render.render_fields(self.settings, width, height))
        fields = {**loaded.fields, **asked}
        # Camera rays pass glass made invisible (render.glass: both faces of every pane) and the
        # culled back faces of real scenes; a path that runs out of transparent bounces is black.
        fields["cycles.transparent_max_bounces"] = max(fields["cycles.transparent_max_bounces"], TRANSPARENT_BOUNCES)
        fields["render.use_persistent_data"] = persistent
        blender_render.assign(state, fields)
        apply_overrides(state, overrides, loaded)

    def probe_exposure(self, state, cameras, overrides) -> tuple[float, float]:
        """``(stops, median)``: the exposure of the opened ``state`` from probe renders of ``cameras``
        (their poses, at the probe size; :mod:`render.exposure`), and the probes' median luminance before it."""
        from . import blender_render

        probe = BlenderRenderer(exposure.probe_settings(self.settings))
        probes = exposure.probe_cameras(cameras)
        probe.configure(state, probes[0].width, probes[0].height, replace(overrides, exposure=0.0))
        with tempfile.TemporaryDirectory(prefix="demon-exposure-") as directory:
            return exposure.probe_stops(blender_render.render_views(state, probes, probe.settings, directory))

    def render(self, state, cameras, timings: dict | None = None, *, depth: bool = True) -> list[RenderedView]:
        """Render ``cameras`` in the configured ``state`` and read the views back (Blender always
        gives depth); ``timings`` gains the render stages and ``readback``."""
        from . import blender_render, exr

        timings = {} if timings is None else timings
        scratch = "/dev/shm" if Path("/dev/shm").is_dir() else None
        with tempfile.TemporaryDirectory(prefix="demon-render-", dir=scratch) as directory:
            paths = blender_render.render_views(state, cameras, self.settings, directory, timings)
            with timed(timings, "readback"):
                return [exr.read_render(path, camera, self.settings.normals) for path, camera in zip(paths, cameras)]


def save_scene(description, path) -> Path:
    """Build the scene description and save it as the .blend file ``path``."""
    from . import blender_render, blender_state

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blender_state.build_scene(description)
    with blender_render.silenced():  # "Info: Saved as ..." would break the progress bar
        blender_state.save_blend(path)
    return path
