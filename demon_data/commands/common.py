"""Options and output shared by the commands: sizes, executor options, the run summary.

Every command's parser is built from these at each start of ``demon-data``, so this module
imports no executor (and through it torch and webdataset) until a command runs a job.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import InputError, nothing_usable, skip_lines
from ..setting_fields import parse_size

if TYPE_CHECKING:
    from ..executors import ExecutorOptions

DEFAULT_SIZE = (256, 192)


def bounded(kind=int, minimum=None, maximum=None, *, above=None):
    """An argparse type: a finite ``kind`` (int or float) in ``[minimum, maximum]`` (or
    ``> above``), so a bad count or threshold is a one-line error before any work starts."""
    limits = [f">= {minimum}" if minimum is not None else "", f"> {above}" if above is not None else "",
              f"<= {maximum}" if maximum is not None else ""]
    wanted = f"{'an integer' if kind is int else 'a number'} {' and '.join(text for text in limits if text)}".strip()

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            value = None
        if (value is None or not math.isfinite(value) or (minimum is not None and value < minimum)
                or (above is not None and value <= above) or (maximum is not None and value > maximum)):
            raise argparse.ArgumentTypeError(f"expected {wanted}, not {text!r}")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


count = bounded(int, 1)            #: an argparse type: an integer >= 1
non_negative = bounded(int, 0)     #: an argparse type: an integer >= 0
fraction = bounded(float, 0, 1)    #: an argparse type: a number in [0, 1]


def add_size_argument(parser, allow_native=False):
    choices = "WxH (4:3)" + (" or 'native'" if allow_native else "")
    parser.add_argument("--size", type=functools.partial(parse_size, native=allow_native), default=DEFAULT_SIZE,
                        metavar="WxH", help=f"output size, {choices}; DeMoN's intrinsics at that size (default 256x192)")


def add_views_argument(parser, how: str):
    """``--views N`` (default 2, a pair); ``how`` says how the writer chooses the source views."""
    parser.add_argument("--views", type=bounded(int, 2), default=2, metavar="N",
                        help=f"views per sample: a key view and N-1 source views (default 2: a pair, sample "
                        f"format 1; N > 2: format 2); {how}")


def add_depth_all_arguments(parser):
    """``--depth-all`` (every view's depth) and ``--depth2``, its name for pairs; either sets
    ``depth_all``, the one name the writers' parameters know it by."""
    parser.add_argument("--depth-all", action="store_true", help="also store the depth of every source view")
    parser.add_argument("--depth2", dest="depth_all", action="store_true",
                        help="also store the depth of view 2 (the same as --depth-all for a pair)")


def add_codec_argument(parser):
    from ..codecs import CODECS, DEFAULT_CODEC

    choices = "; ".join(f"{name}: {codec.summary}" for name, codec in CODECS.items())
    parser.add_argument("--codec", choices=tuple(CODECS), default=DEFAULT_CODEC,
                        help=f"how images and depth are stored ({choices}); readers decode every codec")


def output_location(text: str):
    """An argparse type: a writer's ``--out``, a folder (a Path) or an object-store URL (kept
    as text: a Path would fold its ``//``); a URL that names no store one can write is an
    error when the command line is parsed."""
    from ..shards.remote import is_remote, store_protocol

    if text.startswith("file://"):
        return Path(text[len("file://"):])
    if store_protocol(text) is not None:
        return text.rstrip("/")
    if is_remote(text) or "://" in text:
        raise argparse.ArgumentTypeError(f"cannot write shards to {text!r}: give a folder or an object store's URL "
                                         "(s3://, gs://, hf://, or another fsspec protocol)")
    return Path(text)


def local_file(text: str) -> Path:
    """An argparse type: a file on this machine; a URL is refused rather than read as a path
    (``s3://b/x`` would be the folder ``s3:``)."""
    if "://" in text:
        raise argparse.ArgumentTypeError(f"{text!r}: give a file on this machine (the decision record of a "
                                         "run to an object store is written locally)")
    return Path(text)


OUT_HELP = ("output folder for shards and manifest.json, or an object store's URL (s3://bucket/set, gs://, hf://, any "
            "fsspec protocol; files are staged on disk and each is uploaded whole once complete)")


def add_output_arguments(parser, samples_per_shard=256):
    parser.add_argument("--out", type=output_location, required=True, help=OUT_HELP)
    add_codec_argument(parser)
    parser.add_argument("--samples-per-shard", type=count, default=samples_per_shard, metavar="N",
                        help=f"about this many samples per shard (a shard holds a fixed block of work units; default {samples_per_shard})")


def add_executor_arguments(parser, decisions: bool = True):
    """The execution options, and ``--decisions`` for a writer that judges candidates; the
    command reads them back as one object with :func:`executor_options`."""
    if not decisions:
        parser.set_defaults(decisions=None)
    else:
        parser.add_argument("--decisions", type=local_file, default=None, metavar="FILE.jsonl",
                            help="also write a JSON line per candidate judged: its frames or cameras, every "
                            "measurement made and the decision with its reason (docs/decisions.md); the shards "
                            "stay the same. A job-array task writes FILE.task-I-of-N.jsonl; 'demon-data merge "
                            "--decisions FILE.jsonl' joins them")
    group = parser.add_argument_group("execution (never changes the output)")
    group.add_argument("--workers", type=non_negative, default=None, metavar="W",
                       help="worker processes on this machine (default: one per core; 0 runs in this process)")
    group.add_argument("--task-index", type=non_negative, default=None, metavar="I",
                       help="this task's index in a job array (default: $SLURM_ARRAY_TASK_ID - $SLURM_ARRAY_TASK_MIN or $JOB_COMPLETION_INDEX)")
    group.add_argument("--num-tasks", type=count, default=None, metavar="N",
                       help="tasks in the job array (default: $SLURM_ARRAY_TASK_COUNT); join them with 'demon-data merge'")
    group.add_argument("--executor", choices=("local", "ray"), default="local",
                       help="'local' process pool (default) or 'ray' (pip install demon-data[ray])")
    group.add_argument("--ray-address", default=None, help="Ray cluster address (default: $RAY_ADDRESS, else a private local Ray instance on this "
                       "machine; 'auto': the cluster this node joined with `ray start`)")
    group.add_argument("--unit-timeout", type=bounded(float, above=0), default=None, metavar="S",
                       help="give up on a work unit after it has run S seconds on a worker (it is retried once, then reported)")
    group.add_argument("--quiet", action="store_true", help="no progress bar")
    group.add_argument("--staging", type=Path, default=None, metavar="DIR",
                       help="with --out on an object store: the local folder where files are made before each is "
                       "uploaded (default: under ~/.cache/demon-data/staging, one folder per URL)")


def executor_options(args) -> ExecutorOptions:
    """The options :func:`add_executor_arguments` added, from the parsed ``args``: the job
    array's task resolved (:func:`demon_data.executors.resolve_task`)."""
    from ..executors import ExecutorOptions, resolve_task

    task_index, num_tasks = resolve_task(args.task_index, args.num_tasks)
    return ExecutorOptions(workers=args.workers, task_index=task_index, num_tasks=num_tasks, executor=args.executor,
                           ray_address=args.ray_address, unit_timeout=args.unit_timeout, progress=not args.quiet,
                           decisions=args.decisions, staging=args.staging)


def run_with_executor(job, args, units_per_worker: int = 0, counts: bool = True):
    """Run ``job`` with the command's execution options and print the summary (without the
    counters' line where ``counts`` is false: the command prints its own table). The job's
    params already hold the ``--codec`` (:class:`demon_data.jobs.params.WriterParams`)."""
    from ..executors import run_job

    report = run_job(job, args.out, executor_options(args), units_per_worker=units_per_worker,
                     command=["demon-data", *sys.argv[1:]])
    print_summary(job, report, counts)
    return report


def print_skips(report, whats: tuple[str, ...], strict_option: bool) -> None:
    """Print the summary's lines naming the skipped input (:func:`demon_data.errors.skip_lines`);
    ``strict_option``: the command has ``--strict``."""
    lines = skip_lines(report.counters, report.examples, whats, strict_option=strict_option)
    if lines:
        print("\n".join(lines))


def check_something_usable(args, where, report, whats: tuple[str, ...]) -> None:
    """Raise the one-line InputError of a run that found nothing usable in ``where``
    (:func:`demon_data.errors.nothing_usable`). A task of a job array sees only its share of
    the input, the other tasks may hold the data: nothing usable there is no error."""
    if executor_options(args).num_tasks == 1:
        problem = nothing_usable(where, report.counters, report.examples, whats)
        if problem:
            raise InputError(problem)


def units_per_shard(samples_per_shard: int, samples_per_unit: int) -> int:
    if samples_per_shard < 1:
        raise InputError(f"--samples-per-shard must be >= 1, not {samples_per_shard}")
    return max(1, samples_per_shard // max(1, samples_per_unit))


def plural(number: int, noun: str) -> str:
    """``1 shard``, ``2 shards``: a count with its noun."""
    return f"{number} {noun}{'' if number == 1 else 's'}"


def decisions_line(path, counts: dict) -> str:
    """The summary's line naming the decision record and its lines per decision."""
    total = sum(counts.values())
    kinds = ", ".join(f"{key} {value}" for key, value in sorted(counts.items(), key=lambda kv: -kv[1]))
    return f"  decisions: {path} ({plural(total, 'line')}{': ' + kinds if kinds else ''})"


def print_summary(job, report, counts: bool = True) -> None:
    from ..executors import BY_SCENE

    lines = [
        f"{job.name}-{job.split}: {plural(report.samples, 'sample')} in {plural(report.shards_written, 'new shard')} "
        f"({report.shards_skipped} already complete) in {report.seconds:.1f} s"
        + (f", {60 * report.samples / report.seconds:.1f} samples/min" if report.seconds > 0 and report.samples else ""),
    ]
    # Counters and times are summed over every shard of the output, resumed ones included.
    whole = " (all shards, those already complete included)" if report.shards_skipped else ""
    totals = {key: value for key, value in report.counters.items() if not key.startswith(BY_SCENE)}
    if counts and totals:
        lines.append(f"  counts{whole}: " + ", ".join(f"{key} {value}" for key, value in totals.items()))
    if report.timings:
        total = sum(report.timings.values()) or 1.0
        lines.append(f"  time per stage (worker seconds{whole and ', all shards'}): " + ", ".join(
            f"{key} {value:.1f} ({100 * value / total:.0f}%)" for key, value in report.timings.items()))
    if report.failed_units:
        lines.append(f"  FAILED units (left out, recorded in the manifest): {len(report.failed_units)}")
        lines.extend(f"    unit {failure['unit']}: {failure['error']}" for failure in report.failed_units[:10])
    lines.append(f"  manifest: {report.manifest}")
    if report.decisions is not None:
        lines.append(decisions_line(report.decisions, report.decision_counts))
    print("\n".join(lines))


def listed_samples(shards: list[str]) -> int | None:
    """Samples listed in the shards' manifest, when the shards come from one directory."""
    folders = {os.path.dirname(os.path.abspath(s)) for s in shards}
    if len(folders) != 1:
        return None
    manifest = os.path.join(folders.pop(), "manifest.json")
    if not os.path.isfile(manifest):
        return None
    with open(manifest) as f:
        listed = {s["file"]: s.get("samples") for s in json.load(f).get("shards", [])}
    counts = [listed.get(os.path.basename(s)) for s in shards]
    return None if None in counts else sum(counts)
