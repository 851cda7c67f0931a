"""``demon-data filter-sun3d``, ``filter-rgbd``, ...: one command per registered video source
(:mod:`demon_data.sources.registry`), RGB-D videos to clean training or test pairs.

The criteria options are generated from :class:`demon_data.pairs.presets.FilterSettings`,
the reader options from the source's options dataclass; the work is
:mod:`demon_data.jobs.video`.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from ..errors import InputError
from ..pairs.presets import PRESETS, FilterSettings, settings_for
from ..sample import is_pair_count
from ..sources.registry import video_sources
from . import common
from .generated_options import add_settings_options, given_settings, settings_from_args


def register(subparsers) -> None:
    for source in video_sources():
        parser = subparsers.add_parser(source.command, help=source.help, description=source.description)
        add_filter_arguments(parser)
        add_settings_options(parser.add_argument_group(f"{source.title} reader"), source.options)
        parser.set_defaults(func=run, source=source.name)


def add_filter_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by every video filter command (criteria, splits, output)."""
    parser.add_argument("--root", type=Path, required=True, help="dataset root folder")
    parser.add_argument("--sequences", default=None, metavar="LIST",
                        help="sequences to use: a text file with one name per line (such as DeMoN's "
                             "sun3d_train_sequences.txt) or a comma-separated list (default: all found)")
    parser.add_argument("--out", type=common.output_location, required=True, help=common.OUT_HELP)
    common.add_codec_argument(parser)
    common.add_size_argument(parser, allow_native=True)
    common.add_views_argument(parser, "a key frame (every --stride-th) and N-1 of the partners kept with it, each "
                              "passing every criterion against the key frame, at evenly spaced baseline ranks "
                              "(spreading the baseline); the partners come from up to max(--max-partners, 2(N-1)) "
                              "kept per key frame")
    common.add_depth_all_arguments(parser)
    add_scene_arguments(parser)
    parser.add_argument("--split", choices=("train", "test"), default="train",
                        help="train: every sequence not in the split file; test: a diverse set of "
                             "--test-pairs pairs from the split file's sequences only")
    parser.add_argument("--split-file", type=Path, default=None,
                        help="text file naming the test scenes or sequences, one per line")
    parser.add_argument("--test-pairs", type=common.count, default=80, metavar="N",
                        help="pairs in a --split test set, spread evenly over its sequences (default 80)")
    parser.add_argument("--preset", choices=tuple(PRESETS), default="paper",
                        help="paper (default): baseline, visibility, photometric pose check; released-code: the "
                             "authors' SUN3D script (sharp frames, depth consistency, baseline bins, groups)")
    parser.add_argument("--strict", action="store_true",
                        help="stop with an error at the first bad file instead of counting and skipping it")
    parser.add_argument("--seed", type=common.non_negative, default=0, help="seed of the partner choice (default 0)")
    parser.add_argument("--device", default="cpu", help="torch device for the criteria (default cpu)")
    add_settings_options(parser.add_argument_group(
        "criteria and candidates (default: the preset's; 'off' disables a threshold)"), FilterSettings, preset=True)
    common.add_executor_arguments(parser)


def add_scene_arguments(parser: argparse.ArgumentParser, grouped: str | None = None) -> None:
    """``--scene-views K`` and the thinning of a scene's frames (docs/scenes.md); ``grouped``:
    how the writer's frames become scenes of at most K, for the help (default: a video's)."""
    from ..scene_record import MAX_VIEWS, MIN_ROTATION, MIN_VIEWS

    grouped = grouped or (f"the sequence cut into stretches of at most K frames ({MIN_VIEWS}-{MAX_VIEWS}), each "
                          f"frame at least --min-baseline or --scene-min-rotation from every one kept")
    parser.add_argument("--scene-views", type=common.bounded(int, MIN_VIEWS, MAX_VIEWS), default=None, metavar="K",
                        help=f"write scene records instead of pairs: {grouped}, every ordered pair measured")
    parser.add_argument("--scene-min-rotation", type=common.bounded(float, 0), default=MIN_ROTATION, metavar="DEG",
                        help="with --scene-views: a frame turned this many degrees from a view is no near-duplicate "
                             f"of it, however little it moved (default {MIN_ROTATION:g})")


def check_scene_options(args) -> None:
    """Scenes replace pairs and N-view samples, and make a training set."""
    from ..scene_record import MIN_ROTATION

    if args.scene_views is None:
        if args.scene_min_rotation != MIN_ROTATION:
            raise InputError(f"--scene-min-rotation {args.scene_min_rotation:g}: it thins scenes; give --scene-views")
        return
    if not is_pair_count(args.views):
        raise InputError(f"--scene-views {args.scene_views}: a scene holds every view; leave out --views")
    if args.split != "train":
        raise InputError(f"--scene-views {args.scene_views}: scenes are written for --split train only")


def filter_settings(args, preset: str) -> FilterSettings:
    """The preset with every criterion option that was given (the generated ones); with
    ``--views N`` at least 2(N-1) partners per key frame unless ``--max-partners`` says."""
    given = given_settings(args, FilterSettings)
    views = getattr(args, "views", 2)
    groups = not is_pair_count(views)
    if groups and "max_partners" in given and given["max_partners"] < views - 1:
        raise InputError(f"--max-partners {given['max_partners']}: --views {views} needs at least {views - 1}")
    try:
        settings = settings_for(preset, **given)
        if groups and "max_partners" not in given:
            settings = dataclasses.replace(settings, max_partners=max(settings.max_partners, 2 * (views - 1)))
        return settings
    except (TypeError, ValueError) as error:
        raise InputError(f"bad filter option: {error}") from None


def run(args) -> int:
    from ..jobs import video
    from ..pairs.sequences import choose_sequences
    from ..pairs.summary import SKIPPED_UNITS, rejection_table
    from ..sources.registry import get_source

    source = get_source(args.source)
    check_scene_options(args)
    names = choose_sequences(source.name, args.root, args.sequences, args.split, args.split_file)
    reader = settings_from_args(args, source.options)
    if args.strict:
        video.check_metadata(source.name, str(args.root), reader, names)
    params = video.VideoParams.planned(
        args.test_pairs, source=source.name, root=str(args.root.resolve()), sequences=tuple(names), reader=reader,
        settings=filter_settings(args, args.preset), size=args.size, split=args.split, seed=args.seed,
        strict=args.strict, device=args.device, views=args.views, depth_all=args.depth_all, codec=args.codec,
        scene_views=args.scene_views, scene_min_rotation=args.scene_min_rotation)
    report = common.run_with_executor(video.job(params), args, counts=False)
    print(rejection_table(report.counters, report.examples))
    if report.failed_units:
        return 1
    common.check_something_usable(args, args.root, report, SKIPPED_UNITS)
    return 0
