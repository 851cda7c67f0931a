"""How to render, and each renderer's defaults: one dataclass and its presets (no bpy here).

:class:`RenderSettings` is what the Blender backend reads; a field with ``help`` in its
metadata can become a command-line flag (``demon_data/commands/generated_options.py`` writes them, its
metadata keys are described there). :data:`PRESETS` holds each renderer's defaults and the
fields its command offers, so a renderer states its defaults once and the flags, the help
and the recorded options follow from them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from demon_data.scenes.backends import BACKENDS, scene_file_engines

#: The engines of the registered backends (:mod:`demon_data.scenes.backends`).
ENGINES = tuple(BACKENDS)
WORKBENCH_AA = ("OFF", "FXAA", "5", "8", "11", "16", "32")


@dataclass
class RenderSettings:
    """How to render: engine, sampling and which extra passes to read back.

    ``threads`` is fixed per worker so that output never depends on the worker count;
    ``seed`` fixes Cycles' sampling pattern so renders are reproducible.
    """

    engine: str = field(default="cycles", metadata={"choices": ENGINES, "help": (
        "Cycles path tracing, the fast Workbench (textures baked per scene, studio lighting), or another "
        "registered backend")})
    # 256 x 192 Scenes11 views: about 32 dB PSNR against 256 samples at 12 samples
    samples: int = field(default=12, metadata={"minimum": 1, "help": "Cycles samples per pixel"})
    max_bounces: int = field(default=2, metadata={"option": "bounces", "minimum": 0, "help": (
        "Cycles maximum light bounces (the diffuse and glossy ones are capped at it)")})
    diffuse_bounces: int = 1
    glossy_bounces: int = 1
    denoise: bool = field(default=False, metadata={"help": "run OpenImageDenoise on Cycles renders"})
    clamp_indirect: float = 5.0
    persistent_data: bool = False  # keep Cycles' scene sync and BVH between the views of one scene
    adaptive_threshold: float = 0.0  # Cycles' adaptive sampling noise threshold (0: every pixel gets all samples)
    adaptive_min_samples: int = 0  # samples before adaptive sampling may stop a pixel (0: Cycles' automatic)
    # Cycles' light tree: helps scenes with many lights
    light_tree: bool = field(default=True, metadata={"help": "Cycles' light tree"})
    # Workbench anti-aliasing: OFF, FXAA (one sample, filtered), 5, 8, 11, 16, 32
    workbench_aa: str = field(default="FXAA", metadata={"choices": WORKBENCH_AA,
                                                        "help": "Workbench anti-aliasing samples"})
    workbench_texture_size: int = field(default=256, metadata={"minimum": 0, "help": (
        "side in pixels of the image the procedural textures are baked into once per scene, so Workbench shows "
        "them (the ground gets twice that); 0: one flat colour per object")})
    pixel_filter_width: float = 1.5
    seed: int = 0
    threads: int = 1
    normals: bool = field(default=False, metadata={"help": "also store camera-frame normals of view 1"})
    # Camera clipping range (scene units). Nearer than clip_start is invisible; a larger
    # clip_start makes Workbench's depth buffer (but not Cycles' Z) more precise.
    clip_start: float = field(default=0.05, metadata={"above": 0, "help": (
        "camera near clipping distance, scene units")})
    clip_end: float = 1e4

    def __post_init__(self):
        if self.engine not in ENGINES:
            raise ValueError(f"unknown engine {self.engine!r}; choose one of {', '.join(ENGINES)}")
        if self.workbench_aa not in WORKBENCH_AA:
            raise ValueError(f"workbench anti-aliasing must be OFF, FXAA, 5, 8, 11, 16 or 32, not {self.workbench_aa!r}")
        if self.workbench_texture_size < 0:
            raise ValueError(f"the workbench texture size must be >= 0, not {self.workbench_texture_size}")
        if self.normals and self.engine == "workbench":
            raise ValueError("the workbench engine has no normal pass; render normals with cycles")

    def recorded(self) -> dict:
        """The settings that decide the pixels, as the manifest and every sample record them
        (the worker's thread count and the run's seed are recorded elsewhere or not at all)."""
        return {k: v for k, v in dataclasses.asdict(self).items() if k not in ("seed", "threads")}


@dataclass(frozen=True)
class RenderPreset:
    """A renderer's defaults, the fields its command offers as flags and why a default is what it is."""

    defaults: RenderSettings
    options: tuple[str, ...]
    reasons: dict = field(default_factory=dict)  # field name -> why this renderer's default (shown in --help)
    help: dict = field(default_factory=dict)  # field name -> this renderer's help text instead of the field's

    def settings(self, **values) -> RenderSettings:
        """The defaults with ``values`` (the command line's) applied.

        ``max_bounces`` (``--bounces``) also caps the diffuse and glossy bounces at the
        preset's: fewer bounces in all never leave more of one kind.
        """
        bounces = values.get("max_bounces", self.defaults.max_bounces)
        capped = {"diffuse_bounces": min(bounces, self.defaults.diffuse_bounces),
                  "glossy_bounces": min(bounces, self.defaults.glossy_bounces)}
        return dataclasses.replace(self.defaults, **{**capped, **values})


PRESETS = {
    # One sun and a sky: few samples and bounces suffice, and the light tree only costs time.
    "scenes11": RenderPreset(
        RenderSettings(light_tree=False),
        ("engine", "samples", "max_bounces", "denoise", "light_tree", "normals", "workbench_aa",
         "workbench_texture_size"),
        reasons={"light_tree": "with one sun and a sky it only costs time"},
        help={"normals": "also store camera-frame normals of view 1 (cycles only)"},
    ),
    # Interiors lit by lamps: more bounces, denoised at fewer samples.
    "blendswap": RenderPreset(
        RenderSettings(samples=8, max_bounces=3, diffuse_bounces=2, glossy_bounces=2, denoise=True),
        ("engine", "samples", "max_bounces", "denoise", "normals", "clip_start"),
        reasons={"samples": "denoised, 36 dB against 16 on a real interior for three quarters of the time",
                 "denoise": "interiors lit by lamps are noisy at 8 samples"},
        help={"denoise": "run OpenImageDenoise on the renders",
              "engine": f"an engine whose backend renders .blend scenes: {', '.join(scene_file_engines())}"},
    ),
}
