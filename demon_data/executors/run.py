"""Running a job: the task's shards, resumed where a previous run stopped.

Units are submitted in order to a backend, a bounded number ahead; results are buffered per
shard, and a shard is written (atomically) as soon as all its units have finished, then the
manifest is rewritten. With a decision record (``decisions``), each shard's decision lines are
written beside it first (:mod:`.decisions`), and joined into the record at the end; shards an
earlier run completed without them have their units run again for their lines alone (the
shard is not rewritten). A unit that fails is retried once; if it fails again the shard is
written without it and the hole is recorded, so no later sample moves. A unit that raises
:class:`InputError` stops the run at once (shards already written stay valid). The output is a
folder, or an object store whose files are staged on disk and published one by one
(:mod:`demon_data.shards.output`, :mod:`demon_data.shards.store_output`).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import sys
import time
from pathlib import Path

from tqdm import tqdm

from ..codecs import DEFAULT_CODEC
from ..errors import InputError
from ..shards import manifest as manifests
from ..shards.contents import SCENES, scene_counts
from ..shards.lock import output_lock
from ..shards.output import open_output
from ..shards.remote import redact
from ..shards.writer import remove_partial_shards, shard_name, write_shard
from . import decisions
from .backends import InlineBackend, LocalPoolBackend, default_workers
from .job import Job, UnitResult, task_shards
from .options import ExecutorOptions


@dataclasses.dataclass
class RunReport:
    """What a run did, for the command's summary."""

    samples: int = 0
    shards_written: int = 0
    shards_skipped: int = 0
    failed_units: list = dataclasses.field(default_factory=list)
    counters: dict = dataclasses.field(default_factory=dict)
    timings: dict = dataclasses.field(default_factory=dict)
    examples: dict = dataclasses.field(default_factory=dict)  # first skipped files per skip counter
    seconds: float = 0.0
    manifest: Path | str | None = None  # a file, or an object's URL
    entries: list = dataclasses.field(default_factory=list)  # the manifest entries of the task's shards
    decisions: Path | None = None  # the decision record written
    #: Its lines per counter they stand for (``kept``, ``rejected: <reason>``).
    decision_counts: dict = dataclasses.field(default_factory=dict)


def make_backend(executor: str, workers: int | None, unit_timeout: float | None, units_per_worker: int, ray_address=None,
                 preload: tuple[str, ...] = ()):
    if executor == "ray":
        from .ray_backend import RayBackend

        return RayBackend(address=ray_address, timeout=unit_timeout)
    workers = default_workers() if workers is None else workers
    if workers == 0:
        return InlineBackend()
    return LocalPoolBackend(workers, threads_per_worker=1, units_per_worker=units_per_worker, timeout=unit_timeout,
                            preload=preload)


class _ShardBuffer:
    """Collects unit results until every unit of a shard is in."""

    def __init__(self, job: Job, shard: int):
        self.units = list(job.shard_units(shard))
        self.results: dict[int, UnitResult] = {}
        self.failures: dict[int, str] = {}

    def done(self) -> bool:
        return len(self.results) + len(self.failures) == len(self.units)

    def records(self) -> list[dict]:
        return [sample for unit in self.units if unit in self.results for sample in self.results[unit].records]

    def decisions(self) -> list[dict]:
        """The units' decision lines, in unit order."""
        return [line for unit in self.units if unit in self.results
                for line in decisions.unit_lines(unit, self.results[unit].decisions)]


def _describe(error: BaseException) -> str:
    if isinstance(error, TimeoutError) and error.args[:1] == ("Task timeout",):  # pebble's wording
        return f"TimeoutError: ran past --unit-timeout {error.args[1]:g} s"
    text = f"{type(error).__name__}: {error}".strip()
    return text.splitlines()[0][:500] if text else type(error).__name__


