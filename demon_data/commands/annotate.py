"""``demon-data annotate``: propose camera and look-at volumes for a .blend scene, with a preview.

Opens the scene in Blender, finds its floor, ceiling and orientation, and proposes one
camera volume (free space above the floor, away from every surface) and one look-at volume
(the furnished region), then writes the annotation (with the file's sha256) and a preview
PNG: a top view with the volumes and a few sampled camera pairs drawn, and one sampled view
rendered. Check the preview, adjust the boxes in the JSON if needed, and validate the
result with ``demon-data check-annotations``.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os
from pathlib import Path

from ..errors import InputError


def register(subparsers) -> None:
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
    parser.add_argument("--metres-per-unit", type=float, default=1.0,
                        help="metres per scene unit, or 0 when unknown (samples then say metric_scale false; default 1)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing annotation")
    parser.add_argument("--preview-pairs", type=int, default=8, help="camera pairs drawn in the preview (default 8)")
    parser.add_argument("--samples", type=int, default=16, help="Cycles samples of the preview view (default 16)")
    group = parser.add_argument_group("proposal (scene units)")
    for field in dataclasses.fields(ProposalOptions):
        group.add_argument(f"--{field.name.replace('_', '-')}", type=type(field.default), default=field.default,
                           metavar=type(field.default).__name__.upper(), help=f"default {field.default}")
    parser.set_defaults(func=run)


def run(args) -> int:
    if importlib.util.find_spec("bpy") is None:
        raise InputError("bpy is not installed (Python 3.11: pip install 'demon-data[render]')")
    from ..annotations.checks import looks_like_blend
    from ..annotations.format import file_sha256
    from ..blendswap.inspection import open_scene, preview, sample_preview_pairs
    from ..blendswap.proposal import ProposalOptions, propose

    if not args.scene.is_file():
        raise InputError(f"{args.scene}: scene file not found")
    if not looks_like_blend(args.scene):
        raise InputError(f"{args.scene}: not a .blend file")
    if args.out.exists() and not args.force:
        raise InputError(f"{args.out}: exists (it may hold your adjustments); pass --force to overwrite")
    options = ProposalOptions(**{field.name: getattr(args, field.name) for field in dataclasses.fields(ProposalOptions)})
    scene = open_scene(args.scene)
    if scene.space is None:
        raise InputError(f"{args.scene}: the scene has no render-visible geometry")
    try:
        proposal = propose(scene.space.mesh, args.scene_file or args.scene.name, file_sha256(args.scene),
                           args.metres_per_unit or None, options, scene.space)
    except ValueError as error:
        raise InputError(f"{args.scene}: no volumes proposed: {error}") from None
    annotation = dataclasses.replace(proposal.annotation, name=args.name or args.scene.stem)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    partial = args.out.with_suffix(args.out.suffix + ".part")
    partial.write_text(annotation.dumps())
    os.replace(partial, args.out)
    pairs, sampler = sample_preview_pairs(scene, annotation, args.preview_pairs)
    preview_path = preview(args.preview or args.out.with_suffix(".png"), scene, annotation, pairs, args.samples)
    ceiling = "none" if proposal.ceiling is None else f"{proposal.ceiling:.2f}"
    print(f"{args.out}: floor at {proposal.floor:.2f}, ceiling {ceiling}, yaw {annotation.camera_volumes[0].yaw_deg:.1f} deg; "
          f"camera box {_size(annotation.camera_volumes[0])} ({100 * proposal.free_share:.0f}% free), "
          f"look-at box {_size(annotation.look_at_volumes[0])}")
    rejected = ", ".join(f"{k} {v}" for k, v in sorted(sampler.rejections.items())) or "none"
    print(f"  {len(pairs)} of {args.preview_pairs} preview pairs sampled (rejections: {rejected}); preview: {preview_path}")
    return 0


def _size(box) -> str:
    return " x ".join(f"{v:.2f}" for v in box.size)
