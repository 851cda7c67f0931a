"""Scene records against today's pair shards on real recordings, in one run: bytes stored per
distinct usable pair, and the time to measure a scene of 32 views.

    .venv/bin/python bench/scenes.py [--root ../shared/realdata/tum ...] [--views 3]

Writes each recording (by default the three folders of ../shared/realdata that are present:
TUM fr1/rpy 200 frames, its fast turns, fr3/cabinet key frames) with ``filter-rgbd`` in this
process, paper preset, 256 x 192, one torch thread: as scenes (``--scene-views 32``, the
measured set) and as pairs (the default: the baseline); the first recording also as scenes
thinned to 3 degrees (its scene of 32 views is the one timed) and as ``--views V`` samples.
For each set, the bytes of its shards (the ``.tar`` files; the manifest aside) over its
**distinct usable pairs**: the distinct ordered pairs of frames (scene, first frame, second
frame) the set reads as (``iter_pair_samples``): a scene's admitted pairs (every ordered pair of
its views whose verdict is ``kept``: the pair filter's criteria, no partner limit, no window), a
pair set's kept pairs (key frame, partner: the pair filter's criteria with its partner limit and
window), an N-view sample's key view with each source view. The scene writer's call of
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

REALDATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "realdata"
ROOTS = tuple(REALDATA / name for name in ("tum", "tum-fast", "tum-keyframes"))
SCENE_VIEWS = 32
#: The denser thinning that gives the first recording a scene of 32 views (docs/scenes.md).
DENSER_ROTATION = 3


def check_root(root: Path) -> None:
    """An :class:`InputError` naming the folder unless it holds a TUM-layout recording."""
    if not any(root.glob("*/rgb.txt")):
        raise InputError(f"{root}: no recording in TUM's layout (a folder with rgb.txt) here; name one with --root")


def write(root: Path, out: Path, *extra: str) -> float:
    """CPU seconds of ``filter-rgbd`` writing ``root`` to ``out`` in this process."""
    from demon_data.cli import main

    start = time.process_time()
    if main(["filter-rgbd", "--root", str(root), "--out", str(out), "--workers", "0", "--quiet", *extra]) != 0:
        raise InputError(f"filter-rgbd {' '.join(extra)}: failed on {root}")
    return time.process_time() - start


def timed_measures(root: Path, out: Path, *extra: str) -> tuple[float, list[tuple[int, float]]]:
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
        return write(root, out, "--scene-views", str(SCENE_VIEWS), *extra), scenes
    finally:
        video_scenes.measure = measure


def stored(out: Path, empty_ok: bool = False) -> dict:
    """A set's shard bytes, its distinct usable (ordered) pairs, the bytes per pair, and how
    many of the pairs are distinct with their order ignored (a scene admits both orders of
    most of its pairs, the pair filter one)."""
    from demon_data.shards.reader import iter_pair_samples

    size = sum(path.stat().st_size for path in out.glob("*.tar"))
    pairs = {(pair.scene, *pair.frames) for pair in iter_pair_samples(str(out))}
    if not pairs and not empty_ok:
        raise InputError(f"{out}: no usable pair written")
    unordered = {(scene, *sorted(frames)) for scene, *frames in pairs}
    return {"bytes": size, "pairs": len(pairs), "per_pair": size / max(len(pairs), 1), "unordered": len(unordered)}


def recording(root: Path, base: Path) -> dict:
    """The scene set and the pair set of one recording, with the scene run's timed measures."""
    scene_seconds, measures = timed_measures(root, base / "scenes")  # first: it pays the warm-up
    pair_seconds = write(root, base / "pairs")
    sets = {"scenes": stored(base / "scenes", empty_ok=True), "pairs": stored(base / "pairs", empty_ok=True)}
    return {"sets": sets, "measures": measures, "scene_seconds": scene_seconds, "pair_seconds": pair_seconds}


def run(roots: tuple[Path, ...] | None = None, views: int = 3) -> dict:
    """Every number of the benchmark, measured in one run (``roots``: by default those of
    :data:`ROOTS` present; the first is also written thinned to 3 degrees and as
    ``views``-view samples)."""
    import torch

    roots = roots or tuple(root for root in ROOTS if root.is_dir()) or ROOTS[:1]
    for root in roots:
        check_root(root)
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as directory:
        base = Path(directory)
        recordings = {}
        for k, root in enumerate(roots):
            recordings[root.name] = recording(root, base / str(k))
        first = base / "0"
        _, denser = timed_measures(roots[0], first / "denser", "--scene-min-rotation", str(DENSER_ROTATION))
        write(roots[0], first / "views", "--views", str(views))
        extra = {"denser": stored(first / "denser"), "views": stored(first / "views")}
    return {"recordings": recordings, "first": roots[0].name, "extra": extra, "views": views,
            "largest": max(denser)}


