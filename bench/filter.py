"""Pair-filter speed at 640 x 480, and the measurements behind the pose-check and
photo-consistency defaults.

Speed (default): a synthetic 640 x 480 video in SUN3D's layout (JPEG images, bit-rotated
depth PNGs) is filtered with the ``paper`` preset. Our figures: candidate pairs decided per
second and frames per second of the engine (each frame decoded once, cheapest criteria
first, batched, partners drawn in random order until enough survive), and the same with
every pose-surviving candidate measured in full (``--max-partners`` unlimited). Baseline,
measured in the same run on the same candidates: the straightforward filter that decodes
both frames of every candidate and computes every criterion on it. Then the whole command
on two sequences with two workers (wall clock, encoding included).

Photo study (``--photo-study``): the photo-consistency error of candidate pairs (baseline
>= 5 cm, visibility >= 50 %) on a video with real-sensor effects (per-frame exposure gain
0.93-1.07, Gaussian noise of 2 grey levels, JPEG quality 90 with 4:2:0 chroma, Kinect-like
depth noise 1.2 mm + 1.9 mm (z - 0.4)^2 quantised to mm, and reconstruction-like pose noise
of 0.2 degrees and 5 mm), for the recorded poses ("clean") and for view 2's pose rotated by
1, 2, 3 and 5 degrees about a random axis. It prints percentiles per group, with and without
gain correction, and the threshold halfway between the clean 98th and the 3-degree 2nd
percentiles.

Pose study (``--pose-study``): the measurements behind the ``paper`` preset's photometric
pose check. Candidates (window 30, every frame a reference) that pass the geometric criteria
(baseline >= 5 cm, visibility >= 50 %) on the real TUM frames (``--real``, default
``../shared/realdata/tum``; skipped when absent) and on synthetic video with real-sensor
effects (as in the photo study, 320 x 240), with the stored pose ("correct") and with view 2
turned about its own centre by 1, 2 and 4 degrees about a random axis. Criteria compared:
the absolute photo-consistency error (gain-corrected) at 0.045 and 0.07; its median over the
pixels instead of the mean (robust to occlusions and specularities); whether the stored
pose is a local minimum of that error (against turns of 0.5 degrees about each axis); the
pose check aligning the rotation (3 parameters, the default) and all six parameters (its
rotation, and the image displacement it causes). The real sequence is cut into halves
(reference frames before / after the middle): the threshold is chosen on one half
(halfway between the correct pairs' 95th and the 2-degree pairs' 5th percentile) and the
keep / reject rates are reported on both. Then the engine's speed on the real frames at
640 x 480, one core: candidates per second (wall and process time) with the pose check
and, in the same run, with the absolute criterion.

Measured (``--pose-study --videos 2 --frames 40``, shared machine), % of correct pairs kept /
% rejected at 1, 2, 4 degrees:

=========================================  =====  ======  ======  ======  ======
criterion (real TUM fr1/rpy, 227 pairs)    limit  kept 0  rej 1   rej 2   rej 4
=========================================  =====  ======  ======  ======  ======
absolute photo error, --max-photo-error    0.045     1.8    99.6   100.0   100.0
absolute photo error                       0.07     39.6    82.8    97.4   100.0
median photo error, half 1 (0.045 either)  0.045    74.1    38.8    72.9    91.8
median photo error, half 2                 0.045    58.5    58.5    78.9    94.4
stored pose a local minimum                  -       5.7   100.0   100.0   100.0
6 parameters, rotation (half 1 -> half 2)  2.5      89.4    14.8    30.3    95.8
6 parameters, displacement (half 1 -> 2)   1.0      90.8    54.9    91.5    99.3
pose check (half 1 -> half 2)              1.5      97.9    23.9    86.6   100.0
pose check (half 2 -> half 1)              1.2      88.2    57.6   100.0   100.0
pose check, paper preset, all pairs        1.3      94.7    47.6    96.5   100.0
  first half / second half                 1.3   91.8/96.5 49/47 100/94.4  100
pose check, synthetic (227 pairs)          1.3     100.0    16.3    99.6   100.0
absolute photo error, synthetic            0.045    98.2    32.2    80.6    98.7
=========================================  =====  ======  ======  ======  ======

Speed on the real frames (one core, process time): paper preset 192-233 candidates per
CPU-second, the absolute criterion 224-249 in the same runs; the pose check costs
15-18 ms of CPU per candidate that reaches it.

Judge study (``--judge-study``): when the pose check can judge a pair
(:mod:`demon_data.pairs.judging`). Candidates that pass baseline and visibility, with the
stored pose and view 2 turned by 2 degrees (and, on synthetic video, poses recorded 10 ms
late), on the real frames of ``--real`` (where the speed, uncertainty and spread limits are
chosen), on ``--real-report`` (``tum-fast``, reported) and on ``--videos`` synthetic
fast-turning sensor videos (``synth/video.py:sensor_video``; the shutter-skew limit chosen on
video 0, reported on the others). Tables per injected error and per rotation bin: judged,
kept of judged, kept of all, and why the others cannot be judged (docs/writers.md, "Where the pose
check cannot judge"). ``--data DIR`` keeps the measured rows for a rerun.

Generality (``--generality``): what the defaults keep on every data set, the ones that chose a
limit and the ones that only report (docs/pose-check-generality.md). Per set, the correct
candidates (window 30, every frame a reference) that pass the geometric criteria of the
defaults (baseline, visibility, valid depth of view 1, then rotation <= 30 deg), and the same
pairs with view 2 turned by 2 degrees: judged, correct kept (of all and of judged), wrong
kept, and why the correct ones not kept are not; then the same with each judging rule off in
turn. Sets: ``--real`` (``tum``, chose the pose-correction, speed, uncertainty and spread
limits), ``--real-report`` (``tum-fast``), ``--keyframes`` (``tum-keyframes``: JPEG key frames
that translate; also written in filter-frames' per-frame layout without times and read back),
``tum`` and ``tum-fast`` with their frame times removed, and ``--videos`` synthetic sensor
videos (video 0 chose the shutter skew; the defaults measure it only with --shutter-readout).

Run: ``.venv/bin/python bench/filter.py [--frames 60]``,
``.venv/bin/python bench/filter.py --photo-study``,
``.venv/bin/python bench/filter.py --pose-study`` and
``.venv/bin/python bench/filter.py --judge-study --frames 40 --videos 3`` and
``.venv/bin/python bench/filter.py --generality --frames 40 --videos 3``.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
import types

import cv2
import numpy as np
import torch

from demon_data import geometry
from demon_data.cli import OneLineErrorParser
from demon_data.commands.common import count
from demon_data.errors import InputError, exit_on_bad_input
from demon_data.pairs import alignment, criteria, judging
from demon_data.pairs.engine import SequenceFilter
from demon_data.pairs.presets import OFF, settings_for
from demon_data.pairs.registry import POSE_CORRECTION_DEFAULT
from demon_data.sources import posed_frames, sun3d, tum
from demon_data.synth import video as synthetic

SIZE = (640, 480)


def make_video(root: str, name: str, frames: int, seed: int, size=SIZE):
    K, images, depths, R, t = synthetic.video_with_faults(frames, size, seed=seed)
    sun3d.write_sequence(root, name, images, depths, K, R, t)


def straightforward(sequence, settings, candidates):
    """Every candidate: decode both frames from disk, compute every criterion (B = 1), the
    photo-consistency error and the pose check included."""
    K = torch.as_tensor(sequence.K, dtype=torch.float32)[None]
    for i, j in candidates:
        (image1, depth1), (image2, depth2) = (sequence.load(sequence.frames[k]) for k in (i, j))
        f1, f2 = sequence.frames[i], sequence.frames[j]
        R12, t12 = criteria.motion(*(torch.as_tensor(a)[None] for a in (f1.R, f1.t, f2.R, f2.t)))
        R12, t12 = R12.float(), t12.float()
        d1 = torch.from_numpy(depth1)[None]
        im1 = torch.from_numpy(image1).permute(2, 0, 1)[None].float() / 255
        im2 = torch.from_numpy(image2).permute(2, 0, 1)[None].float() / 255
        reference = alignment.Reference(alignment.grey(im1)[0], d1[0], K[0])
        scores = (criteria.baseline(t12), criteria.optical_axis_angle_deg(R12),
                  criteria.valid_depth_fraction(d1), criteria.visibility(d1, K, R12, t12, depth2.shape),
                  criteria.photo_consistency(im1, im2, d1, K, R12, t12),
                  criteria.pose_correction(reference, alignment.grey(im2), R12, t12, torch.from_numpy(depth2)[None]))
        _ = [bool(s <= settings.max_pose_correction) for s in scores[-1:]]


def engine_rates(sequence, baseline_candidates: int):
    """``(label, candidates/s, frames/s)`` of the engine in both modes and of the straightforward
    filter (timed on an even sample of the same candidates), one core, this process."""
    paper = settings_for("paper")
    rows = []
    for label, settings in (("ours, paper preset", paper),
                            ("ours, every candidate measured", paper.replace(max_partners=10 ** 9))):
        engine = SequenceFilter(sequence, settings, np.random.SeedSequence(0), record=True)
        t0 = time.perf_counter()
        result = engine.run()
        seconds = time.perf_counter() - t0
        c = result.counters
        rows.append((label, c["candidates"] / seconds, len(sequence.frames) / seconds))
        print(f"{label}: {c['candidates']} candidates ({c['measured: images']} through the image stage), "
              f"{result.frames.decodes} decodes, {len(result.pairs)} kept, {seconds:.2f} s")
    candidates = [(i, j) for i, j, _ in engine.decisions]
    subset = candidates[:: max(1, len(candidates) // baseline_candidates)]
    t0 = time.perf_counter()
    straightforward(sequence, paper, subset)
    seconds = time.perf_counter() - t0
    print(f"straightforward: {len(subset)} of the {len(candidates)} candidates, {seconds:.2f} s")
    rate = len(subset) / seconds
    rows.append(("straightforward", rate, rate * len(sequence.frames) / len(candidates)))
    return rows


def measure(quick: bool = True) -> list[dict]:
    """Rows for bench/run.py: one 640 x 480 video (24 frames quick, 60 full), one core."""
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as root:
        make_video(root, "bench/seq", 24 if quick else 60, seed=0)
        rows = engine_rates(sun3d.read_sequence(root, "bench/seq"), 20 if quick else 40)
    base = rows[-1]
    return [{"stage": f"filter 640x480, {label[6:]}, candidates/s, 1 core (vs straightforward)",
             "ours": rate, "baseline": base[1]} for label, rate, _ in rows[:2]] + [
            {"stage": "filter 640x480, paper preset, frames/s, 1 core (vs straightforward)",
             "ours": rows[0][2], "baseline": base[2]}]


def speed(args):
    torch.set_num_threads(1)
    root = args.data or tempfile.mkdtemp(prefix="bench_filter_")
    names = ["bench/seq_a", "bench/seq_b"]
    started = time.perf_counter()
    for k, name in enumerate(names):
        if not os.path.isdir(os.path.join(root, name)):
            make_video(root, name, args.frames, seed=k)
    print(f"data: {root} ({len(names)} x {args.frames} frames at {SIZE[0]}x{SIZE[1]}, "
          f"{time.perf_counter() - started:.0f} s to make)")
    rows = engine_rates(sun3d.read_sequence(root, names[0]), args.baseline_candidates)
    base_rate = rows[-1][1]
    print(f"\n{'one core (torch 1 thread)':<34} {'candidates/s':>13} {'frames/s':>9} {'x straightforward':>18}")
    for label, rate, fps in rows:
        print(f"{label:<34} {rate:>13.1f} {fps:>9.1f} {rate / base_rate:>18.1f}")
    out = tempfile.mkdtemp(prefix="bench_filter_out_")
    t0 = time.perf_counter()
    command = [sys.executable, "-m", "demon_data.cli", "filter-sun3d", "--root", root, "--out", out,
               "--workers", "2", "--quiet"]
    subprocess.run(command, capture_output=True, text=True, check=True)
    seconds = time.perf_counter() - t0
    with open(os.path.join(out, "manifest.json")) as handle:
        manifest = json.load(handle)
    counters, timings = manifest["counters"], manifest["timings"]
    print(f"\ncommand, 2 workers, 2 sequences: {counters['candidates']} candidates, {2 * args.frames} frames, "
          f"{counters['samples']} samples in {seconds:.1f} s wall (worker start-up included); worker "
          f"seconds: read {timings['read']:.1f}, filter {timings['filter']:.1f} "
          f"({counters['candidates'] / timings['filter']:.1f} candidates/s per worker), encode "
          f"{timings['encode']:.1f} ({1000 * timings['encode'] / max(1, counters['samples']):.0f} ms per sample)")


# -- photo-consistency study ----------------------------------------------------------------------

def _degrade(images, depths, R, t, rng):
    """Real-sensor effects on a rendered video (see the module docstring)."""
    out_images, out_depths = [], []
    for image, depth in zip(images, depths):
        noisy = image.astype(np.float32) * rng.uniform(0.93, 1.07) + rng.normal(0, 2.0, image.shape)
        ok, jpeg = cv2.imencode(".jpg", np.clip(noisy, 0, 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 90])
        out_images.append(cv2.imdecode(jpeg, cv2.IMREAD_UNCHANGED))
        sigma = 0.0012 + 0.0019 * (depth - 0.4) ** 2
        out_depths.append(np.round((depth + rng.normal(0, 1, depth.shape) * sigma) * 1000) / 1000)
    noise = [geometry.angle_axis_to_matrix(torch.as_tensor(rng.normal(0, np.radians(0.2) / np.sqrt(3), 3)))
             for _ in R]
    R = np.stack([n.numpy() @ r for n, r in zip(noise, R)])
    t = t + rng.normal(0, 0.005 / np.sqrt(3), t.shape)
    return out_images, [d.astype(np.float32) for d in out_depths], R, t


def photo_study(args):
    torch.set_num_threads(1)
    size = (320, 240)
    rng = np.random.default_rng(7)
    groups = {"clean": [], "1 deg": [], "2 deg": [], "3 deg": [], "5 deg": []}
    gain = {name: [] for name in groups}
    for seed in range(args.videos):
        K, images, depths, R_true, t_true = synthetic.video_with_faults(args.frames, size, seed=seed)
        images, depths, R, t = _degrade(images, depths, R_true, t_true, rng)
        Kt = torch.as_tensor(K, dtype=torch.float32)[None]
        for i in range(0, args.frames, 5):
            for j in range(i + 3, min(i + 31, args.frames), 4):
                for name in groups:
                    R2 = R[j]
                    if name != "clean":
                        axis = rng.normal(size=3)
                        angle = np.radians(float(name.split()[0]))
                        R2 = geometry.angle_axis_to_matrix(torch.as_tensor(axis / np.linalg.norm(axis) * angle)).numpy() @ R2
                    R12, t12 = criteria.motion(*(torch.as_tensor(a)[None] for a in (R[i], t[i], R2, t[j])))
                    R12, t12 = R12.float(), t12.float()
                    d1 = torch.from_numpy(depths[i])[None]
                    if criteria.baseline(t12) < 0.05 or criteria.visibility(d1, Kt, R12, t12, d1.shape[1:]) < 0.5:
                        continue
                    im1 = torch.from_numpy(images[i]).permute(2, 0, 1)[None].float() / 255
                    im2 = torch.from_numpy(images[j]).permute(2, 0, 1)[None].float() / 255
                    groups[name].append(float(criteria.photo_consistency(im1, im2, d1, Kt, R12, t12)))
                    gain[name].append(float(criteria.photo_consistency(im1, im2, d1, Kt, R12, t12, True)))
    percentiles = (2, 5, 50, 95, 98)
    for title, data in (("photo-consistency error", groups), ("with gain correction", gain)):
        print(f"\n{title} ({size[0]}x{size[1]}, {args.videos} videos)")
        print(f"{'poses':<8} {'pairs':>6} " + " ".join(f"{'p' + str(p):>7}" for p in percentiles))
        for name, values in data.items():
            print(f"{name:<8} {len(values):>6} " + " ".join(f"{v:7.4f}" for v in np.percentile(values, percentiles)))
        threshold = 0.5 * (np.percentile(data["clean"], 98) + np.percentile(data["3 deg"], 2))
        kept = {name: np.mean(np.asarray(v) <= threshold) for name, v in data.items()}
        print(f"threshold halfway between clean p98 and 3-degree p2: {threshold:.4f}; kept: "
              + ", ".join(f"{name} {100 * fraction:.1f}%" for name, fraction in kept.items()))


# -- pose-check study -------------------------------------------------------------------------------

ERRORS = (0, 1, 2, 4)  # injected rotation errors, degrees (0: the stored pose)
TURN = 0.5  # degrees of the local-minimum test's turns


def turned(R12, t12, degrees, rng):
    """The motion with view 2 turned about its own centre by ``degrees`` about a random axis."""
    if degrees == 0:
        return R12, t12
    axis = rng.normal(size=3)
    turn = geometry.angle_axis_to_matrix(torch.as_tensor(axis / np.linalg.norm(axis) * np.radians(degrees)))
    turn = turn.to(R12.dtype)
    return turn @ R12, (turn @ t12[..., None])[..., 0]


def geometric_candidates(sequence, views, window=30, stride=1, min_valid_depth=None):
    """``(i, j)`` within ``window`` frames that pass baseline >= 5 cm and visibility >= 50 % (and,
    given ``min_valid_depth``, have depth on that share of view 1's pixels)."""
    K = torch.as_tensor(sequence.K, dtype=torch.float32)[None]
    found = []
    for i in sequence.usable[::stride]:
        if min_valid_depth is not None and float(criteria.valid_depth_fraction(views.depth(i)[None])) < min_valid_depth:
            continue
        for j in sequence.usable:
            if not 1 <= j - i <= window:
                continue
            R12, t12 = views.motion(i, j)
            if float(criteria.baseline(t12)) < 0.05:
                continue
            depth1, K1 = criteria.subgrid(views.depth(i)[None], K, 3)
            if float(criteria.visibility(depth1, K1, R12, t12, views.depth(i).shape, K)) >= 0.5:
                found.append((i, j))
    return found


class _Views:
    """Decoded frames of a sequence as tensors (image [3, H, W] on [0, 1], depth [H, W])."""

    def __init__(self, sequence):
        self.sequence, self.items = sequence, {}

    def get(self, i):
        if i not in self.items:
            image, depth = self.sequence.load(self.sequence.frames[i])
            self.items[i] = (torch.from_numpy(image).permute(2, 0, 1).float() / 255, torch.from_numpy(depth))
        return self.items[i]

    def depth(self, i):
        return self.get(i)[1]

    def motion(self, i, j):
        f1, f2 = self.sequence.frames[i], self.sequence.frames[j]
        R12, t12 = criteria.motion(*(torch.as_tensor(a)[None] for a in (f1.R, f1.t, f2.R, f2.t)))
        return R12.float(), t12.float()


def pair_criteria(image1, depth1, image2, depth2, K, R12, t12) -> dict[str, float]:
    """Every compared criterion's score of one pair (tensors of batch 1, full size)."""
    K = K.float()
    sub_depth, K1 = criteria.subgrid(depth1, K, 3)
    sub_image = criteria.subgrid(image1, K, 3)[0]

    def photo(R, t):
        return float(criteria.photo_consistency(sub_image, image2, sub_depth, K1, R, t, True, K))

    error = photo(R12, t12)
    flow = criteria.flow(sub_depth, K1, R12, t12, K)
    warped = geometry.warp(image2, flow)
    visible = geometry.visibility_mask(sub_depth, K1, R12, t12, image2.shape[-2:], K, margin=0.5, flow=flow)[0]
    first, second = sub_image[0][:, visible], warped[0][:, visible]
    gain = (first * second).sum() / (second * second).sum().clamp_min(1e-12)
    median = float((first - gain * second).abs().mean(0).median()) if visible.any() else float("nan")
    turns = [geometry.angle_axis_to_matrix(torch.as_tensor(v * np.radians(TURN))).float()[None]
             for v in np.vstack([np.eye(3), -np.eye(3)])]
    around = min(photo(turn @ R12, (turn @ t12[..., None])[..., 0]) for turn in turns)
    grey1, grey2 = alignment.grey(image1)[0], alignment.grey(image2)
    reference = alignment.Reference(grey1, depth1[0], K[0])
    rotation = alignment.photometric_correction(reference, grey2, R12, t12, depth2)
    six = alignment.photometric_correction(reference, grey2, R12, t12, depth2, degrees_of_freedom=6)
    return {"photo error": error, "median photo error": median, "local minimum": error - around,
            "pose check, rotation (deg)": float(rotation["rotation_deg"]),
            "6-parameter check, rotation (deg)": float(six["rotation_deg"]),
            "6-parameter check, displacement (deg)": float(six["displacement_deg"])}


def study_pairs(sequence, candidates, rng) -> list[dict]:
    """Scores of every candidate under every injected error: ``{"i", "error", criterion: score}``."""
    views, rows = _Views(sequence), []
    K = torch.as_tensor(sequence.K, dtype=torch.float32)[None]
    for i, j in candidates:
        (image1, depth1), (image2, depth2) = views.get(i), views.get(j)
        R12, t12 = views.motion(i, j)
        for degrees in ERRORS:
            R, t = turned(R12, t12, degrees, rng)
            scores = pair_criteria(image1[None], depth1[None], image2[None], depth2[None], K, R, t)
            rows.append({"i": i, "error": degrees, **scores})
    return rows


#: How each criterion rejects: (name, score key, threshold or None to calibrate).
RULES = (("absolute photo error <= 0.045", "photo error", 0.045),
         ("absolute photo error <= 0.07", "photo error", 0.07),
         ("median photo error (robust)", "median photo error", None),
         ("stored pose a local minimum", "local minimum", 0.0),
         ("6-parameter check, rotation", "6-parameter check, rotation (deg)", None),
         ("6-parameter check, displacement", "6-parameter check, displacement (deg)", None),
         ("pose check (rotation)", "pose check, rotation (deg)", None))


def calibrated(rows, key) -> float:
    """Halfway between the correct pairs' 95th and the 2-degree pairs' 5th percentile, rounded
    to 0.1 for scores in degrees and to 0.005 for photo errors."""
    correct = [r[key] for r in rows if r["error"] == 0]
    wrong = [r[key] for r in rows if r["error"] == 2]
    step = 0.1 if "deg" in key else 0.005
    return step * round(0.5 * (np.nanpercentile(correct, 95) + np.nanpercentile(wrong, 5)) / step)


def rates(rows, key, threshold) -> str:
    cells = []
    for degrees in ERRORS:
        values = np.array([r[key] for r in rows if r["error"] == degrees])
        kept = np.mean(values <= threshold)  # NaN is never kept
        cells.append(f"{100 * (kept if degrees == 0 else 1 - kept):5.1f}")
    return " ".join(f"{c:>8}" for c in cells)


def print_table(title, rows, thresholds):
    correct = sum(r["error"] == 0 for r in rows)
    print(f"\n{title}: {correct} correct pairs, each also with 1, 2, 4 deg errors")
    print(f"{'criterion':<36} {'limit':>6} {'kept 0':>8} {'rej 1':>8} {'rej 2':>8} {'rej 4':>8}  (%)")
    for name, key, threshold in RULES:
        limit = thresholds.get(key, threshold)
        if limit is not None:
            print(f"{name:<36} {limit:>6.3g} {rates(rows, key, limit)}")


def engine_speed(sequence):
    """Candidates per second (wall, and per process-CPU second) of the engine on one core: the
    paper preset with the pose check, the same with the absolute criterion instead (baseline,
    same run), and every frame a reference with every surviving candidate measured (the
    image stage's cost per candidate)."""
    dense = {"stride": 1, "max_partners": 10 ** 9}
    runs = (("pose check (paper preset)", settings_for("paper")),
            ("absolute photo error 0.045", settings_for("paper", max_pose_correction=OFF,
                                                                     max_photo_error=0.045)),
            ("pose check, all candidates measured", settings_for("paper", **dense)),
            ("absolute error, all candidates measured", settings_for("paper", max_pose_correction=OFF,
                                                                     max_photo_error=0.045, **dense)))
    print(f"\nengine on the real frames, 640x480, one core (torch 1 thread)")
    print(f"{'run':<42} {'cand/s':>8} {'cand/CPU-s':>11} {'image stage':>12} {'kept':>5} {'CPU-s':>7}")
    for label, settings in runs:
        t0, c0 = time.perf_counter(), time.process_time()
        result = SequenceFilter(sequence, settings, np.random.SeedSequence(0)).run()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        c = result.counters
        print(f"{label:<42} {c['candidates'] / wall:>8.1f} {c['candidates'] / cpu:>11.1f} "
              f"{c['measured: images']:>12} {len(result.pairs):>5} {cpu:>7.1f}")


def pose_study(args):
    torch.set_num_threads(1)
    rng = np.random.default_rng(11)
    real = os.path.join(args.real, "rgbd_dataset_freiburg1_rpy")
    if os.path.isdir(real):
        sequence = tum.read_sequence(args.real, "rgbd_dataset_freiburg1_rpy")
        candidates = geometric_candidates(sequence, _Views(sequence))
        rows = study_pairs(sequence, candidates, rng)
        middle = len(sequence.frames) // 2
        halves = {"first half": [r for r in rows if r["i"] < middle],
                  "second half": [r for r in rows if r["i"] >= middle]}
        for name, part in halves.items():
            other = "second half" if name == "first half" else "first half"
            thresholds = {key: calibrated(part, key) for _, key, limit in RULES if limit is None}
            print_table(f"real TUM fr1/rpy, limits chosen on the {name}, rates on the {name}", part, thresholds)
            print_table(f"  same limits, rates on the {other}", halves[other], thresholds)
        default = {"pose check, rotation (deg)": POSE_CORRECTION_DEFAULT}
        for name, part in halves.items():
            print_table(f"real TUM fr1/rpy, {name}, the paper preset's limit", part, default)
        print_table("real TUM fr1/rpy, all pairs, the paper preset's limit", rows, default)
        engine_speed(sequence)
    else:
        print(f"{real}: absent, real-data tables skipped")
    size = (320, 240)
    synthetic_rows = []
    for seed in range(args.videos):
        K, images, depths, R_true, t_true = synthetic.video_with_faults(args.frames, size, seed=seed)
        images, depths, R, t = _degrade(images, depths, R_true, t_true, rng)
        with tempfile.TemporaryDirectory() as root:
            sun3d.write_sequence(root, "synthetic/video", images, depths, K, R, t)
            sequence = sun3d.read_sequence(root, "synthetic/video")
            candidates = geometric_candidates(sequence, _Views(sequence), stride=5)
            synthetic_rows += study_pairs(sequence, candidates, rng)
    thresholds = {key: calibrated(synthetic_rows, key) for _, key, limit in RULES if limit is None}
    print_table(f"synthetic video with sensor effects ({args.videos} x {args.frames} frames, {size[0]}x{size[1]}), "
                "limits chosen on it", synthetic_rows, thresholds)
    print_table("synthetic, the paper preset's limit", synthetic_rows,
                {"pose check, rotation (deg)": POSE_CORRECTION_DEFAULT})


# -- when the pose check can judge ------------------------------------------------------------------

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
    views = _Views(sequence)
    omega = judging.angular_velocity_deg(np.stack([f.R for f in sequence.frames]),
                                         np.array([f.timestamp for f in sequence.frames]))
    return judge_rows(sequence, views, geometric_candidates(sequence, views), omega, rng)


class _ArrayViews(_Views):
    """Frames held in memory (a synthetic video) with the :class:`_Views` interface."""

    def __init__(self, images, depths, R, t):
        super().__init__(None)
        self.images, self.depths, self.R, self.t = images, depths, R, t

    def get(self, i):
        return torch.from_numpy(self.images[i]).permute(2, 0, 1).float() / 255, torch.from_numpy(self.depths[i])

    def motion(self, i, j):
        R12, t12 = criteria.motion(*(torch.as_tensor(a)[None] for a in (self.R[i], self.t[i], self.R[j], self.t[j])))
        return R12.float(), t12.float()


def _synthetic_rows(seed, frames, rng, offset=0.01, min_valid_depth=None):
    """A fast-turning sensor video (rolling shutter, blur, depth noise) at 320 x 240; the recorded
    poses also ``offset`` seconds late (camera-to-motion-capture synchronisation; None: not)."""
    sensor = synthetic.SensorModel()
    K, images, depths, R, t, times = synthetic.sensor_video(frames, (320, 240), sensor, seed=seed)
    views = _ArrayViews(images, depths, R, t)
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
        videos = [_synthetic_rows(seed, args.frames, rng) for seed in range(args.videos)]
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


# -- measured generality of the defaults ------------------------------------------------------------

#: The defaults' limits that each data set chose (``--pose-study`` for the pose correction,
#: :func:`calibrate_judge` for the others); every other set only reports.
CHOSEN_ON = {"tum": "pose correction, angular speed, rotation uncertainty, point spread",
             "synthetic video 0": "shutter skew (measured only with --shutter-readout)"}
#: Decoded TUM depth written back as 16-bit PNG at TUM's own scale, so it reads back unchanged.
TUM_DEPTH_SCALE = 5000.0


def sequence_rows(sequence, rng) -> list[dict]:
    """:func:`judge_rows` of a recording's candidates that pass the geometric criteria of the
    defaults before the rotation limit (baseline, visibility, valid depth of view 1); frame
    times from the recording (none: NaN speeds, which no rule counts)."""
    views = _Views(sequence)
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
        rows[f"synthetic video {seed}"] = _synthetic_rows(seed, args.frames, np.random.default_rng(100 + seed),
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
    parser = OneLineErrorParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--photo-study", action="store_true", help="measure the photo-consistency distributions")
    parser.add_argument("--pose-study", action="store_true", help="measure the pose-check criteria on real and "
                                                                   "synthetic frames with injected pose errors")
    parser.add_argument("--real", default=os.path.join(os.path.dirname(__file__), "..", "..", "shared", "realdata", "tum"),
                        help="folder holding rgbd_dataset_freiburg1_rpy (default ../shared/realdata/tum)")
    parser.add_argument("--judge-study", action="store_true", help="measure when the pose check can judge a pair: "
                                                                    "limits chosen on --real, reported on --real-report "
                                                                    "and on synthetic fast-turning sensor videos")
    parser.add_argument("--real-report", default=os.path.join(os.path.dirname(__file__), "..", "..", "shared", "realdata",
                                                              "tum-fast"),
                        help="real frames the judge study reports on (default ../shared/realdata/tum-fast)")
    parser.add_argument("--generality", action="store_true",
                        help="keep rates of correct and 2-degree-wrong pairs with the defaults on every real and "
                             "synthetic set (docs/pose-check-generality.md)")
    parser.add_argument("--keyframes", default=os.path.join(os.path.dirname(__file__), "..", "..", "shared", "realdata",
                                                            "tum-keyframes"),
                        help="folder holding rgbd_dataset_freiburg3_cabinet (default ../shared/realdata/tum-keyframes)")
    parser.add_argument("--frames", type=count, default=60, help="frames per synthetic video (default 60)")
    parser.add_argument("--videos", type=count, default=3, help="videos in the photo study (default 3)")
    parser.add_argument("--baseline-candidates", type=count, default=40,
                        help="candidates the straightforward filter is timed on (default 40)")
    parser.add_argument("--data", default=None, help="reuse (or create) the benchmark videos here")
    args = parser.parse_args()
    for option in ("real", "real_report", "keyframes"):  # the default folders may be absent (their studies skip); named ones not
        folder = getattr(args, option)
        if folder != parser.get_default(option) and not os.path.isdir(folder):
            raise InputError(f"{folder}: no such folder (--{option.replace('_', '-')})")
    if args.generality:
        generality_study(args)
    elif args.judge_study:
        judge_study(args)
    elif args.pose_study:
        pose_study(args)
    elif args.photo_study:
        photo_study(args)
    else:
        speed(args)


if __name__ == "__main__":
    with exit_on_bad_input(os.path.basename(__file__)):
        main()
