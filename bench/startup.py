"""How long a ``demon-data`` process takes to start: the CPU seconds of a fresh process, against
the same process made to import first what a command imported at start-up before the libraries
moved to where they are used (trimesh, scipy, h5py and the executors: the old import set), in
the same run, on the same code.

Two rows, each the median of interleaved rounds: ``demon-data synth --help`` (building the
parser, every command's options) and a 2-pair synth run in the process (``--workers 0``: the
parser, the job, torch and the work itself, which both sides share). Every process still
imports torch (the geometry and the shard writer's webdataset need it): about 1 s of a quiet
core, most of what is left.

:func:`libraries_at_start` names the libraries of :data:`DEFERRED` that a command's process
imports; ``tests/test_startup.py`` holds the synth run to none of them.

Run: ``.venv/bin/python bench/startup.py [--rounds N]``
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Imported only where used, so that a command that never needs them does not load them.
DEFERRED = ("trimesh", "scipy", "h5py")
#: What the parser and the synth job imported at start-up before (importing it first restores that).
OLD_IMPORT_SET = ("trimesh", "scipy.ndimage", "scipy.optimize", "h5py", "demon_data.executors")

# argv: the libraries to look for (comma-separated), modules to import first, "--", the command.
# Prints which of those libraries the process holds at the end (also after --help, which exits).
_LAUNCH = r"""
import importlib, json, sys
split = sys.argv.index("--")
for name in sys.argv[2:split]:
    importlib.import_module(name)
from demon_data.cli import main
try:
    sys.exit(main(sys.argv[split + 1:]))
finally:
    print("LIBRARIES " + json.dumps([name for name in sys.argv[1].split(",") if name in sys.modules]))
"""


def _start(argv: list[str], preload: tuple[str, ...]) -> tuple[float, list[str]]:
    """CPU seconds (user + system) of one process running ``argv``, and the deferred libraries it imported."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    result = subprocess.run([sys.executable, "-c", _LAUNCH, ",".join(DEFERRED), *preload, "--", *argv],
                            capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    line = [text for text in result.stdout.splitlines() if text.startswith("LIBRARIES ")]
    if result.returncode or not line:
        raise RuntimeError(f"demon-data {' '.join(argv)} failed: {(result.stderr.strip().splitlines() or ['?'])[-1]}")
    seconds = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return seconds, json.loads(line[0].removeprefix("LIBRARIES "))


def libraries_at_start(argv: list[str]) -> list[str]:
    """The libraries of :data:`DEFERRED` that a fresh ``demon-data argv`` process imports."""
    return _start(argv, ())[1]


def _synth_run(out: Path) -> list[str]:
    return ["synth", "--n", "2", "--size", "64x48", "--out", str(out), "--workers", "0", "--quiet"]


def measure(quick: bool = True, rounds: int | None = None) -> list[dict]:
    """Rows (stage, ours, baseline) for bench/run.py, CPU seconds: lower is better."""
    rounds = rounds or (5 if quick else 9)
    rows = []
    with tempfile.TemporaryDirectory() as work:
        for label, argv in (("demon-data synth --help", lambda k: ["synth", "--help"]),
                            ("demon-data synth, 2 pairs at 64x48 in the process", lambda k: _synth_run(Path(work) / str(k)))):
            ours, old = [], []
            for k in range(rounds):
                old.append(_start(argv(2 * k), OLD_IMPORT_SET)[0])
                ours.append(_start(argv(2 * k + 1), ())[0])
            rows.append({"stage": f"{label}, CPU seconds of the process (vs the old import set first, same run)",
                         "ours": statistics.median(ours), "baseline": statistics.median(old), "higher_is_better": False})
    return rows


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from run import print_table

    from demon_data.cli import OneLineErrorParser
    from demon_data.commands.common import count

    parser = OneLineErrorParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=count, default=9, help="interleaved rounds per row, the median kept (default 9)")
    print_table(measure(quick=False, rounds=parser.parse_args().rounds))
