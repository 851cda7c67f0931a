"""Measured generality of the pose check's defaults: what they keep on every data set, the ones
that chose a limit and the ones that only report (docs/pose-check-generality.md).

Per set, the correct candidates (window 30, every frame a reference) that pass the geometric
criteria of the defaults (baseline, visibility, valid depth of view 1, then rotation <= 30
deg), and the same pairs with view 2 turned by 2 degrees: judged, correct kept (of all and of
judged), wrong kept, and why the correct ones not kept are not; then the same with each
judging rule off in turn. Sets: ``--real`` (``tum``, chose the pose-correction, speed,
uncertainty and spread limits), ``--real-report`` (``tum-fast``), ``--keyframes``
(``tum-keyframes``: JPEG key frames that translate; also written in filter-frames' per-frame
layout without times and read back), ``tum`` and ``tum-fast`` with their frame times removed,
and ``--videos`` synthetic sensor videos (video 0 chose the shutter skew; the defaults measure
it only with --shutter-readout). The measurements are the judge study's (:mod:`judge`).

Run: ``.venv/bin/python bench/studies/generality.py --frames 40 --videos 3``
"""

from __future__ import annotations

import collections
import dataclasses
import json
import os
import sys
import tempfile
import time

import numpy as np
import torch

from demon_data.errors import exit_on_bad_input
from demon_data.pairs import judging
from demon_data.pairs.registry import POSE_CORRECTION_DEFAULT
from demon_data.sources import posed_frames, tum

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # its sibling modules, also when loaded by path
from candidates import Views, geometric_candidates  # noqa: E402
from judge import SYNTHETIC_READOUT, calibrate_judge, judge_rows, judged, print_judged, synthetic_rows  # noqa: E402
from options import parse, study_parser  # noqa: E402


#: The defaults' limits that each data set chose (:mod:`pose` for the pose correction,
#: :func:`calibrate_judge` for the others); every other set only reports.
CHOSEN_ON = {"tum": "pose correction, angular speed, rotation uncertainty, point spread",
             "synthetic video 0": "shutter skew (measured only with --shutter-readout)"}
#: Decoded TUM depth written back as 16-bit PNG at TUM's own scale, so it reads back unchanged.
TUM_DEPTH_SCALE = 5000.0


def sequence_rows(sequence, rng) -> list[dict]:
    """:func:`judge_rows` of a recording's candidates that pass the geometric criteria of the
    defaults before the rotation limit (baseline, visibility, valid depth of view 1); frame
    times from the recording (none: NaN speeds, which no rule counts)."""
    views = Views(sequence)
    omega = judging.angular_velocity_deg(np.stack([f.R for f in sequence.frames]),
                                         np.array([f.timestamp for f in sequence.frames], np.float64))
    candidates = geometric_candidates(sequence, views, min_valid_depth=0.5)
    return judge_rows(sequence, views, candidates, omega, rng)


def without_times(sequence, root: str):
    """The recording's decoded frames in filter-frames' per-frame layout (PNG colour, depth PNG
    at TUM's scale, a camera-to-world 4 x 4 per row of ``poses.txt``, no times), read back by
    that reader: what a user's recording without timestamps gives the filters."""
    images, depths = zip(*(sequence.load(frame) for frame in sequence.frames))
    R, t = np.stack([f.R for f in sequence.frames]), np.stack([f.t for f in sequence.frames])
    options = posed_frames.write_sequence(root, "frames", list(images), list(depths), R, t, sequence.K,
                                          depth_scale=TUM_DEPTH_SCALE)
    read = posed_frames.read_sequence(root, "frames", **options)
    if not np.isnan([f.timestamp for f in read.frames]).all():
        raise RuntimeError(f"{root}: frames read back with times")
    return read


def untimed(rows) -> list[dict]:
    """The same measurements with the frame times unknown (what a layout without them reads)."""
    return [dict(r, speed1=float("nan"), speed2=float("nan"), **{"skew per second": float("nan")}) for r in rows]