def run_job(job: Job, out: Path | str, options: ExecutorOptions = ExecutorOptions(), *, units_per_worker: int = 0,
            command: list[str] | None = None, retries: int = 1) -> RunReport:
    """Write this task's shards of ``job`` into ``out`` (a folder, or an object-store URL
    staged in ``options.staging``) and its (partial) manifest, holding the task's lock on the
    folder (:mod:`demon_data.shards.lock`) meanwhile; with
    ``options.decisions``, the decision lines of the task's shards into that file (a job
    array's task: into its part, :func:`.decisions.task_part`). ``units_per_worker``: units a
    worker process runs before it is replaced (0: no limit); ``command``: the command line the
    manifest records (default ``sys.argv``)."""
    task_index, num_tasks = options.task_index, options.num_tasks
    start = time.monotonic()
    output = open_output(out, options.staging)
    manifest_name = manifests.MANIFEST if num_tasks == 1 else manifests.partial_manifest_name(task_index, num_tasks)
    manifest_path = output.directory / manifest_name
    mine = task_shards(job.num_shards, task_index, num_tasks)
    header = {
        "format": manifests.FORMAT_VERSION,
        "job": job.signature(),
        "command": [redact(word) for word in (sys.argv if command is None else command)],
        "seed": job.recorded_params.get("seed"),
        "codec": job.recorded_params.get("codec", DEFAULT_CODEC),
        "versions": manifests.package_versions(),
    }
    if num_tasks > 1:
        header["task"] = {"index": task_index, "count": num_tasks}

    def new_backend():
        return make_backend(options.executor, options.workers, options.unit_timeout, units_per_worker,
                            options.ray_address, (job.unit_fn.__module__,))

    target = None if options.decisions is None else decisions.task_part(options.decisions, task_index, num_tasks)
    with output_lock(output.directory, manifest_path.name, mine, (task_index, num_tasks)):
        report = _run_task(job, output, manifest_path, mine, header, new_backend, options.progress, retries, start,
                           target is not None)
        if target is not None:
            report.decisions = target
            report.decision_counts = dict(decisions.assemble(output.directory, report.entries, target))
        output.finish([entry[decisions.ENTRY]["file"] for entry in report.entries if decisions.ENTRY in entry])
        return report


def _run_task(job: Job, output, manifest_path: Path, mine: range, header: dict, new_backend, progress: bool,
              retries: int, start: float, recording: bool) -> RunReport:
    out = output.directory
    names = [shard_name(job.name, job.split, shard) for shard in mine]
    output.prepare([manifest_path.name, *names, *map(decisions.sidecar_name, names)])
    finished = _finished_shards(manifest_path.name, output, job)
    if recording:
        for entry in finished.values():
            if entry.get(decisions.ENTRY):
                output.restore(entry[decisions.ENTRY]["file"], entry[decisions.ENTRY]["bytes"])
    report = RunReport(manifest=output.label(manifest_path.name))
    report.shards_skipped = sum(1 for shard in mine if shard in finished)
    todo = [shard for shard in mine if shard not in finished]
    # Shards complete without decision lines: their units run again for the lines alone.
    unrecorded = [shard for shard in mine if recording and shard in finished
                  and not decisions.has_sidecar(out, finished[shard])]
    remove_partial_shards(out, names)
    decisions.remove_partial_sidecars(out, names)
    manifests.remove_partial_manifests(manifest_path)
    shards = {shard: finished[shard] for shard in mine if shard in finished}

    def save(complete: bool):
        entries = [shards[index] for index in sorted(shards)]
        body = dict(header, shards=entries, complete=complete, **_totals(entries))
        manifests.write_json_atomically(manifest_path, body)
        output.publish(manifest_path)

    if output.remote:
        save(complete=False)  # published before any work: a store that refuses writes stops the run here

    running_shards = sorted(todo + unrecorded)
    units = [unit for shard in running_shards for unit in job.shard_units(shard)]
    done_units = sum(len(job.shard_units(shard)) for shard in mine) - len(units)
    bar = tqdm(total=done_units + len(units), initial=done_units, unit="unit", desc=f"{job.name}-{job.split}",
               disable=not progress, dynamic_ncols=True)
    backend = new_backend()
    buffers = {shard: _ShardBuffer(job, shard) for shard in running_shards}
    shard_of = {unit: shard for shard in running_shards for unit in job.shard_units(shard)}
    unit_fn = functools.partial(job.unit_fn, record=recording)
    running = {name: 0 for name in job.progress_counters}
    try:
        for unit, result, error in _run_units(backend, unit_fn, job.recorded_params, units, retries):
            shard = shard_of[unit]
            buffer = buffers[shard]
            if error is None:
                buffer.results[unit] = result
                report.samples += len(result.records) if shard in todo else 0
                for name in running:
                    running[name] += result.counters.get(name, 0)
            else:
                buffer.failures[unit] = error
                report.failed_units.append({"unit": unit, "error": error})
                bar.write(f"unit {unit} failed {retries + 1} times and is left out: {error}", file=sys.stderr)
            bar.update(1)
            rate = 60 * report.samples / max(time.monotonic() - start, 1e-9)
            bar.set_postfix(running, samples=report.samples, per_min=f"{rate:.1f}")
            if buffer.done():
                if shard in todo:
                    shards[shard] = _write(output, job, shard, buffer, recording)
                    report.shards_written += 1
                else:
                    sidecar = _write_decisions(output, shards[shard]["file"], buffer)
                    shards[shard] = dict(shards[shard], **{decisions.ENTRY: sidecar})
                del buffers[shard]
                save(complete=False)
    except BaseException:
        backend.close(cancel=True)
        raise
    finally:
        bar.close()
    backend.close()
    save(complete=True)
    totals = _totals(shards.values())
    report.counters, report.timings = totals["counters"], totals["timings"]
    report.examples = totals.get(manifests.SKIP_EXAMPLES, {})
    report.entries = [shards[index] for index in sorted(shards)]
    report.seconds = time.monotonic() - start
    return report


