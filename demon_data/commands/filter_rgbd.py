"""``demon-data filter-rgbd``: TUM RGB-D SLAM videos to clean training or test pairs."""

from __future__ import annotations

DESCRIPTION = """\
Sample image pairs from TUM RGB-D SLAM sequences ({root}/{sequence}/ with rgb.txt,
depth.txt, groundtruth.txt) and keep those that pass the filter (see filter-sun3d).
Images and depth are associated by nearest timestamp; poses are interpolated at the image
time between ground-truth samples less than --max-pose-gap apart, else taken from the nearest
sample within --max-pose-dt (frame-rate ground truth works either way); rotations a little
off orthonormal (rounded exports) are projected onto SO(3), the largest correction reported;
fr1/fr2 images and depth undistorted with their calibrations. --split test without
--split-file uses the authors' test sequences: fr2_flowerbouquet, fr2_metallic_sphere,
fr3_teddy, fr1_desk, fr2_360_hemisphere, fr2_rpy."""


def register(subparsers) -> None:
    from demon_data.commands.common import bounded
    from demon_data.pairs.video_job import add_filter_arguments
    from demon_data.sources import tum

    parser = subparsers.add_parser("filter-rgbd", help="TUM RGB-D videos -> filtered pair shards",
                                   description=DESCRIPTION)
    add_filter_arguments(parser)
    group = parser.add_argument_group("TUM RGB-D reader")
    group.add_argument("--max-depth-dt", type=bounded(float, 0), default=0.02, metavar="S",
                       help="largest image-to-depth timestamp gap in seconds (default 0.02)")
    group.add_argument("--max-pose-gap", type=bounded(float, 0), default=tum.MAX_POSE_GAP, metavar="S",
                       help="interpolate the pose at an image time between two ground-truth samples "
                            f"at most S seconds apart (default {tum.MAX_POSE_GAP})")
    group.add_argument("--max-pose-dt", type=bounded(float, 0), default=0.01, metavar="S",
                       help="otherwise take the nearest ground-truth sample if it lies within S "
                            "seconds of the image (default 0.01); else the frame has no pose")
    group.add_argument("--depth-scale", type=bounded(float, above=0), default=5000.0,
                       help="depth PNG units per metre (default 5000)")
    group.add_argument("--no-undistort", action="store_true", help="keep fr1/fr2 images distorted")
    parser.set_defaults(func=run)


def run(args) -> int:
    from demon_data.pairs.video_job import run_filter

    report = run_filter(args, "tum")
    return 1 if report.failed_units else 0
