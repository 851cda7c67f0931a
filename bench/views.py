"""The cost of N-view sampling against pairs, per view, in one run.

    .venv/bin/python bench/views.py [--writer synth|scenes11] [--n 8] [--views 4] [--size 256x192]

`synth`: runs `demon-data synth` in this process (no pool), after an untimed warm-up, for N
pairs (the baseline) and N samples of --views V, twice, each mode going first once, and
prints the CPU time (process time: steady on a loaded machine) per view rendered, camera
sampling (proposals, previews, rejections) included, and its ratio to the pair mode.
`scenes11`: the same for render-scenes11's camera sampling of one scene of N samples (ray
casts and checks, no Blender); `scenes11-cycles`: the whole work unit, sampling and
rendering the views with Cycles (the default settings) from one scene build, in this
process. The target: at most 1.2x per view.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from demon_data.cli import OneLineErrorParser  # noqa: E402
from demon_data.commands.common import bounded, count  # noqa: E402
from demon_data.errors import exit_on_bad_input  # noqa: E402
from demon_data.setting_fields import parse_size  # noqa: E402


def _cpu_seconds(function) -> float:
    start = time.process_time()
    function()
    return time.process_time() - start


def _synth(directory: str, n: int, size: str, seed: int, extra: list[str]):
    from demon_data.cli import main

    argv = ["synth", "--n", str(n), "--seed", str(seed), "--size", size, "--workers", "0", "--quiet", *extra]
    return lambda: main(argv + ["--out", f"{directory}/{seed}-{len(extra)}"])


def _scenes11(directory: str, n: int, size: str, seed: int, extra: list[str], render: bool = False):
    from demon_data.cli import build_parser
    from demon_data.commands.render_scenes11 import job_params
    from demon_data.jobs.scenes11 import sample_unit, scenes11_unit

    args = build_parser().parse_args(["render-scenes11", "--n", str(n), "--pairs-per-scene", str(n), "--seed",
                                      str(seed), "--size", size, "--out", directory, *extra])
    return lambda: (scenes11_unit if render else sample_unit)(job_params(args), 0)


def _scenes11_cycles(directory: str, n: int, size: str, seed: int, extra: list[str]):
    return _scenes11(directory, n, size, seed, extra, render=True)


def measure(writer: str = "synth", n: int = 8, views: int = 4, size: str = "256x192", rounds: int = 2) -> dict:
    """CPU seconds per view for pairs and for ``views``-view samples (the sum over rounds)."""
    run = {"synth": _synth, "scenes11": _scenes11, "scenes11-cycles": _scenes11_cycles}[writer]
    seconds = {"pair": 0.0, "views": 0.0}
    with tempfile.TemporaryDirectory() as directory:
        _cpu_seconds(run(directory, 1, "32x24", 99, []))  # warm-up: imports, first allocations
        for round_ in range(rounds):
            modes = [("pair", []), ("views", ["--views", str(views)])]
            for mode, extra in modes if round_ % 2 == 0 else modes[::-1]:  # each mode goes first once
                seconds[mode] += _cpu_seconds(run(directory, n, size, round_, extra))
    return {"pair": seconds["pair"] / (2 * n * rounds), "views": seconds["views"] / (views * n * rounds)}


if __name__ == "__main__":
    parser = OneLineErrorParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--writer", choices=("synth", "scenes11", "scenes11-cycles"), default="synth")
    parser.add_argument("--n", type=count, default=8, help="samples per mode and round (default 8)")
    parser.add_argument("--views", type=bounded(int, 2), default=4, help="views per sample of the N-view mode (default 4)")
    parser.add_argument("--size", type=parse_size, default=(256, 192), help="WxH (4:3; default 256x192)")
    arguments = parser.parse_args()
    with exit_on_bad_input(Path(__file__).name):
        result = measure(arguments.writer, arguments.n, arguments.views, "x".join(map(str, arguments.size)))
    print(f"{arguments.writer + ' mode':<28}{'CPU s / view':>14}{'ratio':>8}")
    print(f"{'pairs (--views 2)':<28}{result['pair']:>14.3f}{1.0:>8.2f}")
    print(f"{f'--views {arguments.views}':<28}{result['views']:>14.3f}{result['views'] / result['pair']:>8.2f}")
