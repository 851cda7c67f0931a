"""``demon-data filter-colmap``: a COLMAP reconstruction (MVS) to filtered pair or N-view shards."""

from __future__ import annotations

import os

DESCRIPTION = """\
Sample image pairs from a COLMAP reconstruction the way the paper built its MVS set
("the same image pair sampling strategy" as SUN3D): baseline, >= 50 % of view 1 visible
in view 2 and the absolute photo-consistency threshold --max-photo-error (the video
filters' photometric pose check is not used on photo collections) on the undistorted
images (--images, e.g. dense/images), the sparse model (--model: cameras, images,
points3D, binary or text; e.g. dense/sparse) and the dense depth maps (--depth:
stereo/depth_maps/{name}.geometric.bin). Depth is sparse, so visibility and
photo-consistency count pixels with depth only, and a view needs depth on
--min-valid-depth of its pixels (default 0.1, not the preset's 0.5). The model's scale is
arbitrary: the default --min-baseline is 2 % of the median depth of the model's 3-D
points (5 cm is 2 % of a 2.5 m SUN3D room), metric_scale is false, and t12 and depth
stay in model units. The images are a photo collection, not a video: every image is a
candidate partner of every other (--window off, --stride 1). Images without a depth map
or unreadable are skipped and counted; a run in which every image was skipped exits 2.

--views N writes samples of a key image and N-1 source views: the other images ranked by
the MVS view-selection score (MVSNet's: over the 3-D points both see, the sum of a Gaussian
in the triangulation angle peaked at 5 degrees, spread 1 below and 10 above), the first N-1
in that order that pass every criterion against the key image; images sharing no point with
it are not candidates. Cameras of the radial and OpenCV models (SIMPLE_RADIAL, RADIAL,
OPENCV, FULL_OPENCV) are undistorted with OpenCV first, keeping their pinhole K; --size
native keeps each camera's size and that K.

--scene-views K writes scene records instead (docs/scenes.md): a photo collection has no
order, so each scene is grown from a seed image (the first left, in name order) by taking the
image that shares the most 3-D points of the sparse model with the scene's views, leaving out
near-duplicates of any view (closer than --min-baseline and turned less than
--scene-min-rotation), up to K views; every ordered pair of a scene is measured as the video
filters' scenes are."""

#: Default smallest baseline as a fraction of the median point depth of the model.
BASELINE_FRACTION = 0.02
MIN_VALID_DEPTH = 0.1
#: The filter settings this command offers as options (with its own help texts, below).
COLMAP_OPTIONS = ("window", "stride", "max_partners", "min_baseline", "min_valid_depth", "min_visibility",
                  "max_photo_error")


def register(subparsers) -> None:
    from demon_data.commands.common import (OUT_HELP, add_codec_argument, add_executor_arguments, add_size_argument,
                                            add_depth_all_arguments, add_views_argument, non_negative, output_location)
    from demon_data.commands.filter_video import add_scene_arguments
    from demon_data.commands.generated_options import add_settings_options
    from demon_data.pairs.presets import FilterSettings
    from demon_data.pairs.registry import PHOTO_ERROR_DEFAULT
    from demon_data.scene_record import MAX_VIEWS, MIN_VIEWS

    parser = subparsers.add_parser("filter-colmap", help="COLMAP reconstruction -> filtered pair shards",
                                   description=DESCRIPTION)
    parser.add_argument("--model", required=True, help="sparse model folder (cameras/images/points3D .bin or .txt)")
    parser.add_argument("--images", required=True, help="folder of the (undistorted) images the model names")
    parser.add_argument("--depth", required=True, help="folder of COLMAP depth maps (stereo/depth_maps)")
    parser.add_argument("--depth-type", choices=("geometric", "photometric"), default="geometric",
                        help="which depth maps to read (default geometric: filtered for consistency)")
    parser.add_argument("--out", type=output_location, required=True, help=OUT_HELP)
    add_codec_argument(parser)
    parser.add_argument("--scene", default=None, help="scene name in keys and meta (default: from the model path)")
    parser.add_argument("--split", choices=("train", "test"), default="train", help="split in the shard names")
    add_size_argument(parser, allow_native=True)
    add_depth_all_arguments(parser)
    add_views_argument(parser, "the source views are the N-1 best by the MVS view-selection score that pass every "
                       "criterion against the key image (--max-partners is for pairs)")
    add_scene_arguments(parser, f"each camera group's images grouped into scenes of at most K ({MIN_VIEWS}-"
                                f"{MAX_VIEWS}), grown from a seed image by the 3-D points they share, no view within "
                                "--min-baseline and --scene-min-rotation of another")
    parser.add_argument("--seed", type=non_negative, default=0, help="seed of the partner choice (default 0)")
    parser.add_argument("--strict", action="store_true", help="stop at the first bad image or depth map")
    parser.add_argument("--device", default="cpu", help="torch device for the criteria (default cpu)")
    group = parser.add_argument_group("criteria and candidates ('off' disables a threshold)")
    add_settings_options(group, FilterSettings, preset=True, help={
        "window": "largest index offset between a reference and a candidate, in name order (default off: all)",
        "stride": "every N-th image is a reference (default 1)",
        "max_partners": "pairs kept per reference, chosen at random (paper preset: 3)",
        "min_baseline": f"model units (default {BASELINE_FRACTION:g} x median point depth)",
        "min_valid_depth": f"fraction of pixels with depth (default {MIN_VALID_DEPTH:g})",
        "min_visibility": "fraction of view 1's depth pixels visible in view 2 (paper: 0.5)",
        "max_photo_error": f"mean |I1 - warped I2| on [0,1] (default {PHOTO_ERROR_DEFAULT})",
    }, names=COLMAP_OPTIONS)
    add_executor_arguments(parser)
    parser.set_defaults(func=run)


