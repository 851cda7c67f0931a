"""The command line the studies share: the synthetic videos' length and number, and the real
recordings' folders. A default folder (``../shared/realdata/<name>`` beside the repository) may
be absent, and the study then skips what it measures on it; a folder named on the command line
must exist."""

from __future__ import annotations

import os

from demon_data.cli import OneLineErrorParser
from demon_data.commands.common import count
from demon_data.errors import InputError

REALDATA = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "shared",
                                         "realdata"))
#: Each real recording's option: its default folder under :data:`REALDATA` and its help text.
RECORDINGS = {
    "real": ("tum", "folder holding rgbd_dataset_freiburg1_rpy (default ../shared/realdata/tum)"),
    "real_report": ("tum-fast", "folder holding the fast-turning rgbd_dataset_freiburg1_rpy frames reported on "
                                "(default ../shared/realdata/tum-fast)"),
    "keyframes": ("tum-keyframes", "folder holding rgbd_dataset_freiburg3_cabinet "
                                   "(default ../shared/realdata/tum-keyframes)"),
}


def study_parser(doc: str, recordings=(), data: str | None = None) -> OneLineErrorParser:
    """The parser of a study described by ``doc`` (its first paragraph): ``--frames``,
    ``--videos``, the ``recordings`` options named (keys of :data:`RECORDINGS`) and, with
    ``data`` (its help text), ``--data``."""
    parser = OneLineErrorParser(description=doc.split("\n\n")[0])
    for option in recordings:
        folder, text = RECORDINGS[option]
        parser.add_argument(f"--{option.replace('_', '-')}", default=os.path.join(REALDATA, folder), help=text)
    parser.add_argument("--frames", type=count, default=60, help="frames per synthetic video (default 60)")
    parser.add_argument("--videos", type=count, default=3, help="synthetic videos (default 3)")
    if data is not None:
        parser.add_argument("--data", default=None, help=data)
    return parser


def parse(parser: OneLineErrorParser, argv=None):
    """The parsed options; a recording folder named on the command line must exist."""
    args = parser.parse_args(argv)
    for option in RECORDINGS:
        folder = getattr(args, option, None)
        if folder is not None and folder != parser.get_default(option) and not os.path.isdir(folder):
            raise InputError(f"{folder}: no such folder (--{option.replace('_', '-')})")
    return args