def fewer(scenes: dict, pairs: dict) -> float:
    """How many times fewer bytes per usable pair the scenes store (inf: the pairs have none)."""
    return pairs["per_pair"] / scenes["per_pair"] if pairs["pairs"] else float("inf")


def measure(quick: bool = True) -> list[dict]:
    """The rows of bench/run.py (the recordings' sizes are fixed: ``quick`` changes nothing)."""
    result = run()
    rows = []
    for name, found in result["recordings"].items():
        scenes, pairs = found["sets"]["scenes"], found["sets"]["pairs"]
        if not pairs["pairs"] or not scenes["pairs"]:
            continue
        rows.append({"stage": f"scenes (`--scene-views {SCENE_VIEWS}`) of {name}, kB per distinct usable pair "
                              f"(vs pair shards, the default; {scenes['pairs']} vs {pairs['pairs']} pairs)",
                     "ours": scenes["per_pair"] / 1000, "baseline": pairs["per_pair"] / 1000,
                     "higher_is_better": False})
    first = result["recordings"][result["first"]]
    scenes, views = first["sets"]["scenes"], result["extra"]["views"]
    count, seconds = result["largest"]
    rows += [
        {"stage": f"scenes of {result['first']}, kB per distinct usable pair (vs `--views {result['views']}` samples, "
                  f"{views['pairs']} pairs)", "ours": scenes["per_pair"] / 1000, "baseline": views["per_pair"] / 1000,
         "higher_is_better": False},
        {"stage": f"CPU s to measure a scene of {count} views, {count * (count - 1)} ordered pairs, 1 torch thread "
                  f"(vs the pair filter's whole run on {result['first']})",
         "ours": seconds, "baseline": first["pair_seconds"], "higher_is_better": False},
    ]
    return rows


def report(result: dict) -> str:
    lines = [f"{'recording':<16}{'set':<34}{'shard bytes':>13}{'usable pairs':>14}{'bytes/pair':>12}"
             f"{'fewer bytes than pairs':>24}{'unordered':>11}"]
    first = result["recordings"][result["first"]]["sets"]
    named = [(name, label, found["sets"][key], found["sets"]["pairs"]) for name, found in result["recordings"].items()
             for key, label in (("scenes", f"scenes, --scene-views {SCENE_VIEWS}"), ("pairs", "pairs (the default)"))]
    named += [(result["first"], f"  --scene-min-rotation {DENSER_ROTATION}", result["extra"]["denser"], first["pairs"]),
              (result["first"], f"--views {result['views']}", result["extra"]["views"], first["pairs"])]
    for name, label, row, pairs in named:
        per_pair = f"{row['per_pair']:>12.0f}" if row["pairs"] else f"{'-':>12}"
        ratio = f"{fewer(row, pairs):>23.2f}x" if row["pairs"] else f"{'-':>24}"
        lines.append(f"{name:<16}{label:<34}{row['bytes']:>13}{row['pairs']:>14}{per_pair}{ratio}{row['unordered']:>11}")
    for name, found in result["recordings"].items():
        for count, seconds in found["measures"]:
            lines.append(f"{name}: measuring a scene of {count} views ({count * (count - 1)} ordered pairs): "
                         f"{seconds:.1f} CPU s")
        lines.append(f"{name}: the scene run {found['scene_seconds']:.1f} CPU s; the pair filter's run "
                     f"{found['pair_seconds']:.1f} CPU s ({found['scene_seconds'] / found['pair_seconds']:.1f}x)")
    count, seconds = result["largest"]
    lines.append(f"{result['first']}, --scene-min-rotation {DENSER_ROTATION}: measuring a scene of {count} views "
                 f"({count * (count - 1)} ordered pairs): {seconds:.1f} CPU s")
    return "\n".join(lines)


if __name__ == "__main__":
    parser = OneLineErrorParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", type=Path, action="append",
                        help="a folder holding a recording in TUM's layout, repeatable (default: those of "
                             "../shared/realdata: tum, tum-fast, tum-keyframes)")
    parser.add_argument("--views", type=bounded(int, 3), default=3,
                        help="views per sample of the N-view set (default 3; at 4 and more most key frames of "
                             "fr1/rpy have too few partners)")
    arguments = parser.parse_args()
    with exit_on_bad_input(Path(__file__).name):
        print(report(run(tuple(arguments.root or ()), arguments.views)))
