"""``demon-data render-scenes11``: procedural Scenes11 pairs rendered with Blender.

Each work unit is one random scene (primitives and optional mesh assets on a ground plane,
procedural or image textures, sun and sky) with several camera pairs, rendered in a
worker process that builds the scene once. Scene and camera distributions default to the
DeMoN paper's Scenes11 (Table 1: rotation 3.3 / 2.1 deg, triangulation angle 5.3 / 4.4
deg); every one of them is an option and is recorded in the manifest. ``--split test``
draws its scenes from a random stream disjoint from training's (recorded in the manifest as
``seed_stream``), one pair per scene by default, so test scenes are never training scenes.
"""

from __future__ import annotations

from pathlib import Path

from render import require_bpy
from render.render_settings import PRESETS

from ..errors import InputError
from ..scenes.cameras import Scenes11CameraOptions
from ..scenes.scenes11 import Scenes11SceneOptions
from ..jobs.params import SOURCE_SEPARATION
from ..sample import is_pair_count
from ..scene_record import MAX_VIEWS, MIN_VIEWS
from . import common
from .generated_options import add_render_options, add_settings_options, render_settings_from_args, settings_from_args

#: Restart a worker process after this many scenes so Blender's memory stays flat.
SCENES_PER_WORKER = 50
#: Extra words of each split's random stream (``unit_rng(seed, unit, *stream)``): a test scene
#: never shares its generator state with a training scene of the same seed and unit.
SPLIT_STREAMS = {"train": (), "test": (1,)}
PAIRS_PER_SCENE = {"train": 12, "test": 1}
_OPTION_GROUPS = (("scene distributions", Scenes11SceneOptions, "scene"),
                  ("camera distributions", Scenes11CameraOptions, "cameras"))


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "render-scenes11",
        help="render Scenes11-style pairs (random geometry on a ground plane) with Blender",
        description=__doc__.split("\n\n", 1)[1],
    )
    parser.add_argument("--n", type=common.count, required=True,
                        help="number of samples to render (pairs, or N-view samples with --views)")
    common.add_output_arguments(parser)
    parser.add_argument("--seed", type=common.non_negative, default=0, help="seed of scenes, cameras and Cycles' sampling (default 0)")
    common.add_size_argument(parser)
    parser.add_argument("--split", choices=tuple(SPLIT_STREAMS), default="train",
                        help="train (default), or test: scenes from a random stream disjoint from training's for "
                             "the same --seed, one pair per scene unless --pairs-per-scene says otherwise")
    parser.add_argument("--pairs-per-scene", type=common.count, default=None,
                        help="camera pairs rendered per scene (default 12 for train, 1 for test)")
    parser.add_argument("--assets", default=None, metavar="DIR",
                        help="mesh files mixed with the primitives, with their own textures where they have them: "
                             "ShapeNetCore v1/v2, Google Scanned Objects, or any OBJ/PLY/GLB/glTF/STL/OFF files; "
                             "'pybullet' for pybullet's bundled meshes (pip install 'demon-data[pybullet]')")
    parser.add_argument("--textures", default=None, metavar="DIR", help="image textures used instead of most procedural ones")
    common.add_views_argument(parser, "the key camera and first source camera as a pair's; each further source "
                              "camera drawn like camera 2 relative to the key camera, with the same checks against "
                              f"the key view, and apart from the other sources by at least {SOURCE_SEPARATION} "
                              "x the shorter of their baselines to the key camera; one scene build renders every view")
    common.add_depth_all_arguments(parser)
    parser.add_argument("--scene-views", type=common.bounded(int, MIN_VIEWS, MAX_VIEWS), default=None, metavar="K",
                        help=f"write one scene record per scene instead ({MIN_VIEWS}-{MAX_VIEWS} views): a key camera "
                             "and up to K - 1 source cameras drawn as --views K draws them, each rendered once, every "
                             "ordered pair measured; --n counts scenes")
    add_render_options(parser.add_argument_group("rendering"), PRESETS["scenes11"])
    for title, options, _ in _OPTION_GROUPS:
        add_settings_options(parser.add_argument_group(title), options)
    common.add_executor_arguments(parser)
    parser.set_defaults(func=run)


def job_params(args):
    """The :class:`demon_data.jobs.scenes11.Scenes11Params` of the command line (what decides
    every sample: recorded in the manifest and in each sample)."""
    from ..jobs.scenes11 import Scenes11Params
    from ..scenes.assets import pybullet_folder

    pairs_per_scene = PAIRS_PER_SCENE[args.split] if args.pairs_per_scene is None else args.pairs_per_scene
    if args.scene_views is not None:
        _check_scene_options(args)
        pairs_per_scene = 1
    if args.n < 1 or pairs_per_scene < 1:
        raise InputError(f"--n ({args.n}) and --pairs-per-scene ({pairs_per_scene}) must be >= 1")
    try:
        render = render_settings_from_args(args, PRESETS["scenes11"])
    except ValueError as error:
        raise InputError(str(error)) from error
    options = {}
    for _, settings, key in _OPTION_GROUPS:
        try:
            options[key] = settings(**settings_from_args(args, settings))
        except (TypeError, ValueError) as error:
            raise InputError(f"bad {key} option: {error}") from error
    return Scenes11Params(
        seed=args.seed, size=args.size, samples=args.n, samples_per_scene=pairs_per_scene, split=args.split,
        seed_stream=SPLIT_STREAMS[args.split],
        assets=pybullet_folder() if args.assets == "pybullet" else _directory(args.assets),
        textures=_directory(args.textures), depth_all=args.depth_all, views=args.views, render=render,
        codec=args.codec, scene_views=args.scene_views, **options)


def _check_scene_options(args) -> None:
    """A scene record holds every view of its scene: one per scene, no N-view samples."""
    given = {"--views": not is_pair_count(args.views), "--pairs-per-scene": args.pairs_per_scene is not None}
    for option in (option for option, present in given.items() if present):
        raise InputError(f"--scene-views {args.scene_views}: one scene record per scene holds every view; "
                         f"leave out {option}")


def _directory(path):
    return None if path is None else str(Path(path).resolve())


def run(args) -> int:
    from ..jobs import scenes11

    require_bpy()
    params = job_params(args)
    if params.assets:
        from ..scenes.assets import check_some_load, find_assets

        assets = find_assets(params.assets)
        check_some_load(assets)
        print(f"assets: {len(assets)} meshes under {params.assets} (unreadable ones are skipped and counted)")
    if params.textures:
        from ..scenes.scenes11 import check_textures, find_textures

        textures = find_textures(params.textures)
        check_textures(textures)
        print(f"textures: {len(textures)} images under {params.textures}")
    job = scenes11.job(params, common.units_per_shard(args.samples_per_shard, params.samples_per_scene))
    report = common.run_with_executor(job, args, units_per_worker=SCENES_PER_WORKER)
    return 1 if report.failed_units else 0
