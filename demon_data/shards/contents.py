"""What a shard holds, recorded in its manifest entry when it is written: the samples of each
source and scene (``scenes``), so that a dataset card and a split check read the counts from
the manifest instead of recounting them."""

from __future__ import annotations

import json

#: The manifest key of a shard's samples per source and scene: ``{source: {scene: samples}}``.
SCENES = "scenes"


def scene_counts(records: list[dict]) -> dict[str, dict[str, int]]:
    """``{source: {scene: samples}}`` of encoded records (``Sample.encode()`` dicts;
    records without ``meta.json`` are not pair samples and have no scene)."""
    counts: dict[str, dict[str, int]] = {}
    for record in records:
        if "meta.json" not in record:
            continue
        meta = json.loads(record["meta.json"])
        per_scene = counts.setdefault(str(meta["source"]), {})
        per_scene[str(meta["scene"])] = per_scene.get(str(meta["scene"]), 0) + 1
    return {source: dict(sorted(scenes.items())) for source, scenes in sorted(counts.items())}


def manifest_scene_counts(manifest: dict) -> dict[str, dict[str, int]] | None:
    """The run's samples per source and scene, summed over its shards' entries; None when a
    shard's entry has none (a manifest written before they were recorded)."""
    total: dict[str, dict[str, int]] = {}
    for shard in manifest["shards"]:
        if SCENES not in shard:
            return None
        for source, scenes in shard[SCENES].items():
            per_scene = total.setdefault(source, {})
            for scene, samples in scenes.items():
                per_scene[scene] = per_scene.get(scene, 0) + samples
    return {source: dict(sorted(scenes.items())) for source, scenes in sorted(total.items())}
