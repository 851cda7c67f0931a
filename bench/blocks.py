"""What a render-blendswap block costs beyond its renders on a real scene: a run of one-pair
blocks with the process's memory of a scene's exposure and free space, against the same run
with both memories off (each block probing the exposure and measuring the free space anew,
as before they existed), in the same process, interleaved rounds. Each run starts with the
memories empty. The samples are checked equal: every member byte for byte but the images,
which may differ by one level in a few pixels (Cycles renders the real bedroom's view so
now and then, memories or not: docs/performance.md). The scene (default the real bedroom,
../shared/realscenes/engineer_sleep/bedroom.blend) is annotated first with ``annotate``'s
proposal. One row: CPU seconds per block, the median of the rounds.

Run: ``.venv/bin/python bench/blocks.py [--scene FILE.blend] [--blocks N] [--rounds N]``
"""

from __future__ import annotations

import contextlib
import io
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
# bench/ after the repository: its run.py, while ``render`` stays the package.
sys.path.append(str(Path(__file__).resolve().parent))

from demon_data.errors import InputError  # noqa: E402

SCENE = Path(__file__).resolve().parents[1] / ".." / "shared" / "realscenes" / "engineer_sleep" / "bedroom.blend"


def _memories():
    from demon_data.blendswap import sampling
    from demon_data.jobs import blendswap

    return blendswap._EXPOSURES, sampling._RECENT


@contextlib.contextmanager
def _forgetting():
    with contextlib.ExitStack() as stack:
        for memory in _memories():
            stack.enter_context(memory.off())
        yield


def _run(scene: Path, annotations: Path, out: Path, blocks: int) -> tuple[float, dict]:
    """CPU seconds of one in-process run of ``blocks`` one-pair blocks, and its samples' members."""
    from demon_data.cli import main
    from demon_data.shards.reader import raw_dataset

    for memory in _memories():
        memory.clear()
    start = time.process_time()
    with contextlib.redirect_stdout(io.StringIO()):
        status = main(["render-blendswap", "--scenes", str(scene.parent), "--annotations", str(annotations), "--out",
                       str(out), "--n", str(blocks), "--pairs-per-unit", "1", "--size", "64x48", "--samples", "1",
                       "--workers", "0", "--quiet"])
    if status != 0:
        raise InputError(f"{scene}: render-blendswap exited with {status}")
    seconds = time.process_time() - start
    return seconds, {record["__key__"]: {member: value for member, value in record.items()
                                          if not member.startswith("__")} for record in raw_dataset(str(out))}


def _differences(before: dict, after: dict) -> list[str]:
    """The members that differ (``KEY.MEMBER``), images only where a pixel differs by more than one level."""
    import numpy as np
    from PIL import Image

    if before.keys() != after.keys():
        return sorted(before.keys() ^ after.keys())
    found = []
    for key, record in before.items():
        for member, value in record.items():
            other = after[key].get(member)
            if value == other:
                continue
            if member.endswith(".png") and other is not None:
                a, b = (np.asarray(Image.open(io.BytesIO(v)), np.int16) for v in (value, other))
                if a.shape == b.shape and np.abs(a - b).max() <= 1:
                    continue
            found.append(f"{key}.{member}")
    return found


def measure(quick: bool = True, rounds: int | None = None, blocks: int | None = None,
            scene: Path = SCENE) -> list[dict]:
    """The row (stage, ours, baseline) for bench/run.py, CPU seconds per block: lower is better."""
    from demon_data.cli import main

    if not scene.is_file():
        raise InputError(f"{scene}: no such .blend file; name one with --scene")
    rounds, blocks = rounds or (1 if quick else 3), blocks or (4 if quick else 8)
    ours, anew = [], []
    with tempfile.TemporaryDirectory(prefix="bench-blocks-") as work:
        annotations = Path(work) / "annotations"
        with contextlib.redirect_stdout(io.StringIO()):
            status = main(["annotate", str(scene), "--out", str(annotations / f"{scene.stem}.json"),
                           "--preview-pairs", "1", "--samples", "1"])
        if status != 0:
            raise InputError(f"{scene}: annotate exited with {status}")
        for round_ in range(rounds):
            with _forgetting():
                seconds, before = _run(scene, annotations, Path(work) / f"anew-{round_}", blocks)
            anew.append(seconds / blocks)
            seconds, after = _run(scene, annotations, Path(work) / f"ours-{round_}", blocks)
            ours.append(seconds / blocks)
            differing = _differences(before, after)
            if differing:
                raise AssertionError(f"round {round_ + 1}: {', '.join(differing[:3])} differ from those of blocks "
                                     "that measure everything anew")
    return [{"stage": f"render-blendswap {scene.stem}, {blocks} one-pair blocks at 64x48, CPU seconds per block "
                      "(vs each block probing the exposure and measuring the free space anew, same run; samples "
                      "equal)",
             "ours": statistics.median(ours), "baseline": statistics.median(anew), "higher_is_better": False}]


if __name__ == "__main__":
    from run import run_as_script

    from demon_data.commands.common import count

    def options(parser):
        parser.add_argument("--scene", type=Path, default=SCENE, help="a .blend scene (default %(default)s)")
        parser.add_argument("--blocks", type=count, default=8, help="one-pair blocks a run renders (default 8)")
        parser.add_argument("--rounds", type=count, default=3, help="interleaved rounds, the median kept (default 3)")

    run_as_script(__file__, __doc__, measure, options)
