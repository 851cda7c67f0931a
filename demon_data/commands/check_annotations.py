"""``demon-data check-annotations``: validate scene annotations against their scenes and render previews.

For every annotation in the directory: the file is valid (every field), the scene file is
present with the annotated sha256 and opens in Blender, every volume lies inside the
scene's bounds, no camera volume is entirely inside geometry, and camera pairs can be
sampled. Writes a preview PNG per scene (top view with the volumes and sampled pairs,
and one rendered view). Exit status 1 when any annotation has a problem.
"""

from __future__ import annotations

from pathlib import Path

from tqdm import tqdm

from render import require_bpy

from ..errors import InputError
from . import common


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "check-annotations",
        help="validate annotations against their .blend scenes and render previews",
        description=__doc__.split("\n\n", 1)[1],
    )
    parser.add_argument("annotations", type=Path, help="directory of annotation files (*.json)")
    parser.add_argument("--scenes", type=Path, required=True, help="directory holding the .blend files")
    parser.add_argument("--previews", type=Path, default=None,
                        help="directory for the preview PNGs (default: ANNOTATIONS/previews)")
    parser.add_argument("--no-previews", action="store_true", help="check only, render nothing")
    parser.add_argument("--pairs", type=common.count, default=8, help="camera pairs sampled per scene (default 8)")
    parser.add_argument("--samples", type=common.count, default=16, help="Cycles samples of the preview view (default 16)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def check_one(path: Path, args) -> list[str]:
    """The problems of one annotation (empty when it is good); writes its preview."""
    from ..annotations.checks import file_problems, scene_problems
    from ..annotations.format import AnnotationError, load_annotation
    from ..blendswap.opened_scene import free_space_of, open_scene, preview, sample_preview_pairs
    from ..blendswap.shortfall import main_rejection

    try:
        annotation = load_annotation(path)
    except AnnotationError as error:
        return [str(error)]
    problems = file_problems(annotation, str(path), args.scenes)
    if problems:
        return [p.message for p in problems]
    scene_path = args.scenes / annotation.scene_file
    try:
        scene = open_scene(scene_path)
    except InputError as error:
        return [str(error)]
    free = free_space_of(scene, annotation) if scene.space else None
    problems = [p.message for p in scene_problems(annotation, scene.space, free, str(path))]
    if problems:
        return problems
    pairs, sampler = sample_preview_pairs(scene, annotation, args.pairs, free=free)
    if not pairs:
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(sampler.rejections.items()))
        main = main_rejection(sampler.rejections)
        problems.append(f"{path}: no camera pair passes the checks (rejections: {reasons})"
                        + (f"; {main.text()}" if main else ""))
    if not args.no_previews:
        previews = args.previews or args.annotations / "previews"
        preview(previews / f"{annotation.scene_name}.png", scene, annotation, pairs, args.samples, free)
    return problems


def run(args) -> int:
    from ..annotations.format import find_annotations

    require_bpy()
    if not args.scenes.is_dir():
        raise InputError(f"{args.scenes}: --scenes is not a directory")
    files = find_annotations(args.annotations)
    bad = 0
    for path in tqdm(files, desc="annotations", unit="scene", disable=args.quiet):
        problems = check_one(path, args)
        bad += bool(problems)
        for line in problems:
            tqdm.write(f"PROBLEM {line}")
    previews = "" if args.no_previews else f"; previews in {args.previews or args.annotations / 'previews'}"
    print(f"{'FAILED' if bad else 'OK'}: {len(files) - bad} of {len(files)} annotations good{previews}")
    return 1 if bad else 0
