"""``demon-data filter-sun3d``: SUN3D videos to clean training or test pairs."""

from __future__ import annotations

DESCRIPTION = """\
Sample image pairs from SUN3D sequences ({root}/{location}/{sequence}/ with image/,
depthTSDF/ or depth/, extrinsics/, intrinsics.txt) and keep those that pass the filter:
by default the paper's (baseline >= 5 cm, >= 50 % of view 1 visible in view 2, low
photo-consistency error), or the authors' released script with --preset released-code.
Pairs are written at DeMoN's intrinsics (--size) in metres, with the scores that admitted
them in meta.json; the table at the end counts every rejection by criterion."""


def register(subparsers) -> None:
    from demon_data.commands.common import bounded
    from demon_data.pairs.video_job import add_filter_arguments

    parser = subparsers.add_parser("filter-sun3d", help="SUN3D videos -> filtered pair shards",
                                   description=DESCRIPTION)
    add_filter_arguments(parser)
    group = parser.add_argument_group("SUN3D reader")
    group.add_argument("--depth-dir", default=None,
                       help="depth folder name (default: depthTSDF, else depth)")
    group.add_argument("--max-depth-dt", type=bounded(float, 0), default=0.05, metavar="S",
                       help="largest image-to-depth timestamp gap in seconds (default 0.05)")
    parser.set_defaults(func=run)


def run(args) -> int:
    from demon_data.pairs.video_job import run_filter

    report = run_filter(args, "sun3d")
    return 1 if report.failed_units else 0
