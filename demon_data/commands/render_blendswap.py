"""``demon-data render-blendswap``: pairs rendered in your own .blend scenes, sampled from annotated volumes.

Every annotation in --annotations names a .blend in --scenes (with its sha256) and the boxes
where cameras may stand and what they may look at. Camera positions and a shared look-at
target are drawn uniformly in those boxes; each camera adds uniform noise to the target
that grows with its distance to it (DeMoN's Blendswap recipe). Cameras inside geometry, too
close to a surface, too close to the target or seeing mostly sky, and pairs with less than
half of view 1 visible in view 2, are rejected and counted, and so are rendered views that
are mostly near-black or near-white or nearly flat (they are replaced by new pairs). Each
scene is exposed from a few probe renders (median luminance mid grey) unless its annotation
sets overrides.exposure; scenes made for EEVEE are prepared for Cycles (Freestyle off, world
haze removed, see-through materials invisible to camera rays; see the sample meta). Each
work unit is one scene and a block of its pairs, rendered with the scene's own materials and lights. A scene whose
annotation or file is bad is skipped with its reason (a run of one scene stops with it).

The summary names every scene that yielded fewer pairs than asked, with its main rejection (the most frequent
reason that cost pairs, its count and share of the scene's rejections) and what to change. A run that writes no pair at all exits
with status 2 and that one line (a task of a job array exits 0, as where its input is unusable: the run is all its
tasks); a rerun that finds every shard complete made what was asked and exits 0.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from render import require_bpy
from render.render_settings import PRESETS

from ..errors import InputError
from ..jobs.params import SOURCE_SEPARATION
from ..sample import is_pair_count
from ..scene_record import MAX_VIEWS, MIN_VIEWS
from . import common
from .generated_options import add_render_options, add_settings_options, render_settings_from_args, settings_from_args

#: Restart a worker process after this many units so Blender's memory stays flat.
UNITS_PER_WORKER = 20
#: Pairs of a scene when neither --n nor the annotation says (the paper: 34,320 pairs from 150 scenes).
DEFAULT_PAIRS_PER_SCENE = 228


def register(subparsers) -> None:
    from ..blendswap.sampling import PairOptions

    parser = subparsers.add_parser(
        "render-blendswap",
        help="render pairs in annotated .blend scenes (camera and look-at volumes), DeMoN's Blendswap recipe",
        description=__doc__.split("\n\n", 1)[1],
    )
    parser.add_argument("--scenes", type=Path, required=True, help="directory holding the .blend files")
    parser.add_argument("--annotations", type=Path, required=True, help="directory of annotation files (*.json)")
    parser.add_argument("--n", type=common.count, default=None,
                        help="pairs in all, split evenly over the scenes (default: each scene's "
                             "overrides.pairs, else --pairs-per-scene); with --scene-views, scene records (required)")
    parser.add_argument("--pairs-per-scene", type=common.count, default=None,
                        help=f"pairs of a scene without overrides.pairs when --n is not given (default {DEFAULT_PAIRS_PER_SCENE})")
    parser.add_argument("--pairs-per-unit", type=common.count, default=12,
                        help="pairs rendered per work unit (one scene load; default 12)")
    common.add_output_arguments(parser)
    parser.add_argument("--seed", type=common.non_negative, default=0, help="seed of cameras and Cycles' sampling (default 0)")
    common.add_size_argument(parser)
    common.add_views_argument(parser, "a pair as the key camera and its first source, each further source "
                              "camera drawn for the same target (uniform in the camera volumes, its own target "
                              "noise) with camera 2's checks against the key camera, and apart from the other "
                              f"sources by at least {SOURCE_SEPARATION} x the shorter of their baselines to "
                              "the key camera; one scene load renders every view")
    common.add_depth_all_arguments(parser)
    parser.add_argument("--scene-views", type=common.bounded(int, MIN_VIEWS, MAX_VIEWS), default=None, metavar="K",
                        help=f"write scene records instead ({MIN_VIEWS}-{MAX_VIEWS} views), one per work unit: a key "
                             "camera and up to K - 1 source cameras drawn as --views K draws them, each rendered "
                             "once, every ordered pair measured; --n counts scene records, split evenly over the "
                             "scenes")
    render = parser.add_argument_group("rendering")
    add_render_options(render, PRESETS["blendswap"])
    render.add_argument("--scene-settings", action="store_true",
                        help="keep each scene's own Cycles sampling, bounces, denoising and colour management "
                             "(slow with Blender's defaults) instead of --samples/--bounces/--denoise")
    render.add_argument("--persistent-data", action=argparse.BooleanOptionalAction, default=True,
                        help="keep the synchronised scene in Cycles between the views of a work unit (default: on)")
    render.add_argument("--auto-exposure", action=argparse.BooleanOptionalAction, default=True,
                        help="expose each scene from probe renders so its median luminance is mid grey, unless its "
                             "annotation sets overrides.exposure (default: on)")
    group = parser.add_argument_group("camera sampling and checks (scene units)")
    add_settings_options(group, PairOptions)
    common.add_executor_arguments(parser)
    parser.set_defaults(func=run)


@dataclasses.dataclass
class Plan:
    scenes: list[dict]  # file, annotation_file, annotation (JSON), pairs
    skipped: list[str]  # one line per skipped annotation


def plan_scenes(args) -> Plan:
    """Load every annotation, check its scene file; decide each good scene's number of pairs."""
    from ..annotations.checks import file_problems
    from ..annotations.format import AnnotationError, find_annotations, load_annotation

    if not args.scenes.is_dir():
        raise InputError(f"{args.scenes}: --scenes is not a directory")
    scenes, skipped = [], []
    for path in find_annotations(args.annotations):
        try:
            annotation = load_annotation(path)
        except AnnotationError as error:
            skipped.append(str(error))
            continue
        problems = file_problems(annotation, str(path), args.scenes)
        if problems:
            skipped.append(problems[0].message)
            continue
        scenes.append({"file": str((args.scenes / annotation.scene_file).resolve()), "annotation_file": str(path),
                       "annotation": annotation.to_json(),
                       "pairs": annotation.overrides.pairs or _pairs_per_scene(args)})
    names = [s["annotation"]["name"] for s in scenes]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise InputError(f"{args.annotations}: two annotations name the scene {duplicates[0]!r} (sample keys would clash)")
    if not scenes:
        raise InputError(skipped[0] if len(skipped) == 1 else f"no usable annotation in {args.annotations}; first: {skipped[0]}")
    if args.n is not None:
        if args.n < 1:
            raise InputError(f"--n must be >= 1, not {args.n}")
        for index, scene in enumerate(scenes):
            scene["pairs"] = args.n // len(scenes) + (index < args.n % len(scenes))
    return Plan(scenes, skipped)


