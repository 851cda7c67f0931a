"""Pair-filter speed at 640 x 480.

A synthetic 640 x 480 video in SUN3D's layout (JPEG images, bit-rotated depth PNGs) is filtered
with the ``paper`` preset. Our figures: candidate pairs decided per second and frames per
second of the engine (each frame decoded once, cheapest criteria first, batched, partners
drawn in random order until enough survive), and the same with every pose-surviving candidate
measured in full (``--max-partners`` unlimited). Baseline, measured in the same run on the
same candidates: the straightforward filter that decodes both frames of every candidate and
computes every criterion on it. Then the whole command on two sequences with two workers
(wall clock, encoding included).

The measurements behind the filters' defaults are studies apart, in ``bench/studies/``:
``photo.py`` (the absolute photo-consistency threshold), ``pose.py`` (the photometric pose
check), ``judge.py`` (when the pose check can judge a pair) and ``generality.py`` (what the
defaults keep on every data set).

Run: ``.venv/bin/python bench/filter.py [--frames 60]``
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import torch

from demon_data.cli import OneLineErrorParser
from demon_data.commands.common import count
from demon_data.errors import exit_on_bad_input
from demon_data.pairs import alignment, criteria
from demon_data.pairs.engine import SequenceFilter
from demon_data.pairs.presets import settings_for
from demon_data.sources import sun3d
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


def main():
    parser = OneLineErrorParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=count, default=60, help="frames per synthetic video (default 60)")
    parser.add_argument("--baseline-candidates", type=count, default=40,
                        help="candidates the straightforward filter is timed on (default 40)")
    parser.add_argument("--data", default=None, help="reuse (or create) the benchmark videos here")
    speed(parser.parse_args())


if __name__ == "__main__":
    with exit_on_bad_input(os.path.basename(__file__)):
        main()