def keep_rates(rows, limits=judging.DEFAULT_LIMITS, readout=None) -> dict:
    """Of the correct and the 2-degree rows within the rotation limit (all the geometric
    criteria of the defaults): how many the pose check judges and keeps, and why the correct
    ones not kept are not (``pose correction``: judged, corrected by more than the limit)."""
    rows = judged(rows, limits, readout)
    out = {}
    for error in ("correct", "2 deg"):
        group = [r for r in rows if r["error"] == error]
        inside = [r for r in group if r["rotation"] <= judging.MAX_ROTATION_DEFAULT]
        judge = [r for r in inside if r["reason"] is None]
        kept = [r for r in judge if r["rotation_deg"] <= POSE_CORRECTION_DEFAULT]
        out[error] = {"pairs": len(group), "geometric": len(inside), "judged": len(judge), "kept": len(kept),
                      "why not": collections.Counter(r["reason"] or "pose correction" for r in inside
                                                     if r not in kept)}
    return out


def _percent(part, whole) -> str:
    return f"{100 * part / whole:.1f} %" if whole else "-"


def print_generality(sets):
    """The Markdown table of docs/pose-check-generality.md: ``sets`` is ``[(name, frames,
    times, rows, readout)]``."""
    print("\n| data set | frames | times | limits chosen here | pairs (baseline, visibility, depth) | "
          "within 30 deg | judged | correct kept, of all | of judged | 2 deg wrong kept | "
          "correct not kept: why |")
    print("| --- | --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |")
    for name, frames, times, rows, readout in sets:
        rates = keep_rates(rows, readout=readout)
        right, wrong = rates["correct"], rates["2 deg"]
        why = ", ".join(f"{reason} {n}" for reason, n in right["why not"].most_common())
        print(f"| {name} | {frames} | {times} | {CHOSEN_ON.get(name, 'none: report')} | {right['pairs']} | "
              f"{right['geometric']} | {_percent(right['judged'], right['geometric'])} | "
              f"{_percent(right['kept'], right['geometric'])} | {_percent(right['kept'], right['judged'])} | "
              f"{_percent(wrong['kept'], wrong['geometric'])} | {why or '-'} |")


def print_rule_costs(sets):
    """Per data set, correct / 2-degree kept of all with the defaults and with each judging
    rule turned off in turn: which rule costs the correct pairs, and what it buys."""
    rules = ("max_angular_speed", "max_shutter_skew", "max_rotation_sd", "min_spread")
    print(f"\n{'kept of all, correct / 2 deg (%)':<44} {'defaults':>13} "
          + " ".join(f"{'no ' + rule.split('_', 1)[1]:>17}" for rule in rules))
    for name, _, _, rows, readout in sets:
        cells = []
        for limits in (judging.DEFAULT_LIMITS, *(dataclasses.replace(judging.DEFAULT_LIMITS, **{rule: None})
                                                 for rule in rules)):
            rates = keep_rates(rows, limits, readout)
            cells.append("/".join(f"{100 * rates[e]['kept'] / max(1, rates[e]['geometric']):.1f}"
                                  for e in ("correct", "2 deg")))
        print(f"{name:<44} {cells[0]:>13} " + " ".join(f"{c:>17}" for c in cells[1:]))


def recordings(args) -> tuple:
    """``(root, sequence)`` of the three real recordings: calibration, fast turns, JPEG key frames."""
    return ((args.real, "rgbd_dataset_freiburg1_rpy"), (args.real_report, "rgbd_dataset_freiburg1_rpy"),
            (args.keyframes, "rgbd_dataset_freiburg3_cabinet"))