def _totals(entries) -> dict:
    """Counters and timings summed over shard entries, and their first skip examples (what a
    manifest and a report show)."""
    entries = sorted(entries, key=lambda entry: entry["index"])
    totals = {key: manifests.sum_counters(entry.get(key, {}) for entry in entries) for key in ("counters", "timings")}
    examples = manifests.merge_examples(entry.get(manifests.SKIP_EXAMPLES, {}) for entry in entries)
    if examples:
        totals[manifests.SKIP_EXAMPLES] = examples
    return totals


def _run_units(backend, unit_fn, params: dict, units: list[int], retries: int):
    """Yield ``(unit, result, error)`` as units finish, keeping a bounded number in flight."""
    window = max(4, 2 * backend.parallelism)
    queue = list(reversed(units))
    attempts: dict[int, int] = {}
    pending: dict[concurrent.futures.Future, int] = {}
    while queue or pending:
        while queue and len(pending) < window:
            unit = queue.pop()
            pending[backend.submit(unit_fn, params, unit)] = unit
        finished, _ = concurrent.futures.wait(pending, return_when=concurrent.futures.FIRST_COMPLETED)
        for future in sorted(finished, key=pending.get):
            unit = pending.pop(future)
            try:
                yield unit, future.result(), None
            except InputError:
                raise  # bad input is the same on every attempt: stop the run with its one-line error
            except Exception as error:
                attempts[unit] = attempts.get(unit, 0) + 1
                if attempts[unit] <= retries:
                    queue.append(unit)
                else:
                    yield unit, None, _describe(error)


def _write_decisions(output, shard_file: str, buffer: _ShardBuffer) -> dict:
    """Write and publish a shard's decision lines (kept on disk: the record is joined from them)."""
    entry = decisions.write_sidecar(output.directory, shard_file, buffer.decisions())
    output.publish(output.directory / entry["file"], keep=True)
    return entry


def _write(output, job: Job, shard: int, buffer: _ShardBuffer, recording: bool) -> dict:
    """Write and publish a shard (and before it, with ``recording``, its decision lines);
    return its manifest entry."""
    name = shard_name(job.name, job.split, shard)
    records = buffer.records()
    recorded = {decisions.ENTRY: _write_decisions(output, name, buffer)} if recording else {}
    info = write_shard(output.directory / name, records)
    output.publish(output.directory / name)
    counters = manifests.sum_counters(result.counters for result in buffer.results.values())
    timings = manifests.sum_counters(result.timings for result in buffer.results.values())
    entry = {
        "file": name,
        "index": shard,
        "units": [buffer.units[0], buffer.units[-1] + 1],
        **info,
        SCENES: scene_counts(records),
        "failed_units": [{"unit": unit, "error": error} for unit, error in sorted(buffer.failures.items())],
        "counters": counters,
        "timings": {key: round(value, 3) for key, value in timings.items()},
        **recorded,
    }
    examples = manifests.merge_examples(buffer.results[unit].examples
                                        for unit in buffer.units if unit in buffer.results)
    if examples:
        entry[manifests.SKIP_EXAMPLES] = examples
    return entry


def _finished_shards(manifest_name: str, output, job: Job) -> dict[int, dict]:
    """Shards a previous run of the same job completed (file present with the listed size)."""
    candidates = [manifest_name]
    if manifest_name != manifests.MANIFEST:
        candidates.append(manifests.MANIFEST)
    finished = {}
    for name in candidates:
        previous = output.previous_manifest(name)
        if previous is None:
            continue
        if not job.same_output(manifests.job_signature(previous)):
            raise InputError(
                f"{output.label(name)}: written by a different job (other options or inputs); use another --out or "
                "remove it"
            )
        for shard in previous["shards"]:
            if output.size_of(shard["file"]) == shard["bytes"]:
                finished[shard["index"]] = shard
    return finished
