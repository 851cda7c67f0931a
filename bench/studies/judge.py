"""When the pose check can judge a pair (:mod:`demon_data.pairs.judging`): the measurements
behind ``judging.DEFAULT_LIMITS``.

Candidates that pass baseline and visibility, with the stored pose and view 2 turned by 2
degrees (and, on synthetic video, poses recorded 10 ms late), on the real frames of ``--real``
(where the speed, uncertainty and spread limits are chosen), on ``--real-report``
(``tum-fast``, reported) and on ``--videos`` synthetic fast-turning sensor videos
(``synth/video.py:sensor_video``; the shutter-skew limit chosen on video 0, reported on the
others). Tables per injected error and per rotation bin: judged, kept of judged, kept of all,
and why the others cannot be judged (docs/writers.md, "Where the pose check cannot judge").
``--data DIR`` keeps the measured rows for a rerun.

Run: ``.venv/bin/python bench/studies/judge.py --frames 40 --videos 3``
"""

from __future__ import annotations

import collections
import json
import os
import sys
import time
import types

import numpy as np
import torch

from demon_data.errors import exit_on_bad_input
from demon_data.pairs import alignment, criteria, judging
from demon_data.pairs.registry import POSE_CORRECTION_DEFAULT
from demon_data.sources import tum
from demon_data.synth import video as synthetic

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # its sibling modules, also when loaded by path
from candidates import ArrayViews, Views, geometric_candidates, turned  # noqa: E402
from options import parse, study_parser  # noqa: E402


#: Rotation bins of the judge study's tables, degrees.
ROTATION_BINS = ((0, 10), (10, 20), (20, 30), (30, 45), (45, 60), (60, 90), (90, 180))
#: Rolling-shutter readout of the synthetic videos' camera, seconds (known there, unknown for the real one).
SYNTHETIC_READOUT = synthetic.SensorModel().readout


def judge_rows(sequence, views, candidates, omega, rng, recorded=None) -> list[dict]:
    """Per candidate and injected error, what the judge reads and the pose check's correction.
    ``omega``: angular velocities of the frames (:func:`judging.angular_velocity_deg`);
    ``recorded``: ``{name: (R, t)}`` further recorded poses (e.g. offset in time) to test."""
    K = torch.as_tensor(sequence.K, dtype=torch.float32)
    rows = []
    for i, j in candidates:
        (image1, depth1), (image2, depth2) = views.get(i), views.get(j)
        reference = alignment.Reference(alignment.grey(image1[None])[0], depth1, K)
        R12, t12 = views.motion(i, j)
        motions = {"correct": (R12, t12), "2 deg": turned(R12, t12, 2, rng)}
        for name, (R, t) in (recorded or {}).items():
            motions[name] = tuple(m.float() for m in criteria.motion(*(torch.as_tensor(a)[None] for a in
                                                                        (R[i], t[i], R[j], t[j]))))
        for error, (R, t) in motions.items():
            result = alignment.photometric_correction(reference, alignment.grey(image2[None]), R, t, depth2[None])
            rows.append({"i": i, "error": error, "rotation": float(criteria.rotation_deg(R12)),
                         "speed1": float(np.linalg.norm(omega[i])), "speed2": float(np.linalg.norm(omega[j])),
                         "skew per second": float(judging.shutter_skew_deg(omega[i][None], omega[j][None], R12, 2.0)),
                         **{key: float(result[key][0]) for key in ("rotation_deg", "rotation_sd_deg", "spread")}})
    return rows


def judged(rows, limits: "judging.JudgeLimits", readout):
    """Rows with ``reason`` (None: the check judges) under ``limits`` for a camera of ``readout``."""
    skew = [r["skew per second"] * readout if readout is not None else float("nan") for r in rows]
    reasons = judging.judgement(limits, [r["speed1"] for r in rows], [r["speed2"] for r in rows], skew,
                                [r["rotation_sd_deg"] for r in rows], [r["spread"] for r in rows])
    return [dict(r, reason=reason) for r, reason in zip(rows, reasons)]


