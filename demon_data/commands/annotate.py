"""``demon-data annotate``: propose camera and look-at volumes for a .blend scene, with a preview.

Opens the scene in Blender and measures where a camera can stand: clear of every surface by
--clearance, in the space the scene's own cameras stand in (perspective and panoramic ones; not
Blender's startup camera left where the startup file puts it), within sight of them and of their
height; where no camera stands in clear space, the largest room a person could stand in (clear
space over the ground at eye height, walled and covered), else the largest such space. Nothing
here reads which way a triangle faces: real scenes have one-sided walls and flipped normals. The
camera volumes cover that space seen from above; the look-at volumes hold what the deciding
cameras show (else the furnished part of the room), and where perspective cameras decided,
render-blendswap keeps only views that share at least --min-shared of their pixels with what one
of them sees. It writes the annotation (with the file's sha256) and a preview PNG (the volumes
from above, a few sampled pairs and one rendered view). Check the preview, adjust the boxes in
the JSON if needed, and validate the result with ``demon-data check-annotations``.

Where no preview pair passes the sampler's checks, render-blendswap would make nothing from the annotation: the
annotation and the preview are written all the same (adjust the volumes there), and after its summary annotate
exits with status 2 and one line naming the main rejection (the most frequent reason that cost pairs, its count and
share) and what to change.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from render import require_bpy

from ..errors import InputError
from . import common
from .generated_options import add_settings_options, settings_from_args


def register(subparsers) -> None:
    from ..blendswap.free_space import FreeSpaceOptions
    from ..blendswap.proposal import ProposalOptions

    parser = subparsers.add_parser(
        "annotate",
        help="propose the camera and look-at volumes of a .blend scene and write a preview",
        description=__doc__.split("\n\n", 1)[1],
    )
    parser.add_argument("scene", type=Path, help="the .blend file")
    parser.add_argument("--out", type=Path, required=True, help="annotation file to write (e.g. annotations/NAME.json)")
    parser.add_argument("--preview", type=Path, default=None, help="preview PNG (default: beside --out, NAME.png)")
    parser.add_argument("--scene-file", default=None,
                        help="the scene's path relative to the scene directory given to render-blendswap (default: its file name)")
    parser.add_argument("--name", default=None, help="scene name in sample keys (default: the file's stem)")
    parser.add_argument("--metres-per-unit", type=common.bounded(float, minimum=0), default=None,
                        help="metres per scene unit, or 0 when unknown (samples then say metric_scale false; "
                             "default: the scene's own unit scale)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing annotation")
    parser.add_argument("--preview-pairs", type=common.count, default=8, help="camera pairs drawn in the preview (default 8)")
    parser.add_argument("--samples", type=common.count, default=16, help="Cycles samples of the preview view (default 16)")
    for title, options in (("free space (metres; scene units where the unit is unknown)", FreeSpaceOptions),
                           ("volumes", ProposalOptions)):
        add_settings_options(parser.add_argument_group(title), options)
    parser.set_defaults(func=run)


def run(args) -> int:
    from ..annotations.checks import looks_like_blend
    from ..annotations.format import load_annotation
    from ..blendswap.free_space import FreeSpaceOptions
    from ..blendswap.opened_scene import open_scene, preview, sample_preview_pairs
    from ..blendswap.proposal import ProposalOptions, propose
    from ..blendswap.shortfall import main_rejection
    from ..hashing import sha256_of

    require_bpy()
    if not args.scene.is_file():
        raise InputError(f"{args.scene}: scene file not found")
    if not looks_like_blend(args.scene):
        raise InputError(f"{args.scene}: not a .blend file")
    if args.out.exists() and not args.force:
        raise InputError(f"{args.out}: exists (it may hold your adjustments); pass --force to overwrite")
    options, free_options = (kind(**settings_from_args(args, kind)) for kind in (ProposalOptions, FreeSpaceOptions))
    scene = open_scene(args.scene)
    if scene.space is None:
        raise InputError(f"{args.scene}: the scene has no render-visible geometry")
    metres, unit_note = _metres_per_unit(args, scene)
    try:
        proposal = propose(scene.space, scene.bounds, scene.cameras + scene.panoramic, args.scene_file or args.scene.name,
                           sha256_of(args.scene), metres, options, free_options)
    except ValueError as error:
        raise InputError(f"{args.scene}: no volumes proposed: {error}") from None
    annotation = dataclasses.replace(proposal.annotation, name=args.name or args.scene.stem)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    partial = args.out.with_suffix(args.out.suffix + ".part")
    partial.write_text(annotation.dumps())
    os.replace(partial, args.out)
    annotation = load_annotation(args.out)  # what a render reads: the volumes rounded as the file holds them
    pairs, sampler = sample_preview_pairs(scene, annotation, args.preview_pairs)
    preview_path = preview(args.preview or args.out.with_suffix(".png"), scene, annotation, pairs, args.samples,
                           sampler.free_space)
    _print_summary(args, scene, proposal, annotation, unit_note)
    rejected = ", ".join(f"{k} {v}" for k, v in sorted(sampler.rejections.items())) or "none"
    print(f"  {len(pairs)} of {args.preview_pairs} preview pairs sampled (rejections: {rejected}); preview: {preview_path}")
    if not pairs:
        main = main_rejection(sampler.rejections)
        raise InputError(f"{args.out}: written, but 0 of {args.preview_pairs} preview pairs sampled; "
                         f"{main.text() if main else 'no rejection recorded'}")
    return 0


def _metres_per_unit(args, scene) -> tuple[float | None, str]:
    """The unit: as the user states it, else the scene's own unit scale (Blender's), said either way."""
    if args.metres_per_unit is not None:
        value = args.metres_per_unit or None
        return value, "as given" if value else "unknown (given as 0): lengths in scene units"
    if scene.metres_per_unit is None:
        return None, "the file states no unit; --metres-per-unit gives it: lengths in metres are read as scene units"
    return scene.metres_per_unit, "the scene's own unit scale"


def _print_summary(args, scene, proposal, annotation, unit_note: str) -> None:
    free = proposal.free_space
    unit = "m" if annotation.metres_per_unit else "units"
    area = free.floor_area * (annotation.metres_per_unit or 1.0) ** 2
    print(f"{args.out}: camera space: {free.evidence}; {area:.1f} square {unit} of floor, camera boxes "
          f"{', '.join(_size(box) for box in annotation.camera_volumes)}, look-at boxes "
          f"{', '.join(_size(box) for box in annotation.look_at_volumes)} (yaw {proposal.yaw_deg:.1f} deg)")
    scale = f"{annotation.metres_per_unit} metres per unit" if annotation.metres_per_unit else "unknown"
    print(f"  scale: {scale} ({unit_note})")
    if annotation.framing is not None:
        print(f"  views must share at least {100 * annotation.framing.min_shared:.0f}% of their pixels with what camera "
              f"{' or '.join(annotation.framing.cameras)} sees")
    names = [camera.name for camera in scene.cameras + scene.panoramic]
    print(f"  cameras: {', '.join(names) or 'none'}" + (f"; deciding: {', '.join(free.cameras)}" if free.cameras else ""))
    for line in (*free.unused, *scene.other_cameras):
        print(f"  not used: {line}")
    tilted = _tilted_up(scene.cameras)
    if tilted:
        print(f"  assumed: +z is up (Blender's); the scene's cameras hold {tilted} up: views are sampled upright "
              f"in z, turned against theirs")
    print(f"  for Cycles: {scene.changes}")


def _tilted_up(cameras) -> str | None:
    """The world axis the scene's perspective cameras all hold up, where it is not +z (a scene modelled Y-up)."""
    import numpy as np

    ups = [np.asarray(camera.rotation, float)[:, 1] for camera in cameras]
    if not ups or any(up[2] > 0.7 for up in ups):
        return None
    mean = np.mean(ups, 0)
    axis = int(np.argmax(np.abs(mean)))
    return ("-" if mean[axis] < 0 else "+") + "xyz"[axis]


def _size(box) -> str:
    return " x ".join(f"{v:.2f}" for v in box.size)
