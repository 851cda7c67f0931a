"""``demon-data annotate``: propose camera and look-at volumes for a .blend scene, with a preview.

Opens the scene in Blender. Its own cameras (perspective ones, the active one first; also those
a linked set's collection instance places) are the evidence of where it is meant to be seen
from and what it is meant to show: each camera that sees something gets a camera volume in the
free space it stands in (grown from it until geometry bounds it, halfway at most to what it
looks at; in the open, within its own view in front of it) and a look-at volume on what it sees,
and the annotation names the cameras, so that render-blendswap keeps only views that share at
least --min-shared of their pixels with what one of them sees (occlusion included). Only where
the scene has no camera that sees anything (or with --evidence geometry) do the volumes come
from its geometry: its rooms (enclosed free space: covered above and walled around, split at
doors), ranked by area, with camera volumes in the chosen room (--room, the largest by default)
and a look-at volume over its furnished part; else a stage set one of its cameras looks into;
else (or --outdoor) one camera volume over the free space above the floor, no farther beyond
the look-at volume than its diagonal (at least --min-reach). The summary says which evidence
decided, and what the geometry finders would have proposed. It writes the annotation (with the
file's sha256) and a preview PNG: a top view with the volumes (other rooms dashed), a few
sampled camera pairs, and one rendered view from each room. Check the preview, adjust the boxes
in the JSON if needed, and validate the result with ``demon-data check-annotations``.

Where no preview pair passes the sampler's checks, render-blendswap would make nothing from the annotation: the
annotation and the preview are written all the same (adjust the volumes there), and after its summary annotate
exits with status 2 and one line naming the main rejection (the most frequent reason, its count and share) and what
to change.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from render import require_bpy

from ..errors import InputError
from . import common
from .generated_options import add_settings_options, settings_from_args


#: Rooms besides the chosen one that the preview renders a view from.
PREVIEW_ROOMS = 3


def register(subparsers) -> None:
    from ..blendswap.camera_volumes import CameraVolumeOptions
    from ..blendswap.proposal import ProposalOptions
    from ..blendswap.rooms import RoomOptions
    from ..blendswap.stage import StageOptions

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
    parser.add_argument("--metres-per-unit", type=common.bounded(float, minimum=0), default=1.0,
                        help="metres per scene unit, or 0 when unknown (samples then say metric_scale false; default 1)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing annotation")
    parser.add_argument("--preview-pairs", type=common.count, default=8, help="camera pairs drawn in the preview (default 8)")
    parser.add_argument("--samples", type=common.count, default=16, help="Cycles samples of the preview view (default 16)")
    parser.add_argument("--room", type=common.non_negative, default=0,
                        help="which room to annotate, 0 = the largest (default 0; the summary lists them)")
    parser.add_argument("--outdoor", action="store_true",
                        help="geometry finders: ignore rooms, one camera volume over the free space above the floor")
    parser.add_argument("--evidence", choices=("auto", "cameras", "geometry"), default="auto",
                        help="what decides the volumes: the scene's cameras, its geometry (rooms, stage sets, open "
                             "space), or auto: the cameras where one sees something (default auto)")
    for title, options in (("volumes from the scene's cameras (scene units)", CameraVolumeOptions),
                           ("proposal (scene units)", ProposalOptions), ("room finding (scene units)", RoomOptions),
                           ("stage sets seen from the scene's cameras", StageOptions)):
        add_settings_options(parser.add_argument_group(title), options)
    parser.set_defaults(func=run)


def run(args) -> int:
    from ..annotations.checks import looks_like_blend
    from ..hashing import sha256_of
    from ..blendswap.camera_volumes import CameraVolumeOptions, camera_volumes, framed_annotation
    from ..blendswap.opened_scene import open_scene, preview, sample_preview_pairs
    from ..blendswap.proposal import ProposalOptions, propose
    from ..blendswap.rooms import RoomOptions
    from ..blendswap.shortfall import main_rejection
    from ..blendswap.stage import StageOptions

    require_bpy()
    if not args.scene.is_file():
        raise InputError(f"{args.scene}: scene file not found")
    if not looks_like_blend(args.scene):
        raise InputError(f"{args.scene}: not a .blend file")
    if args.out.exists() and not args.force:
        raise InputError(f"{args.out}: exists (it may hold your adjustments); pass --force to overwrite")
    options, room_options, stage_options, camera_options = (
        kind(**settings_from_args(args, kind)) for kind in (ProposalOptions, RoomOptions, StageOptions, CameraVolumeOptions))
    scene = open_scene(args.scene)
    if scene.space is None:
        raise InputError(f"{args.scene}: the scene has no render-visible geometry")
    scene_file, sha256 = args.scene_file or args.scene.name, sha256_of(args.scene)
    found = [] if args.evidence == "geometry" else camera_volumes(
        scene.bounds, scene.space, scene.cameras, options.clearance, options.min_free, camera_options)
    if args.evidence == "cameras" and not found:
        raise InputError(f"{args.scene}: no volumes proposed: none of the scene's {len(scene.cameras)} perspective "
                         f"cameras sees anything with free space around it")
    try:
        # Window panes and boxes seen through from inside still close a room: rooms are found on every triangle.
        proposal = propose(scene.structure.mesh, scene_file, sha256, args.metres_per_unit or None, options,
                           scene.structure, args.room, args.outdoor, room_options, scene.cameras, stage_options)
        unused = None
    except ValueError as error:
        if not found:
            raise InputError(f"{args.scene}: no volumes proposed: {error}") from None
        proposal, unused = None, str(error)
    if found:
        annotation = framed_annotation(found, scene_file, sha256, args.metres_per_unit or None,
                                       camera_options.min_shared)
    else:
        annotation = proposal.annotation
    annotation = dataclasses.replace(annotation, name=args.name or args.scene.stem)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    partial = args.out.with_suffix(args.out.suffix + ".part")
    partial.write_text(annotation.dumps())
    os.replace(partial, args.out)
    pairs, sampler = sample_preview_pairs(scene, annotation, args.preview_pairs)
    others = [] if found else [
        (f"room {index}", dataclasses.replace(annotation, camera_volumes=room.camera_volumes, look_at_volumes=(room.look_at,)))
        for index, room in enumerate(proposal.rooms) if index != proposal.room][:PREVIEW_ROOMS]
    preview_path = preview(args.preview or args.out.with_suffix(".png"), scene, annotation, pairs, args.samples, others)
    if found:
        _print_camera_evidence(args, scene, annotation, found, proposal, unused)
    else:
        _print_geometry_evidence(args, scene, annotation, proposal)
    print(f"  for Cycles: {scene.changes}")
    names = [camera.name for camera in scene.cameras]
    print(f"  cameras (active first): {', '.join(names) or 'none'}"
          + (f"; not used: {', '.join(scene.other_cameras)}" if scene.other_cameras else ""))
    rejected = ", ".join(f"{k} {v}" for k, v in sorted(sampler.rejections.items())) or "none"
    print(f"  {len(pairs)} of {args.preview_pairs} preview pairs sampled (rejections: {rejected}); preview: {preview_path}")
    if not pairs:
        main = main_rejection(sampler.rejections)
        raise InputError(f"{args.out}: written, but 0 of {args.preview_pairs} preview pairs sampled; "
                         f"{main.text() if main else 'no rejection recorded'}")
    return 0


def _print_camera_evidence(args, scene, annotation, found, proposal, unused) -> None:
    """The summary where the scene's cameras decided, with what the geometry finders would have proposed."""
    names = ", ".join(v.camera.name + (" (active)" if v.camera is scene.cameras[0] else "") for v in found)
    print(f"{args.out}: evidence: the scene's cameras {names}; views must share at least "
          f"{100 * annotation.framing.min_shared:.0f}% of their pixels with what one of them sees")
    for volumes in found:
        print(f"  camera {volumes.camera.name}: sees what lies {volumes.distance:.2f} units away (median); camera box "
              f"{_size(volumes.camera_volume)} around it ({100 * volumes.free_share:.0f}% free and in its sight), "
              f"look-at box {_size(volumes.look_at)} on what it sees")
    for camera in scene.cameras:
        if all(v.camera is not camera for v in found):
            print(f"  camera {camera.name}: sees too little, or has no free space around it: no volumes")
    print(f"  geometry finders (not used): {_where(args, scene, proposal) if proposal else f'nothing ({unused})'}")


