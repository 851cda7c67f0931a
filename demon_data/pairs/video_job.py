"""From RGB-D videos to pair shards: the work unit (one sequence) and the command plumbing
shared by ``filter-sun3d`` and ``filter-rgbd``.

A unit reads one sequence, runs :mod:`demon_data.pairs.engine` on it, resamples each kept
pair to DeMoN's intrinsics (or keeps it native) and encodes it. Bad input is counted as a
skipped sequence or frame; with ``strict`` the first one stops the run with a one-line
error naming the file.
"""

from __future__ import annotations

import argparse
import collections
import os
import time
from pathlib import Path

import numpy as np

from demon_data.errors import InputError

SOURCES = {"sun3d": "sun3d", "tum": "rgbd"}  # source name -> shard name


# -- the work unit ------------------------------------------------------------------------------

def read_sequence(params: dict, name: str):
    """The source's reader with the command's reader options."""
    if params["source"] == "sun3d":
        from demon_data.sources import sun3d

        return sun3d.read_sequence(params["root"], name, **params["reader"])
    from demon_data.sources import tum

    return tum.read_sequence(params["root"], name, **params["reader"])


def make_sample(sequence, pair, cache, params):
    """A :class:`demon_data.sample.PairSample` of a kept pair, resampled to ``params['size']``."""
    import torch

    from demon_data import geometry
    from demon_data.sample import PairSample, pose_matrix

    f1, f2 = sequence.frames[pair.i], sequence.frames[pair.j]
    # depth2 is stored only where the filter checked it (two-way depth consistency).
    with_depth2 = params["settings"].get("depth_ratio") is not None
    (image1, depth1, *_), (image2, depth2, *_) = cache.get(pair.i), cache.get(pair.j)
    K = sequence.K
    if params["size"] is not None:
        size = tuple(params["size"])
        image1, depth1, _ = geometry.resample_to_intrinsics(image1, depth1, K, size)
        image2, depth2, K = geometry.resample_to_intrinsics(image2, depth2, K, size)
    R12, t12 = geometry.relative_motion(*(torch.as_tensor(a)[None] for a in (f1.R, f1.t, f2.R, f2.t)))
    return PairSample(
        image1=image1, image2=image2, depth1=depth1, depth2=depth2 if with_depth2 else None, K=K,
        R=R12[0].numpy(), t=t12[0].numpy(), pose1=pose_matrix(f1.R, f1.t), pose2=pose_matrix(f2.R, f2.t),
        metric_scale=True, motion_known=True, source=sequence.source, scene=sequence.name,
        frames=(f1.name, f2.name), scores={k: _plain(v) for k, v in pair.scores.items()},
        generator={"filter": params["settings"], "size": params["size"], "split": params["split"],
                   "seed": params["seed"]})


def _plain(value):
    if isinstance(value, float) and not np.isfinite(value):
        return None if np.isnan(value) else str(value)
    return value


def filter_unit(params: dict, unit: int):
    """Work unit: filter sequence ``params['sequences'][unit]`` into encoded pair records."""
    from demon_data.executors import UnitResult
    from demon_data.pairs.engine import filter_sequence
    from demon_data.pairs.presets import FilterSettings
    from demon_data.pairs.testset import diverse_pairs
    from demon_data.sources.frames import SequenceError

    start = time.perf_counter()
    name = params["sequences"][unit]
    counters = collections.Counter(sequences=1)
    try:
        sequence = read_sequence(params, name)
    except SequenceError as error:
        if params["strict"]:
            raise InputError(str(error)) from None
        counters[f"sequences skipped: {error.reason}"] += 1
        return UnitResult([], dict(counters), {"read": time.perf_counter() - start})
    read_done = time.perf_counter()
    settings = FilterSettings.from_dict(params["settings"])
    result = filter_sequence(sequence, settings, np.random.SeedSequence([params["seed"], unit]),
                             strict=params["strict"], device=params.get("device", "cpu"))
    counters.update(result.counters)
    pairs = result.pairs
    if params["split"] == "test":
        pairs = diverse_pairs(pairs, params["test_quota"][unit])
        counters["test pairs"] += len(pairs)
        counters["test quota unfilled"] += params["test_quota"][unit] - len(pairs)
    filtered = time.perf_counter()
    records, keys = [], set()
    for pair in pairs:
        sample = make_sample(sequence, pair, result.cache, params)
        if sample.key in keys:  # released-code groups of different bins can repeat a pair
            counters["duplicate pairs dropped"] += 1
            continue
        keys.add(sample.key)
        records.append(sample.encode())
    counters["samples"] += len(records)
    counters["frames decoded"] = result.cache.decodes
    return UnitResult(records, dict(counters), {
        "read": read_done - start, "filter": filtered - read_done, "encode": time.perf_counter() - filtered})


# -- the command ----------------------------------------------------------------------------------