def calibrate_judge(real_rows, synthetic_rows) -> "judging.JudgeLimits":
    """The judge's limits. From the real calibration frames: the fastest frame they hold (rounded
    up to 10 deg/s), the correct pairs' 99th percentile of the rotation uncertainty (up to 0.01
    deg) and their 1st percentile of the point spread (down to 1/16). The shutter skew needs the
    camera's readout, which only the synthetic video knows: the largest multiple of 0.1 deg at
    which at least 90 % of the correct pairs whose skew lies within 0.5 deg below it are kept."""
    correct = [r for r in real_rows if r["error"] == "correct"]
    speed = 10 * np.ceil(max(max(r["speed1"], r["speed2"]) for r in correct) / 10)
    sd = 0.01 * np.ceil(100 * np.nanpercentile([r["rotation_sd_deg"] for r in correct], 99))
    spread = np.floor(16 * np.nanpercentile([r["spread"] for r in correct], 1)) / 16
    skews = [(r["skew per second"] * SYNTHETIC_READOUT, r["rotation_deg"] <= POSE_CORRECTION_DEFAULT)
             for r in synthetic_rows if r["error"] == "correct"]
    skew = 0.5
    for limit in np.arange(0.5, 5.0, 0.1):
        near = [kept for value, kept in skews if limit - 0.5 < value <= limit]
        if len(near) >= 5 and np.mean(near) >= 0.9:
            skew = float(limit)
    return judging.JudgeLimits(max_angular_speed=float(speed), max_shutter_skew=round(skew, 1),
                               max_rotation_sd=float(round(sd, 2)), min_spread=float(spread))


def print_judged(title, rows, max_rotation):
    """Per injected error and per rotation bin: pairs, judged, kept (of all and of the judged)."""
    limit = POSE_CORRECTION_DEFAULT
    print(f"\n{title}")
    print(f"{'poses':<14} {'pairs':>6} {'judged':>7} {'kept':>6} {'kept of judged':>15}   (%; rotation <= "
          f"{max_rotation:g} deg, pose correction <= {limit} deg)")
    for error in dict.fromkeys(r["error"] for r in rows):
        group = [r for r in rows if r["error"] == error]
        judge = [r for r in group if r["reason"] is None and r["rotation"] <= max_rotation]
        kept = [r for r in judge if r["rotation_deg"] <= limit]
        print(f"{error:<14} {len(group):>6} {100 * len(judge) / len(group):>7.1f} {100 * len(kept) / len(group):>6.1f} "
              f"{100 * len(kept) / max(1, len(judge)):>15.1f}")
    print(f"{'rotation bin':<14} {'pairs':>6} {'judged':>7} {'kept 0':>7} {'kept 2':>7}  {'cannot judge (reasons)'}")
    for lo, hi in ROTATION_BINS:
        group = [r for r in rows if lo <= r["rotation"] < hi]
        if not group:
            continue
        correct = [r for r in group if r["error"] == "correct"]
        wrong = [r for r in group if r["error"] == "2 deg"]
        judge = [r for r in correct if r["reason"] is None and r["rotation"] <= max_rotation]
        kept0 = sum(r["rotation_deg"] <= limit for r in judge)
        kept2 = sum(r["reason"] is None and r["rotation"] <= max_rotation and r["rotation_deg"] <= limit for r in wrong)
        reasons = collections.Counter(r["reason"] or "rotation" for r in correct if r not in judge)
        print(f"{lo:>3}-{hi:<3} deg     {len(correct):>6} {100 * len(judge) / len(correct):>7.1f} "
              f"{100 * kept0 / max(1, len(judge)):>7.1f} {100 * kept2 / max(1, len(wrong)):>7.1f}  "
              + ", ".join(f"{k} {v}" for k, v in reasons.most_common()))


