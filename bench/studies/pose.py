"""The measurements behind the ``paper`` preset's photometric pose check
(``registry.POSE_CORRECTION_DEFAULT``).

Candidates (window 30, every frame a reference) that pass the geometric criteria (baseline
>= 5 cm, visibility >= 50 %) on the real TUM frames (``--real``, default
``../shared/realdata/tum``; skipped when absent) and on synthetic video with real-sensor
effects (:mod:`sensor_effects`, 320 x 240), with the stored pose ("correct") and with view 2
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

Measured (``--videos 2 --frames 40``, shared machine), % of correct pairs kept /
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

Run: ``.venv/bin/python bench/studies/pose.py [--frames 60 --videos 3]``
"""

from __future__ import annotations

import os
import sys
import tempfile
import time

import numpy as np
import torch

from demon_data import geometry
from demon_data.errors import exit_on_bad_input
from demon_data.pairs import alignment, criteria
from demon_data.pairs.engine import SequenceFilter
from demon_data.pairs.presets import OFF, settings_for
from demon_data.pairs.registry import POSE_CORRECTION_DEFAULT
from demon_data.sources import sun3d, tum
from demon_data.synth import video as synthetic

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # its sibling modules, also when loaded by path
from candidates import Views, geometric_candidates, turned  # noqa: E402
from options import parse, study_parser  # noqa: E402
from sensor_effects import degrade  # noqa: E402


ERRORS = (0, 1, 2, 4)  # injected rotation errors, degrees (0: the stored pose)
TURN = 0.5  # degrees of the local-minimum test's turns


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
    views, rows = Views(sequence), []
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
    print("\nengine on the real frames, 640x480, one core (torch 1 thread)")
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
        candidates = geometric_candidates(sequence, Views(sequence))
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
        images, depths, R, t = degrade(images, depths, R_true, t_true, rng)
        with tempfile.TemporaryDirectory() as root:
            sun3d.write_sequence(root, "synthetic/video", images, depths, K, R, t)
            sequence = sun3d.read_sequence(root, "synthetic/video")
            candidates = geometric_candidates(sequence, Views(sequence), stride=5)
            synthetic_rows += study_pairs(sequence, candidates, rng)
    thresholds = {key: calibrated(synthetic_rows, key) for _, key, limit in RULES if limit is None}
    print_table(f"synthetic video with sensor effects ({args.videos} x {args.frames} frames, {size[0]}x{size[1]}), "
                "limits chosen on it", synthetic_rows, thresholds)
    print_table("synthetic, the paper preset's limit", synthetic_rows,
                {"pose check, rotation (deg)": POSE_CORRECTION_DEFAULT})


def main():
    pose_study(parse(study_parser(__doc__, recordings=("real",))))


if __name__ == "__main__":
    with exit_on_bad_input(os.path.basename(__file__)):
        main()