def job_params(args, plan: Plan):
    """The :class:`demon_data.jobs.blendswap.BlendswapParams` of the command line and the planned scenes."""
    from ..blendswap.sampling import PairOptions
    from ..jobs.blendswap import BlendScene, BlendswapParams, Block

    if args.pairs_per_unit < 1 or _pairs_per_scene(args) < 1:
        raise InputError(f"--pairs-per-unit ({args.pairs_per_unit}) and --pairs-per-scene ({_pairs_per_scene(args)}) "
                         "must be >= 1")
    render = render_settings(args)
    try:
        cameras = PairOptions(**settings_from_args(args, PairOptions))
    except (TypeError, ValueError) as error:
        raise InputError(f"bad option: {error}") from error
    per_unit = 1 if args.scene_views else args.pairs_per_unit
    blocks = [Block(index, first, min(per_unit, scene["pairs"] - first))
              for index, scene in enumerate(plan.scenes) for first in range(0, scene["pairs"], per_unit)]
    return BlendswapParams(
        seed=args.seed, size=args.size, depth_all=args.depth_all, views=args.views,
        keep_scene_settings=args.scene_settings, auto_exposure=args.auto_exposure,
        persistent_data=args.persistent_data, render=render, cameras=cameras, codec=args.codec,
        scenes=tuple(BlendScene(s["file"], s["annotation_file"], s["annotation"]) for s in plan.scenes),
        blocks=tuple(blocks), scene_views=args.scene_views)


