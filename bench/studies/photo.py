"""The measurements behind the absolute photo-consistency threshold
(``registry.PHOTO_ERROR_DEFAULT``, ``--max-photo-error``).

The photo-consistency error of candidate pairs (baseline >= 5 cm, visibility >= 50 %) on a
video with real-sensor effects (:mod:`sensor_effects`), for the recorded poses ("clean") and
for view 2's pose rotated by 1, 2, 3 and 5 degrees about a random axis. It prints percentiles
per group, with and without gain correction, and the threshold halfway between the clean 98th
and the 3-degree 2nd percentiles.

Run: ``.venv/bin/python bench/studies/photo.py [--frames 60 --videos 3]``
"""

from __future__ import annotations

import os
import sys

import numpy as np
import torch

from demon_data import geometry
from demon_data.errors import exit_on_bad_input
from demon_data.pairs import criteria
from demon_data.synth import video as synthetic

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # its sibling modules, also when loaded by path
from options import parse, study_parser  # noqa: E402
from sensor_effects import degrade  # noqa: E402


def photo_study(args):
    torch.set_num_threads(1)
    size = (320, 240)
    rng = np.random.default_rng(7)
    groups = {"clean": [], "1 deg": [], "2 deg": [], "3 deg": [], "5 deg": []}
    gain = {name: [] for name in groups}
    for seed in range(args.videos):
        K, images, depths, R_true, t_true = synthetic.video_with_faults(args.frames, size, seed=seed)
        images, depths, R, t = degrade(images, depths, R_true, t_true, rng)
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


def main():
    photo_study(parse(study_parser(__doc__)))


if __name__ == "__main__":
    with exit_on_bad_input(os.path.basename(__file__)):
        main()
