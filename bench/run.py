"""The benchmark suite: every stage's benchmark at a size that fits a few minutes, one table.

    .venv/bin/python bench/run.py [--only read,train] [--full] [--markdown] [--page [docs/performance.md]]

Each bench/<area>.py has ``measure(quick: bool) -> list[dict]`` returning rows
``{"stage", "ours", "baseline"}`` (and ``"higher_is_better": False`` where lower wins), the
baseline measured in the same call. Each module runs in its own process (Blender and torch
keep global state), and a module that fails or is missing gives a row saying why instead of
stopping the table. The ratio is ours / baseline, inverted where lower is better, so a ratio
above 1 always means ours is better. ``--page`` regenerates the table of the performance
page (docs/performance.md, or the page named) from the run: the rows of the benchmarks run
replace theirs (each row names its script), so one stage can be remeasured without rerunning
them all.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

from demon_data.cli import OneLineErrorParser
from demon_data.errors import InputError, exit_on_bad_input

HERE = Path(__file__).resolve().parent
#: In table order: data generation, filtering, importing, reading, training.
MODULES = ("render", "cycles_levers", "blendswap", "blocks", "free_space", "synth", "workers", "startup",
           "ray_executor", "filter", "encode", "scenes", "import_h5", "read", "train", "view_sampler")
MODULE_SECONDS = 900


def _measure_in_this_process(name: str, quick: bool) -> list[dict]:
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"bench_{name}", HERE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    if not hasattr(module, "measure"):
        return [{"stage": f"{name}: bench/{name}.py has no measure(quick) yet", "error": True}]
    return module.measure(quick=quick)


def measure(name: str, quick: bool) -> list[dict]:
    """The rows of bench/<name>.py, measured in a child process."""
    command = [sys.executable, str(Path(__file__).resolve()), "--child", name] + ([] if quick else ["--full"])
    start = time.monotonic()
    try:
        result = subprocess.run(command, capture_output=True, text=True, timeout=MODULE_SECONDS,
                                cwd=HERE.parent, env={**os.environ, "PYTHONPATH": str(HERE.parent)})
    except subprocess.TimeoutExpired:
        return [{"stage": f"{name}: over {MODULE_SECONDS} s, stopped", "error": True}]
    lines = [line for line in result.stdout.splitlines() if line.startswith("ROWS ")]
    if result.returncode or not lines:
        reason = (result.stderr.strip().splitlines() or ["no output"])[-1][:150]
        return [{"stage": f"{name}: failed ({reason})", "error": True}]
    rows = [{**row, "bench": name} for row in json.loads(lines[-1][5:])]
    print(f"  {name}: {len(rows)} rows in {time.monotonic() - start:.0f} s", file=sys.stderr)
    return rows


def ratio(row: dict) -> float | None:
    ours, baseline = row.get("ours"), row.get("baseline")
    if not ours or not baseline:
        return None
    return ours / baseline if row.get("higher_is_better", True) else baseline / ours


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"{cpu}, {cores} cores, Python {platform.python_version()}, {time.strftime('%Y-%m-%d', time.gmtime())}"


def table_lines(rows: list[dict], markdown: bool = False) -> list[str]:
    """The table: stage, ours, baseline, ratio, and the benchmark script where rows name one."""
    def cell(value):
        return "" if value is None else f"{value:.3g}" if abs(value) < 100 else f"{value:.0f}"

    header = ("stage", "ours", "baseline", "ratio") + (("bench",) if any("bench" in row for row in rows) else ())
    table = [(row["stage"], cell(row.get("ours")), cell(row.get("baseline")),
              "" if ratio(row) is None else f"{ratio(row):.2f}x") + ((f"bench/{row['bench']}.py",) if len(header) > 4
                                                                   else ()) for row in rows]
    if markdown:
        return ["| " + " | ".join(header) + " |", "|---|---:|---:|---:|" + ("---|" if len(header) > 4 else "")] + \
            ["| " + " | ".join(line) + " |" for line in table]
    width = max(len(header[0]), *(len(line[0]) for line in table))
    return ["  ".join([f"{line[0]:<{width}}", *(f"{c:>9}" for c in line[1:4]), *line[4:]]) for line in [header, *table]]


def print_table(rows: list[dict], markdown: bool = False) -> None:
    print("\n".join(table_lines(rows, markdown)))


def run_as_script(script: str, doc: str, measure, add_options) -> None:
    """A benchmark's own command line: the options ``add_options(parser)`` adds, then the table of
    ``measure(quick=False, **options)``; a bad input is one line naming ``script``."""
    parser = OneLineErrorParser(description=doc.split("\n\n")[0])
    add_options(parser)
    options = vars(parser.parse_args())
    with exit_on_bad_input(Path(script).name):
        print_table(measure(quick=False, **options))


#: The page whose table ``--page`` regenerates, and the markers around that table.
PAGE = HERE.parent / "docs" / "performance.md"
TABLE_BEGIN, TABLE_END = "<!-- bench/run.py --page: begin -->", "<!-- bench/run.py --page: end -->"


def _bench_of(line: str) -> str:
    """``synth`` for a Markdown row ending in ``| bench/synth.py |``."""
    return line.rstrip().rstrip("|").rsplit("|", 1)[-1].strip().removeprefix("bench/").removesuffix(".py")


def update_page(text: str, rows: list[dict]) -> str:
    """``text`` (the performance page) with the table between the markers regenerated: the
    rows of each benchmark measured now replace that benchmark's rows, the others stay; a
    benchmark that failed keeps its previous rows."""
    head, rest = text.split(TABLE_BEGIN + "\n", 1)
    block, tail = rest.split(TABLE_END, 1)
    lines: dict[str, list[str]] = {}
    for line in block.splitlines()[2:]:
        lines.setdefault(_bench_of(line), []).append(line)
    measured = [row for row in rows if not row.get("error")]
    for name in {row["bench"] for row in measured}:
        lines[name] = []
    for row, line in zip(measured, table_lines(measured, markdown=True)[2:]):
        lines[row["bench"]].append(line)
    header = table_lines([{"stage": "", "bench": ""}], markdown=True)[:2]
    body = [line for name in [*MODULES, *sorted(set(lines) - set(MODULES))] for line in lines.get(name, [])]
    return head + TABLE_BEGIN + "\n" + "\n".join(header + body) + "\n" + TABLE_END + tail


def main() -> None:
    parser = OneLineErrorParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", default=",".join(MODULES), help=f"comma-separated subset of {', '.join(MODULES)}")
    parser.add_argument("--full", action="store_true", help="each benchmark's full size (much longer)")
    parser.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    parser.add_argument("--page", type=Path, nargs="?", const=PAGE, metavar="PAGE.md",
                        help=f"also rewrite the table in this page ({PAGE.relative_to(HERE.parent)} when none is "
                        "named): the rows of the benchmarks run now replace theirs, the other rows stay")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        # bench/ itself off the path: bench/render.py must not shadow the render package.
        sys.path[:] = [path for path in sys.path if Path(path or ".").resolve() != HERE]
        print("ROWS " + json.dumps(_measure_in_this_process(args.child, quick=not args.full)))
        return
    names = [name for name in args.only.split(",") if name]
    unknown = sorted(set(names) - set(MODULES))
    if unknown:
        parser.error(f"unknown benchmark(s): {', '.join(unknown)}")
    if args.page and not all(marker in args.page.read_text() for marker in (TABLE_BEGIN, TABLE_END)):
        raise InputError(f"{args.page}: no benchmark table between {TABLE_BEGIN} and {TABLE_END}")
    start = time.monotonic()
    rows = [row for name in names for row in measure(name, quick=not args.full)]
    print(f"machine: {machine()}; total {time.monotonic() - start:.0f} s")
    print_table(rows, markdown=args.markdown)
    if args.page:
        args.page.write_text(update_page(args.page.read_text(), rows))
        print(f"{args.page}: table rows of {', '.join(sorted({row['bench'] for row in rows}))} regenerated")


if __name__ == "__main__":
    with exit_on_bad_input(Path(__file__).name):
        main()
