"""The summary of a pair-filter run: what was skipped, how many candidates each stage measured
and each criterion rejected (:data:`demon_data.pairs.declaration.STAGES`, the ``rejected:
<criterion>`` counters of :mod:`demon_data.pairs.engine`), and what the readers assumed about
the input (:mod:`demon_data.sources.assumptions`). Printed by every command that runs
the filter (the video filters, ``filter-colmap``)."""

from __future__ import annotations

from demon_data.errors import skip_lines
from demon_data.pairs.covisible_scenes import LEFT_OUT as SCENE_LEFT_OUT
from demon_data.pairs.declaration import STAGES
from demon_data.pairs.engine import LARGEST_CORRECTION, ROTATION_BINS, rotation_bin
from demon_data.pairs.scene_measures import COUNTERS as SCENE_COUNTERS
from demon_data.pairs.views import LEFT_OUT, SOURCE_VIEWS
from demon_data.sources.assumptions import COUNTER

#: What a pair filter skips and counts (``sequences skipped: <reason>``, ``frames skipped: ...``).
SKIPPED_UNITS = ("sequences", "frames")


def rejection_table(counters: dict, examples: dict | None = None) -> str:
    """The summary table: sequences and frames skipped, candidates through each batched stage
    and rejected per criterion (most first); then a line per skip reason naming its first file
    (``examples``, as the manifest keeps them)."""
    rows = [("sequences", counters.get("sequences", 0))]
    rows += sorted((k, v) for k, v in counters.items() if k.startswith("sequences skipped"))
    rows += [("frames", counters.get("frames", 0)), ("frames decoded", counters.get("frames decoded", 0))]
    if LARGEST_CORRECTION in counters:
        rows.append((LARGEST_CORRECTION, f"{counters[LARGEST_CORRECTION]:.1e}"))
    rows += sorted((k, v) for k, v in counters.items() if k.startswith("frames ") and k not in
                   ("frames decoded",))
    rows += [("candidates tested", counters.get("candidates", 0))]
    rows += [(f"  {stage.label}", counters.get(stage.counter, 0)) for stage in STAGES if stage.counter]
    rows += sorted(((k, v) for k, v in counters.items() if k.startswith("rejected: ")),
                   key=lambda kv: -kv[1])
    rows += [("pairs kept", counters.get("pairs kept", 0))]
    rows += sorted((k, v) for k, v in counters.items() if k.startswith(LEFT_OUT))
    rows += [("samples written", counters.get("samples", 0))]
    rows += [(k, counters[k]) for k in (SOURCE_VIEWS, *SCENE_COUNTERS) if k in counters]
    rows += sorted((k, v) for k, v in counters.items() if k.startswith(SCENE_LEFT_OUT))
    width = max(len(k) for k, _ in rows)
    lines = ["rejections:"] + [f"  {k:<{width}}  {v:>9}" for k, v in rows]
    lines += rotation_lines(counters)
    lines += assumption_lines(counters)
    lines += skip_lines(counters, examples or {}, SKIPPED_UNITS)
    return "\n".join(lines)


def assumption_lines(counters: dict) -> list[str]:
    """What the readers assumed about the input (the ``assumed: <line>`` counters), each with
    the number of sequences that assumed it."""
    found = sorted((key[len(COUNTER):], count) for key, count in counters.items() if key.startswith(COUNTER))
    if not found:
        return []
    return ["assumed (what the input does not say; each line names the option that says otherwise):"] + [
        f"  {line} [{count} sequence{'' if count == 1 else 's'}]" for line, count in found]


def rotation_lines(counters: dict) -> list[str]:
    """Candidates, kept and rejected per rotation bin (the engine's ``rotation A-B deg: ...``
    counters), for the bins that had candidates."""
    labels = [rotation_bin(0.5 * (a + b)) for a, b in zip(ROTATION_BINS, ROTATION_BINS[1:])]
    rows = [(label[len("rotation "):], counters.get(f"{label}: candidates", 0), counters.get(f"{label}: kept", 0))
            for label in labels]
    rows = [row for row in rows if row[1]]
    if not rows:
        return []
    lines = [f"by rotation: {'candidates':>10} {'kept':>7} {'rejected':>9}"]
    return lines + [f"  {name:<10} {total:>10} {kept:>7} {total - kept:>9}" for name, total, kept in rows]