def _real_rows(root, rng):
    sequence = tum.read_sequence(root, "rgbd_dataset_freiburg1_rpy")
    views = Views(sequence)
    omega = judging.angular_velocity_deg(np.stack([f.R for f in sequence.frames]),
                                         np.array([f.timestamp for f in sequence.frames]))
    return judge_rows(sequence, views, geometric_candidates(sequence, views), omega, rng)


def synthetic_rows(seed, frames, rng, offset=0.01, min_valid_depth=None):
    """A fast-turning sensor video (rolling shutter, blur, depth noise) at 320 x 240; the recorded
    poses also ``offset`` seconds late (camera-to-motion-capture synchronisation; None: not)."""
    sensor = synthetic.SensorModel()
    K, images, depths, R, t, times = synthetic.sensor_video(frames, (320, 240), sensor, seed=seed)
    views = ArrayViews(images, depths, R, t)
    sequence = types.SimpleNamespace(K=K, usable=list(range(frames)))
    omega = judging.angular_velocity_deg(R, times)
    late = {} if offset is None else {f"{1000 * offset:.0f} ms late": synthetic.shaky_trajectory(times + offset, sensor,
                                                                                                   seed=seed)}
    candidates = geometric_candidates(sequence, views, stride=2, min_valid_depth=min_valid_depth)
    return judge_rows(sequence, views, candidates, omega, rng, late)


def judge_study(args):
    torch.set_num_threads(1)
    rng = np.random.default_rng(13)
    calibration = os.path.join(args.real, "rgbd_dataset_freiburg1_rpy")
    report = os.path.join(args.real_report, "rgbd_dataset_freiburg1_rpy")
    if not (os.path.isdir(calibration) and os.path.isdir(report)):
        print(f"{calibration} or {report}: absent, judge study skipped")
        return
    started = time.process_time()
    cache = os.path.join(args.data, f"judge-rows-{args.videos}x{args.frames}.json") if args.data else None
    if cache and os.path.isfile(cache):
        with open(cache) as handle:
            real, fast, videos = json.load(handle)
    else:
        real, fast = _real_rows(args.real, rng), _real_rows(args.real_report, rng)
        videos = [synthetic_rows(seed, args.frames, rng) for seed in range(args.videos)]
        if cache:
            os.makedirs(args.data, exist_ok=True)
            with open(cache, "w") as handle:
                json.dump([real, fast, videos], handle)
    limits = calibrate_judge(real, videos[0])
    max_rotation = judging.MAX_ROTATION_DEFAULT
    print(f"judge limits: angular speed <= {limits.max_angular_speed:g} deg/s, rotation uncertainty <= "
          f"{limits.max_rotation_sd:g} deg, point spread >= {limits.min_spread:g} (chosen on {args.real}); "
          f"shutter skew <= {limits.max_shutter_skew:g} deg (chosen on synthetic video 0)")
    print_judged(f"real, calibration ({args.real})", judged(real, limits, None), max_rotation)
    print_judged(f"real, report ({args.real_report})", judged(fast, limits, None), max_rotation)
    print_judged(f"synthetic video 0 ({args.frames} frames, 320x240, rolling shutter {1000 * SYNTHETIC_READOUT:g} ms, "
                 "blur, depth noise; the skew's calibration)", judged(videos[0], limits, SYNTHETIC_READOUT), max_rotation)
    others = [row for video in videos[1:] for row in video]
    print_judged(f"synthetic videos 1-{len(videos) - 1} (report)", judged(others, limits, SYNTHETIC_READOUT),
                 max_rotation)
    print_judged("  the same, readout unknown (skew not measured)", judged(others, limits, None), max_rotation)
    print_judged("  the same, defaults (judging.DEFAULT_LIMITS)", judged(others, judging.DEFAULT_LIMITS,
                                                                         SYNTHETIC_READOUT), max_rotation)
    print(f"\n{time.process_time() - started:.0f} CPU seconds")


def main():
    judge_study(parse(study_parser(__doc__, recordings=("real", "real_report"), data="keep the measured rows here, and reuse them on a rerun")))


if __name__ == "__main__":
    with exit_on_bad_input(os.path.basename(__file__)):
        main()