def add_filter_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by both filter commands (criteria, splits, output)."""
    from demon_data.commands.common import add_executor_arguments, add_size_argument, count, fraction, non_negative
    from demon_data.pairs.presets import PHOTO_ERROR_DEFAULT, number_or_off

    parser.add_argument("--root", type=Path, required=True, help="dataset root folder")
    parser.add_argument("--sequences", default=None, metavar="LIST",
                        help="sequences to use: a text file with one name per line (such as DeMoN's "
                             "sun3d_train_sequences.txt) or a comma-separated list (default: all found)")
    parser.add_argument("--out", type=Path, required=True, help="output directory for shards and manifest.json")
    add_size_argument(parser, allow_native=True)
    parser.add_argument("--split", choices=("train", "test"), default="train",
                        help="train: every sequence not in the split file; test: a diverse set of "
                             "--test-pairs pairs from the split file's sequences only")
    parser.add_argument("--split-file", type=Path, default=None,
                        help="text file naming the test scenes or sequences, one per line")
    parser.add_argument("--test-pairs", type=count, default=80, metavar="N",
                        help="pairs in a --split test set, spread evenly over its sequences (default 80)")
    parser.add_argument("--preset", choices=("paper", "released-code"), default="paper",
                        help="paper (default): baseline, visibility, photo-consistency; released-code: the "
                             "authors' SUN3D script (sharp frames, depth consistency, baseline bins, groups)")
    parser.add_argument("--strict", action="store_true",
                        help="stop with an error at the first bad file instead of counting and skipping it")
    parser.add_argument("--seed", type=non_negative, default=0, help="seed of the partner choice (default 0)")
    parser.add_argument("--device", default="cpu", help="torch device for the criteria (default cpu)")
    group = parser.add_argument_group(
        "criteria and candidates (default: the preset's; 'off' disables a threshold)")
    options = [
        ("--window", count, "largest frame offset between a reference and a candidate (paper: 30)"),
        ("--min-offset", count, "smallest frame offset (default 1)"),
        ("--stride", count, "every N-th usable frame is a reference (paper: 10)"),
        ("--max-partners", count, "pairs kept per reference (paper: 3, chosen at random; released-code: 10)"),
        ("--min-baseline", number_or_off, "metres (paper: 0.05)"),
        ("--max-baseline", number_or_off, "metres (default off)"),
        ("--max-axis-angle", number_or_off, "degrees between the optical axes (released-code: 70)"),
        ("--min-valid-depth", number_or_off, "fraction of pixels with depth (0.5)"),
        ("--min-visibility", number_or_off, "fraction of view 1 visible in view 2 (paper: 0.5)"),
        ("--max-photo-error", number_or_off, f"mean |I1 - warped I2| on [0,1] (paper: {PHOTO_ERROR_DEFAULT})"),
        ("--depth-ratio", number_or_off, "depth-consistency ratio (released-code: 0.9)"),
        ("--min-depth-finite", fraction, "fraction of pixels with a finite depth ratio, each way "
                                      "(released-code: 0.4)"),
        ("--min-depth-consistent", fraction, "fraction of the finite depth ratios within the ratio, "
                                          "each way (released-code: 0.7)"),
        ("--sharpness-window", count, "non-maximum suppression window in frames (released-code: 30)"),
        ("--check-stride", count, "measure depth and image criteria on every N-th pixel of view 1 in "
                                "each direction, N odd (default 3; 1 measures every pixel)"),
    ]
    for flag, kind, text in options:
        group.add_argument(flag, type=kind, default=None, help=text)
    group.add_argument("--gain-correction", action=argparse.BooleanOptionalAction, default=None,
                       help="fit a gain per pair before the photo-consistency error, for auto-exposure "
                            "(paper preset: on)")
    add_executor_arguments(parser)


def _names_from(text: str | None) -> list[str] | None:
    if text is None:
        return None
    if os.path.isfile(text):
        with open(text) as handle:
            lines = [line.split("#")[0].strip() for line in handle]
        return [line.rstrip("/") for line in lines if line]
    return [name.strip().rstrip("/") for name in text.split(",") if name.strip()]


def _in_test_set(name: str, tests: set[str], short) -> bool:
    """A sequence is a test sequence if it, its scene (SUN3D location) or its short name is listed."""
    return name in tests or name.split("/")[0] in tests or short(name) in tests


def choose_sequences(args, source: str) -> list[str]:
    """The sequences of this split, in a fixed order."""
    from demon_data.sources import sun3d, tum

    module = sun3d if source == "sun3d" else tum
    if not args.root.is_dir():
        raise InputError(f"{args.root}: not a folder")
    found = module.list_sequences(str(args.root))
    names = _names_from(args.sequences) or found
    if not names:
        layout = "{location}/{sequence}/image/" if source == "sun3d" else "{sequence}/rgb.txt"
        raise InputError(f"{args.root}: no sequences found ({layout})")
    if source == "tum":  # lists may use the short names (fr1_desk) of the folders
        folders = {tum.short_name(folder): folder for folder in found}
        names = [folders.get(name, name) for name in names]
    tests = _names_from(str(args.split_file)) if args.split_file else None
    if args.split_file and not args.split_file.is_file():
        raise InputError(f"{args.split_file}: split file not found")
    if tests is None and source == "tum":
        tests = list(tum.TEST_SEQUENCES)
    short = tum.short_name if source == "tum" else (lambda name: name)
    if tests is None:
        if args.split == "test":
            raise InputError("--split test needs --split-file naming the test scenes")
        return names
    test_set = set(tests)
    chosen = [n for n in names if _in_test_set(n, test_set, short) == (args.split == "test")]
    if not chosen:
        raise InputError(f"{args.root}: no {args.split} sequences among {len(names)} found")
    return chosen


def reader_options(args, source: str) -> dict:
    if source == "sun3d":
        return {"depth_dir": args.depth_dir, "max_depth_dt": args.max_depth_dt}
    return {"max_depth_dt": args.max_depth_dt, "max_pose_dt": args.max_pose_dt,
            "max_pose_gap": args.max_pose_gap,
            "depth_scale": args.depth_scale, "undistort": not args.no_undistort}


def check_metadata(args, source: str, names: list[str]) -> None:
    """Under --strict: read every sequence's lists and poses first, so that bad metadata stops
    the run before any work with a one-line error (pixel data is checked as it is decoded)."""
    from demon_data.sources.frames import SequenceError

    params = {"source": source, "root": str(args.root), "reader": reader_options(args, source)}
    for name in names:
        try:
            sequence = read_sequence(params, name)
        except SequenceError as error:
            raise InputError(str(error)) from None
        bad = next((f.problem for f in sequence.frames if f.problem), None)
        if bad:
            raise InputError(bad[1])


def run_filter(args, source: str):
    """Build the job, run it on the foundation's executor, print the rejection table."""
    from demon_data.commands.common import run_with_executor
    from demon_data.executors import Job
    from demon_data.pairs.presets import settings_for
    from demon_data.pairs.testset import quotas

    names = choose_sequences(args, source)
    if args.strict:
        check_metadata(args, source, names)
    overrides = {key: getattr(args, key) for key in (
        "window", "min_offset", "stride", "max_partners", "min_baseline", "max_baseline",
        "max_axis_angle", "min_valid_depth", "min_visibility", "max_photo_error", "depth_ratio",
        "min_depth_finite", "min_depth_consistent", "sharpness_window", "gain_correction",
        "check_stride")}
    try:
        settings = settings_for(args.preset, **overrides)
    except (TypeError, ValueError) as error:
        raise InputError(f"bad filter option: {error}") from None
    params = {
        "source": source, "root": str(args.root.resolve()), "sequences": names,
        "reader": reader_options(args, source), "settings": settings.as_dict(),
        "size": None if args.size is None else list(args.size), "split": args.split,
        "seed": args.seed, "strict": args.strict, "device": args.device,
        "test_quota": quotas(args.test_pairs, len(names)) if args.split == "test" else None,
    }
    job = Job(name=SOURCES[source], split=args.split, num_units=len(names), units_per_shard=1,
              unit_fn=filter_unit, unit_id="video-filter", params=params, unit_names=names,
              progress_counters=("frames", "candidates", "pairs kept"))
    report = run_with_executor(job, args)
    print(rejection_table(report.counters))
    return report


def rejection_table(counters: dict) -> str:
    """The summary table: sequences and frames skipped, candidates rejected per criterion."""
    rows = [("sequences", counters.get("sequences", 0))]
    rows += sorted((k, v) for k, v in counters.items() if k.startswith("sequences skipped"))
    rows += [("frames", counters.get("frames", 0)), ("frames decoded", counters.get("frames decoded", 0))]
    if "largest rotation correction" in counters:
        rows.append(("largest rotation correction", f"{counters['largest rotation correction']:.1e}"))
    rows += sorted((k, v) for k, v in counters.items() if k.startswith("frames ") and k not in
                   ("frames decoded",))
    rows += [("candidates tested", counters.get("candidates", 0)),
             ("  through the depth stage", counters.get("measured: depth", 0)),
             ("  through the image stage", counters.get("measured: images", 0))]
    rows += sorted(((k, v) for k, v in counters.items() if k.startswith("rejected: ")),
                   key=lambda kv: -kv[1])
    rows += [("pairs kept", counters.get("pairs kept", 0)), ("samples written", counters.get("samples", 0))]
    width = max(len(k) for k, _ in rows)
    return "\n".join(["rejections:"] + [f"  {k:<{width}}  {v:>9}" for k, v in rows])
