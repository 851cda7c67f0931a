"""A dataset card (``demon-data card DIR... --out DATASET.md``): what a set holds and under
which terms, for whoever receives it.

Everything countable is read from the manifests (samples per shard and per source and scene,
bytes, sha256, the command, options, seed and package versions); only the Table 1 statistics
and the image sizes are measured on the samples (as ``demon-data stats`` does). Paths of the
writer's machine in the options are reduced to their last component.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..shards.contents import manifest_scene_counts
from ..shards.manifest import MANIFEST, read_manifest
from ..paper import table1_row
from ..sources.licences import DERIVED
from ..writers import source_licence, writer_licence
from .stats import dataset_statistics

#: The statistics the card shows, with their names there (``stats.json`` names them the same).
CARD_STATISTICS = ("rotation_deg", "triangulation_deg", "baseline", "visible_fraction", "depth_median")


def portable(value):
    """Options with the writer's absolute paths reduced to their last component."""
    if isinstance(value, dict):
        return {key: portable(item) for key, item in value.items()}
    if isinstance(value, list):
        return [portable(item) for item in value]
    if isinstance(value, str) and os.path.isabs(value):
        return os.path.basename(value.rstrip("/")) or value
    return value


def set_entry(directory: str, manifest: dict, statistics: dict | None, sizes: dict) -> dict:
    """The card's entry of one shard set, from its manifest (and the measured statistics)."""
    job = manifest["job"]
    licence = writer_licence(job)
    scenes = manifest_scene_counts(manifest)
    sources = {source: licence_of(source, licence) for source in (scenes or {})}
    return {
        "set": directory,
        "writer": job.get("unit"),
        "name": job["name"],
        "split": job["split"],
        "samples": sum(shard["samples"] for shard in manifest["shards"]),
        "shards": len(manifest["shards"]),
        "bytes": sum(shard["bytes"] for shard in manifest["shards"]),
        "complete": bool(manifest.get("complete")),
        "codec": manifest.get("codec"),
        "image_sizes": sizes,
        "seed": manifest.get("seed"),
        "command": portable(manifest.get("command", [])),
        "options": portable(job["params"]),
        "versions": manifest.get("versions", {}),
        "licence": None if licence is None else licence.as_dict(),
        "source_licences": sources,
        "scenes": scenes,
        "statistics": statistics,
        "shard_files": [{key: shard[key] for key in ("file", "samples", "bytes", "sha256")}
                        for shard in manifest["shards"]],
    }


def licence_of(source: str, writer) -> dict | None:
    """A sample source's licence, else its writer's (DeMoN's h5 files name their source)."""
    licence = source_licence(source) or writer
    return None if licence is None else licence.as_dict()


def measure(spec, bar=None) -> tuple[dict, dict]:
    """The Table 1 statistics and the key-view image sizes of a set's samples (as ``stats``)."""
    result, _ = dataset_statistics(spec, bar)
    return result["statistics"], result["sizes"]


def read_set(directory) -> dict:
    """A set's manifest (a directory or an ``http(s)`` folder URL); a folder without one is a
    one-line error naming it."""
    from ..shards.reader import manifest_of

    return manifest_of(directory) or read_manifest(Path(str(directory)) / MANIFEST)


# -- Markdown ----------------------------------------------------------------------------------

def _licences(entries: list[dict]) -> list[str]:
    seen: dict[str, dict] = {}
    for entry in entries:
        for licence in [entry["licence"], *entry["source_licences"].values()]:
            if licence is not None:
                seen.setdefault(licence["dataset"], licence)
    lines = ["## Sources, licences and citations", "",
             f"Every sample is made from the data below; {DERIVED}.", "",
             "| dataset | licence or terms | where stated | cite |", "| --- | --- | --- | --- |"]
    lines += [f"| {item['dataset']} | {item['terms']} | {item['url'] or '-'} | {item['citation']} |"
              for item in seen.values()]
    return lines


def _sets(entries: list[dict]) -> list[str]:
    lines = ["## Sets", "", "| set | writer | split | samples | shards | bytes | image size | codec | seed | complete |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for entry in entries:
        sizes = ", ".join(f"{size} ({count})" for size, count in entry["image_sizes"].items()) or "-"
        lines.append(f"| {entry['set']} | {entry['writer']} ({entry['name']}) | {entry['split']} | {entry['samples']} "
                     f"| {entry['shards']} | {entry['bytes']} | {sizes} | {entry['codec']} | {entry['seed']} "
                     f"| {'yes' if entry['complete'] else 'NO'} |")
    return lines


def _scenes(entries: list[dict]) -> list[str]:
    lines = ["## Samples per source, scene and split (from the manifests)", "",
             "| set | split | source | scene | samples |", "| --- | --- | --- | --- | --- |"]
    for entry in entries:
        if entry["scenes"] is None:
            lines.append(f"| {entry['set']} | {entry['split']} | (not recorded: written before manifests kept "
                         f"scenes) | | {entry['samples']} |")
            continue
        for source, scenes in entry["scenes"].items():
            lines += [f"| {entry['set']} | {entry['split']} | {source} | {scene} | {samples} |"
                      for scene, samples in scenes.items()]
    return lines


def _statistics(entries: list[dict]) -> list[str]:
    lines = ["## Statistics (as the paper's Table 1; `demon-data stats`)", "",
             "| set | statistic | mean | sd | min | median | max |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for entry in entries:
        for name in CARD_STATISTICS:
            values = (entry["statistics"] or {}).get(name)
            if values:
                lines.append(f"| {entry['set']} | {name} | " + " | ".join(
                    f"{values[key]:.3f}" for key in ("mean", "sd", "min", "median", "max")) + " |")
    rows = sorted({row for entry in entries for source in (entry["scenes"] or {})
                   for row in [table1_row(source)] if row})
    return lines + ([""] + [f"- {row}" for row in rows] if rows else [])


def _generation(entries: list[dict]) -> list[str]:
    import json

    lines = ["## How each set was made", ""]
    for entry in entries:
        lines += [f"### {entry['set']}", "", "command: `" + " ".join(map(str, entry["command"])) + "`", "",
                  "options (paths of the writer's machine reduced to their last component):", "", "```json",
                  json.dumps(entry["options"], indent=1, sort_keys=True), "```", "",
                  "versions: " + ", ".join(f"{name} {version}" for name, version in entry["versions"].items()), ""]
    return lines


def _shards(entries: list[dict]) -> list[str]:
    lines = ["## Shards", "", "| set | file | samples | bytes | sha256 |", "| --- | --- | --- | --- | --- |"]
    for entry in entries:
        lines += [f"| {entry['set']} | {shard['file']} | {shard['samples']} | {shard['bytes']} | `{shard['sha256']}` |"
                  for shard in entry["shard_files"]]
    return lines


def markdown(entries: list[dict], version: str) -> str:
    total = sum(entry["samples"] for entry in entries)
    head = ["# Dataset card", "",
            f"{total} samples in {len(entries)} set{'s' if len(entries) != 1 else ''}, written by demon-data {version}. "
            "Counts, bytes and checksums are the manifests'; statistics are measured on the samples.", ""]
    parts = [_sets(entries), _licences(entries), _scenes(entries), _statistics(entries), _generation(entries),
             _shards(entries)]
    return "\n".join(head + [line for part in parts for line in part + [""]]).rstrip() + "\n"