def _pairs_per_scene(args) -> int:
    """--pairs-per-scene, its default where not given (given, it does not combine with --scene-views)."""
    return DEFAULT_PAIRS_PER_SCENE if args.pairs_per_scene is None else args.pairs_per_scene


def check_scene_options(args) -> None:
    """A scene record holds every view its unit drew, and ``--n`` counts them: no N-view
    samples, no pairs per scene."""
    if args.scene_views is None:
        return
    given = {"--views": not is_pair_count(args.views), "--pairs-per-scene": args.pairs_per_scene is not None}
    for option in (option for option, present in given.items() if present):
        raise InputError(f"--scene-views {args.scene_views}: a scene record holds every view it drew; "
                         f"leave out {option}")
    if args.n is None:
        raise InputError(f"--scene-views {args.scene_views}: give --n, the number of scene records")


def render_settings(args):
    """The :class:`render.render_settings.RenderSettings` of the command line."""
    try:
        return render_settings_from_args(args, PRESETS["blendswap"])
    except (TypeError, ValueError) as error:
        raise InputError(f"bad option: {error}") from error


def _evidence(scenes: list[dict]) -> str:
    """What places the cameras: the annotations' volumes, and for scenes whose annotation names
    scene cameras (``framing``) the share of each view those cameras see."""
    framed = [s["annotation"] for s in scenes if s["annotation"].get("framing")]
    alone = len(scenes) - len(framed)
    parts = [f"{len(framed)} scenes framed by their own cameras (views share at least "
             + ", ".join(sorted({f"{100 * a['framing']['min_shared']:.0f}%" for a in framed}))
             + f" of their pixels with what one of them sees; {', '.join(a['name'] for a in framed[:3])}"
             + (" ..." if len(framed) > 3 else "") + ")"] if framed else []
    if alone:
        parts.append(f"{alone} scenes by the annotation's volumes alone (no scene camera named)")
    return "; ".join(parts)


def run(args) -> int:
    from ..blendswap.shortfall import nothing_made
    from ..jobs import blendswap
    from ..jobs.renderers import scene_file_renderer_for

    scene_file_renderer_for(render_settings(args))  # an engine that renders no .blend scene says so here
    check_scene_options(args)
    require_bpy()
    plan = plan_scenes(args)
    params = job_params(args, plan)
    noun = "scene records" if params.scene_views else "pairs"
    print(f"{len(plan.scenes)} scenes, {sum(block.pairs for block in params.blocks)} {noun} in {len(params.blocks)} units"
          + (f"; {len(plan.skipped)} annotations skipped" if plan.skipped else ""))
    print(f"  evidence: {_evidence(plan.scenes)}")
    per_unit = 1 if params.scene_views else args.pairs_per_unit
    job = blendswap.job(params, common.units_per_shard(args.samples_per_shard, per_unit))
    report = common.run_with_executor(job, args, units_per_worker=UNITS_PER_WORKER)
    for line in plan.skipped:
        print(f"  skipped: {line}")
    common.print_skips(report, blendswap.SKIPPED_UNITS, strict_option=False)
    yields = blendswap.yields(params, report)
    for scene in yields:
        if scene.short:
            print(f"  fewer pairs than asked: {scene.line()}")
    if report.failed_units:
        return 1
    common.check_something_usable(args, args.scenes, report, blendswap.SKIPPED_UNITS)
    if common.executor_options(args).num_tasks == 1:  # a job array's task is part of a run: as check_something_usable
        problem = nothing_made(args.annotations, yields)
        if problem:
            raise InputError(problem)
    return 0
