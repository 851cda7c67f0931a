"""Scene records against today's pair shards on a real recording, in one run: bytes stored per
distinct usable pair, and the time to measure a scene of 32 views.

    .venv/bin/python bench/scenes.py [--root ../shared/realdata/tum] [--views 3]

Writes the recording (TUM fr1/rpy, 200 frames) four ways with ``filter-rgbd`` in this
process, paper preset, 256 x 192, one torch thread: scenes (``--scene-views 32``, the
measured set), scenes thinned more (``--scene-min-rotation 10``), pairs (the default: the
baseline) and ``--views V`` samples. For each set, the
bytes of its shards (the ``.tar`` files; the manifest aside) over its **distinct usable
pairs**: the distinct ordered pairs of frames (scene, first frame, second frame) the set reads
as (``iter_pair_samples``): a scene's admitted pairs (every ordered pair of its views whose
verdict is ``kept``: the pair filter's criteria, no partner limit, no window), a pair set's
kept pairs (key frame, partner: the pair filter's criteria with its partner limit and window),
an N-view sample's key view with each source view. The scene writer's call of
``scene_measures.measure`` is timed per scene (CPU seconds of the process): the time to
measure a scene, against the pair filter's whole run on the same frames.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from demon_data.cli import OneLineErrorParser  # noqa: E402
from demon_data.commands.common import bounded  # noqa: E402
from demon_data.errors import InputError, exit_on_bad_input  # noqa: E402

ROOT = Path(__file__).resolve().parents[1] / ".." / "shared" / "realdata" / "tum"
SEQUENCE = "rgbd_dataset_freiburg1_rpy"
SCENE_VIEWS = 32
#: The wider thinning measured beside the default 5 degrees (docs/scenes.md).
WIDER_ROTATION = 10


def check_root(root: Path) -> None:
    """An :class:`InputError` naming the folder unless it holds the TUM recording."""
    if not (root / SEQUENCE).is_dir():
        raise InputError(f"{root}: no {SEQUENCE} here: the real TUM recording (../shared/realdata/tum) is needed; "
                         "name its folder with --root")


def write(root: Path, out: Path, *extra: str) -> float:
    """CPU seconds of ``filter-rgbd`` writing ``root`` to ``out`` in this process."""
    from demon_data.cli import main

    start = time.process_time()
    if main(["filter-rgbd", "--root", str(root), "--out", str(out), "--workers", "0", "--quiet", *extra]) != 0:
        raise InputError(f"filter-rgbd {' '.join(extra)}: failed on {root}")
    return time.process_time() - start


def timed_measures(root: Path, out: Path) -> tuple[float, list[tuple[int, float]]]:
    """The scene run's CPU seconds and, per scene, its view count and the CPU seconds its
    measuring took (the writer's :func:`scene_measures.measure` timed)."""
    from demon_data.jobs import video_scenes

    measure, scenes = video_scenes.measure, []

    def timed(engine, frames, views):
        start = time.process_time()
        result = measure(engine, frames, views)
        scenes.append((len(views), time.process_time() - start))
        return result

    video_scenes.measure = timed
    try:
        return write(root, out, "--scene-views", str(SCENE_VIEWS)), scenes
    finally:
        video_scenes.measure = measure


def stored(out: Path) -> dict:
    """A set's shard bytes, its distinct usable (ordered) pairs, the bytes per pair, and how
    many of the pairs are distinct with their order ignored (a scene admits both orders of
    most of its pairs, the pair filter one)."""
    from demon_data.shards.reader import iter_pair_samples

    size = sum(path.stat().st_size for path in out.glob("*.tar"))
    pairs = {(pair.scene, *pair.frames) for pair in iter_pair_samples(str(out))}
    if not pairs:
        raise InputError(f"{out}: no usable pair written")
    unordered = {(scene, *sorted(frames)) for scene, *frames in pairs}
    return {"bytes": size, "pairs": len(pairs), "per_pair": size / len(pairs), "unordered": len(unordered)}


def run(root: Path = ROOT, views: int = 3) -> dict:
    """Every number of the benchmark, measured in one run."""
    import torch

    check_root(root)
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as directory:
        base = Path(directory)
        scene_seconds, measures = timed_measures(root, base / "scenes")  # first: it pays the warm-up
        pair_seconds = write(root, base / "pairs")
        write(root, base / "wider", "--scene-views", str(SCENE_VIEWS), "--scene-min-rotation", str(WIDER_ROTATION))
        write(root, base / "views", "--views", str(views))
        sets = {name: stored(base / name) for name in ("scenes", "wider", "pairs", "views")}
    largest = max(measures)
    return {"sets": sets, "views": views, "measures": measures, "largest": largest, "scene_seconds": scene_seconds,
            "pair_seconds": pair_seconds}


def measure(quick: bool = True) -> list[dict]:
    """The rows of bench/run.py (the recording's size is fixed: ``quick`` changes nothing)."""
    result = run()
    sets, (views, seconds) = result["sets"], result["largest"]
    stage = f"scenes (`--scene-views {SCENE_VIEWS}`) of TUM fr1/rpy, kB per distinct usable pair"
    wider = f"scenes (`--scene-views {SCENE_VIEWS} --scene-min-rotation {WIDER_ROTATION}`), kB per distinct usable pair"
    return [
        {"stage": f"{stage} (vs pair shards, the default; {sets['scenes']['pairs']} vs {sets['pairs']['pairs']} pairs)",
         "ours": sets["scenes"]["per_pair"] / 1000, "baseline": sets["pairs"]["per_pair"] / 1000,
         "higher_is_better": False},
        {"stage": f"{wider} (vs the same pair shards; {sets['wider']['pairs']} pairs)",
         "ours": sets["wider"]["per_pair"] / 1000, "baseline": sets["pairs"]["per_pair"] / 1000,
         "higher_is_better": False},
        {"stage": f"{stage} (vs `--views {result['views']}` samples, {sets['views']['pairs']} pairs)",
         "ours": sets["scenes"]["per_pair"] / 1000, "baseline": sets["views"]["per_pair"] / 1000,
         "higher_is_better": False},
        {"stage": f"CPU s to measure a scene of {views} views, {views * (views - 1)} ordered pairs, 1 torch thread "
                  "(vs the pair filter's whole run on the 200 frames)",
         "ours": seconds, "baseline": result["pair_seconds"], "higher_is_better": False},
    ]


def report(result: dict) -> str:
    sets = result["sets"]
    names = {"scenes": f"scenes, --scene-views {SCENE_VIEWS}", "wider": f"  --scene-min-rotation {WIDER_ROTATION}",
             "pairs": "pairs (the default)", "views": f"--views {result['views']}"}
    lines = [f"{'set':<28}{'shard bytes':>13}{'usable pairs':>14}{'bytes/pair':>12}{'fewer bytes than pairs':>24}"
             f"{'unordered':>11}"]
    for name, row in sets.items():
        lines.append(f"{names[name]:<28}{row['bytes']:>13}{row['pairs']:>14}{row['per_pair']:>12.0f}"
                     f"{sets['pairs']['per_pair'] / row['per_pair']:>23.2f}x{row['unordered']:>11}")
    for count, seconds in result["measures"]:
        lines.append(f"measuring a scene of {count} views ({count * (count - 1)} ordered pairs): {seconds:.1f} CPU s")
    lines.append(f"the scene run: {result['scene_seconds']:.1f} CPU s; the pair filter's run: "
                 f"{result['pair_seconds']:.1f} CPU s ({result['scene_seconds'] / result['pair_seconds']:.1f}x)")
    return "\n".join(lines)


if __name__ == "__main__":
    parser = OneLineErrorParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", type=Path, default=ROOT, help="the folder holding TUM fr1/rpy (default %(default)s)")
    parser.add_argument("--views", type=bounded(int, 3), default=3,
                        help="views per sample of the N-view set (default 3; at 4 and more most key frames of "
                             "fr1/rpy have too few partners)")
    arguments = parser.parse_args()
    with exit_on_bad_input(Path(__file__).name):
        print(report(run(arguments.root, arguments.views)))