def scene_name(model_dir: str) -> str:
    """``south-building/dense/sparse`` -> ``south-building``: the first folder above the
    model that is not one of COLMAP's own (sparse, dense, numbered sub-models)."""
    parts = os.path.abspath(model_dir).split(os.sep)
    for part in reversed(parts):
        if part and part not in ("sparse", "dense") and not part.isdigit():
            return part
    return "colmap"


def run(args) -> int:
    from demon_data.commands.common import check_something_usable, run_with_executor
    from demon_data.commands.filter_video import check_scene_options
    from demon_data.errors import InputError
    from demon_data.jobs import colmap as colmap_job
    from demon_data.commands.generated_options import given_settings
    from demon_data.pairs.presets import OFF, FilterSettings, settings_for
    from demon_data.pairs.registry import PHOTO_ERROR_DEFAULT
    from demon_data.pairs.summary import SKIPPED_UNITS, rejection_table
    from demon_data.sample import is_pair_count
    from demon_data.sources import colmap

    check_scene_options(args)
    for flag, folder in (("--model", args.model), ("--images", args.images), ("--depth", args.depth)):
        if not os.path.isdir(folder):
            raise InputError(f"{folder}: {flag} folder not found")
    model = colmap.read_model(args.model)
    if len(model.images) < 2:
        raise InputError(f"{args.model}: the model has {len(model.images)} images; "
                         f"{'scenes' if args.scene_views else 'pairs'} need two")
    where = os.path.join(args.model, "cameras")
    groups = [sorted(model.images)] if args.size is not None else colmap.camera_groups(model, where)
    for camera in model.cameras.values():
        camera.K(where)  # pinhole cameras, or models this reader undistorts
    given = given_settings(args, FilterSettings)
    if "min_baseline" not in given:
        depth = colmap.median_point_depth(model)
        if depth is None:
            raise InputError(f"{args.model}: no 3-D points seen in front of a camera; give --min-baseline")
        given["min_baseline"] = BASELINE_FRACTION * depth
    defaults = {"window": OFF, "stride": 1, "min_valid_depth": MIN_VALID_DEPTH, "max_photo_error": PHOTO_ERROR_DEFAULT}
    settings = settings_for("paper", **{**defaults, **given}, max_pose_correction=OFF,
                            max_rotation=OFF)  # the video filters' limit (Table 1's video rows); MVS turns more
    if not is_pair_count(args.views):
        if "max_partners" in given:
            raise InputError(f"--max-partners: with --views {args.views} the source views are the "
                             f"{args.views - 1} best-scoring partners")
        settings = settings.replace(max_partners=args.views - 1, partner_choice="first")
    scene = args.scene or scene_name(args.model)
    params = colmap_job.ColmapParams(
        model=os.path.abspath(args.model), images=os.path.abspath(args.images), depth=os.path.abspath(args.depth),
        depth_type=args.depth_type, scene=scene, units=tuple(tuple(group) for group in groups), size=args.size,
        split=args.split, settings=settings, seed=args.seed, strict=args.strict, device=args.device,
        views=args.views, depth_all=args.depth_all, codec=args.codec, scene_views=args.scene_views,
        scene_min_rotation=args.scene_min_rotation)
    job = colmap_job.job(params)
    report = run_with_executor(job, args, counts=False)
    print(rejection_table(report.counters, report.examples))
    if args.strict and report.failed_units:
        error = report.failed_units[0]["error"]
        raise InputError(error.split(": ", 1)[1] if ": " in error else error)
    if report.failed_units:
        return 1
    check_something_usable(args, args.model, report, SKIPPED_UNITS)
    return 0