def generality_rows(args) -> dict:
    """Measured rows per data set (each its own random turns), cached under ``--data``."""
    cache = os.path.join(args.data, f"generality-rows-{args.videos}x{args.frames}.json") if args.data else None
    if cache and os.path.isfile(cache):
        with open(cache) as handle:
            return json.load(handle)
    rows = {}
    for seed, (name, (root, sequence_name)) in enumerate(zip(("tum", "tum-fast", "tum-keyframes"), recordings(args))):
        sequence = tum.read_sequence(root, sequence_name)
        rows[name] = sequence_rows(sequence, np.random.default_rng(seed))
        print(f"{name}: {len(sequence.frames)} frames, {len(rows[name]) // 2} candidates measured", flush=True)
        if name == "tum-keyframes":
            with tempfile.TemporaryDirectory() as folder:
                rows[f"{name}, no times"] = sequence_rows(without_times(sequence, folder),
                                                          np.random.default_rng(seed))
    for seed in range(args.videos):
        rows[f"synthetic video {seed}"] = synthetic_rows(seed, args.frames, np.random.default_rng(100 + seed),
                                                          offset=None, min_valid_depth=0.5)
        print(f"synthetic video {seed}: {len(rows[f'synthetic video {seed}']) // 2} candidates measured", flush=True)
    if cache:
        os.makedirs(args.data, exist_ok=True)
        with open(cache, "w") as handle:
            json.dump(rows, handle)
    return rows


def generality_study(args):
    torch.set_num_threads(1)
    folders = [os.path.join(root, name) for root, name in recordings(args)]
    if not all(os.path.isdir(folder) for folder in folders):
        print(f"{', '.join(folders)}: one is absent, generality study skipped")
        return
    started = time.process_time()
    rows = generality_rows(args)
    videos = [rows[f"synthetic video {seed}"] for seed in range(args.videos)]
    chosen = calibrate_judge(rows["tum"], videos[0])
    print(f"\nlimits the calibration sets choose (calibrate_judge): angular speed <= {chosen.max_angular_speed:g} "
          f"deg/s, rotation uncertainty <= {chosen.max_rotation_sd:g} deg, point spread >= {chosen.min_spread:g} "
          f"(tum); shutter skew <= {chosen.max_shutter_skew:g} deg (synthetic video 0); defaults: "
          f"{judging.DEFAULT_LIMITS}, pose correction <= {POSE_CORRECTION_DEFAULT} deg, rotation <= "
          f"{judging.MAX_ROTATION_DEFAULT:g} deg")
    others = [row for video in videos[1:] for row in video]
    frames = {name: f"{len(sequence.frames)} {sequence.name}" for name, sequence in zip(
        ("tum", "tum-fast", "tum-keyframes"), (tum.read_sequence(root, name) for root, name in recordings(args)))}
    sets = [("tum", frames["tum"], "TUM", rows["tum"], None),
            ("tum-fast", frames["tum-fast"], "TUM", rows["tum-fast"], None),
            ("tum-keyframes", frames["tum-keyframes"], "TUM", rows["tum-keyframes"], None),
            ("tum-keyframes, no times", frames["tum-keyframes"], "none (filter-frames)",
             rows["tum-keyframes, no times"], None),
            ("tum, no times", frames["tum"], "none", untimed(rows["tum"]), None),
            ("tum-fast, no times", frames["tum-fast"], "none", untimed(rows["tum-fast"]), None),
            ("synthetic video 0", f"{args.frames}, 320x240", "30 Hz", videos[0], None),
            (f"synthetic videos 1-{args.videos - 1}", f"{args.videos - 1} x {args.frames}", "30 Hz", others, None),
            (f"synthetic videos 1-{args.videos - 1}, --shutter-readout", f"{args.videos - 1} x {args.frames}",
             "30 Hz", others, SYNTHETIC_READOUT)]
    print_generality(sets)
    print_rule_costs(sets)
    for name, _, _, part, readout in sets:
        print_judged(name, judged(part, judging.DEFAULT_LIMITS, readout), judging.MAX_ROTATION_DEFAULT)
    print(f"\n{time.process_time() - started:.0f} CPU seconds")


def main():
    generality_study(parse(study_parser(__doc__, recordings=("real", "real_report", "keyframes"),
                                        data="keep the measured rows here, and reuse them on a rerun")))


if __name__ == "__main__":
    with exit_on_bad_input(os.path.basename(__file__)):
        main()
