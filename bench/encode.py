"""How long a video filter's samples take to encode, against encoding every member anew, in the
same run, on the same samples; the bytes are checked equal first.

A pair filter keeps several partners per reference frame (the paper preset: 3), and each pair
stores the reference's image and depth again. ``codecs`` keeps the bytes of the last arrays it
encoded, so a reference is encoded once for all its partners; the baseline empties that memory
(every member encoded, as before it existed). The samples: ``filter-rgbd`` of a real recording
(default ../shared/realdata/tum-keyframes, fr3/cabinet) at 128 x 96, paper preset, written in
this process, decoded, then encoded in their order. One row, CPU seconds, the median of
interleaved rounds.

Run: ``.venv/bin/python bench/encode.py [--root DIR] [--rounds N]``
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
# bench/ after the repository: its scenes.py and run.py, while ``render`` stays the package.
sys.path.append(str(Path(__file__).resolve().parent))

from demon_data.errors import InputError  # noqa: E402
from scenes import check_root, write  # noqa: E402

ROOT = Path(__file__).resolve().parents[1] / ".." / "shared" / "realdata" / "tum-keyframes"


def _samples(root: Path) -> list:
    from demon_data.shards.reader import iter_samples

    check_root(root)
    with tempfile.TemporaryDirectory(prefix="bench-encode-") as work:
        out = Path(work) / "pairs"
        write(root, out, "--size", "128x96")
        samples = list(iter_samples(str(out)))
    if not samples:
        raise InputError(f"{root}: the filter kept no pair")
    return samples


def _encoded(samples) -> tuple[float, list]:
    start = time.process_time()
    records = [sample.encode() for sample in samples]
    return time.process_time() - start, records


def measure(quick: bool = True, rounds: int | None = None, root: Path = ROOT) -> list[dict]:
    """The row (stage, ours, baseline) for bench/run.py, CPU seconds: lower is better."""
    from demon_data import codecs

    rounds = rounds or (3 if quick else 7)
    samples = _samples(root)
    ours, anew = [], []
    for _ in range(rounds):
        with codecs._RECENT.off():
            seconds, before = _encoded(samples)
        anew.append(seconds)
        seconds, after = _encoded(samples)
        ours.append(seconds)
        if before != after:
            raise AssertionError("the encoded bytes differ from encoding every member anew")
    return [{"stage": f"encoding {len(samples)} pairs of filter-rgbd on {root.name} 128x96, paper preset, CPU seconds "
                      "(vs every member encoded anew, same run; bytes equal)",
             "ours": statistics.median(ours), "baseline": statistics.median(anew), "higher_is_better": False}]


if __name__ == "__main__":
    from run import run_as_script

    from demon_data.commands.common import count

    def options(parser):
        parser.add_argument("--root", type=Path, default=ROOT, help="a recording in TUM's layout (default %(default)s)")
        parser.add_argument("--rounds", type=count, default=7, help="interleaved rounds, the median kept (default 7)")

    run_as_script(__file__, __doc__, measure, options)