def _print_geometry_evidence(args, scene, annotation, proposal) -> None:
    """The summary where the geometry finders decided (rooms, a stage set, open space)."""
    ceiling = "none" if proposal.ceiling is None else f"{proposal.ceiling:.2f}"
    print(f"{args.out}: {_where(args, scene, proposal)}; floor at {proposal.floor:.2f}, ceiling {ceiling}, "
          f"yaw {annotation.camera_volumes[0].yaw_deg:.1f} deg; camera boxes "
          f"{', '.join(_size(box) for box in annotation.camera_volumes)} ({100 * proposal.free_share:.0f}% free), "
          f"look-at box {_size(annotation.look_at_volumes[0])}")
    why = ("--evidence geometry" if args.evidence == "geometry" else "the scene has no perspective camera"
           if not scene.cameras else "none of the scene's cameras sees anything with free space around it")
    print(f"  evidence: the scene's geometry ({why})")
    for index, room in enumerate(proposal.rooms):
        centre = ", ".join(f"{v:.2f}" for v in room.room.centre)
        print(f"  room {index}: {room.room.area:.1f} square units of free floor around ({centre}), "
              f"ceiling {room.room.ceiling:.2f}, {len(room.camera_volumes)} camera boxes cover "
              f"{100 * room.coverage:.0f}% of it" + ("  <- annotated" if index == proposal.room else ""))


def _where(args, scene, proposal) -> str:
    """What the geometry finders found: a room, a stage set or open space."""
    if proposal.rooms:
        return f"room {proposal.room} of {len(proposal.rooms)}"
    if proposal.stage:
        return f"{proposal.evidence} (open on {', '.join(proposal.stage.open_sides) or 'no side'})"
    if args.outdoor:
        return "open space (outdoor mode)"
    return f"open space (no enclosed room found, no set seen from the scene's {len(scene.cameras)} cameras)"


def _size(box) -> str:
    return " x ".join(f"{v:.2f}" for v in box.size)
