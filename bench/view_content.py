"""The content criterion's threshold on real scenes: which views the sampler keeps at each minimum depth span.

    python bench/view_content.py                               # the scenes of ../shared/realscenes
    python bench/view_content.py --spans 1 1.5 2 --pairs 12 --blend scene.blend
    python bench/view_content.py --out bench/results/view-content.md

Each scene is opened as ``annotate`` opens it, its volumes proposed from its free space
(:mod:`demon_data.blendswap.proposal`), and ``--pairs`` pairs sampled as ``render-blendswap``
samples them (:func:`demon_data.blendswap.sampling.scene_sampler`) with the minimum depth span set
to each of ``--spans`` (1: the criterion off). Every sampled view is then cast again at 128 x 96
(not the sampler's 64 x 48 check grid) and measured: its depth span (90th over 10th percentile of
the depth it shows), whether more than half its pixels lie nearer than 0.5 m (a close-up), and
the share of its pixels a scene camera also sees (:mod:`demon_data.blendswap.framing`, where the
scene has one). Prints per scene and threshold: pairs sampled of pairs asked, the share of views
spanning a factor 2, of close-ups, the median shared fraction, and camera proposals per pair (what
the criterion costs).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent.parent
sys.path[0] = str(HERE)  # bench/render.py would shadow the package render

REAL_SCENES = HERE.parent / "shared" / "realscenes"
#: The scenes the threshold was chosen on; the others are reported, not tuned on.
TUNED_ON = ("engineer_sleep", "garage")


def scene_files(extra) -> list[Path]:
    """The largest .blend of each real scene's folder (the others are libraries it links), and ``extra``."""
    folders = sorted(path for path in REAL_SCENES.iterdir() if path.is_dir()) if REAL_SCENES.is_dir() else []
    found = [max(folder.glob("*.blend"), key=lambda path: path.stat().st_size) for folder in folders
             if any(folder.glob("*.blend"))]
    return found + [Path(p) for p in extra]


def measured_views(scene, sampler, pairs, metres_per_unit):
    """``(spans, close-ups, shared)`` of every sampled view cast at 128 x 96."""
    from demon_data.blendswap.framing import SceneFraming
    from demon_data.scenes import raycast

    near = 0.5 / (metres_per_unit or 1.0)
    framing = SceneFraming(scene.space, scene.cameras, 0.0) if scene.cameras else None
    spans, close, shared = [], [], []
    for camera in (c for pair in pairs for c in (pair.camera1, pair.camera2)):
        cast = raycast.cast(scene.space.caster, camera, 128, 96)
        depth = cast.depth[np.isfinite(cast.depth)]
        low, high = np.percentile(depth, [10, 90]) if len(depth) else (1.0, 1.0)
        spans.append(high / max(low, 1e-9))
        close.append((cast.depth < near).mean() > 0.5)
        if framing is not None:
            shared.append(framing.shared(camera, cast)[0])
    return np.array(spans), np.array(close), np.array(shared)


def rows_of(path: Path, spans, count: int) -> list[dict]:
    from demon_data.blendswap.opened_scene import open_scene
    from demon_data.blendswap.proposal import propose
    from demon_data.blendswap.sampling import PairOptions, measure_free_space, scene_sampler

    scene = open_scene(path)
    proposal = propose(scene.space, scene.bounds, scene.cameras + scene.panoramic, path.name, None,
                       scene.metres_per_unit)
    annotation = proposal.annotation
    free = measure_free_space(scene.bounds, annotation, PairOptions())
    rows = []
    for span in spans:
        options = dataclasses.replace(PairOptions(), min_depth_span=span)
        sampler = scene_sampler(scene.space, free, annotation, scene.cameras + scene.panoramic, 256, 192, options)
        start = time.perf_counter()
        pairs = sampler.sample_pairs(np.random.default_rng(0), count)
        seconds = time.perf_counter() - start
        wide, close, shared = measured_views(scene, sampler, pairs, annotation.metres_per_unit)
        proposals = sum(sampler.rejections.values()) + 2 * len(pairs)
        rows.append({"scene": path.parent.name, "tuned": path.parent.name in TUNED_ON, "span": span,
                     "pairs": f"{len(pairs)} / {count}", "spans 2": float((wide >= 2).mean()) if len(wide) else None,
                     "close-ups": float(close.mean()) if len(close) else None,
                     "shared": float(np.median(shared)) if len(shared) else None,
                     "proposals per pair": proposals / max(len(pairs), 1), "seconds": seconds,
                     "floor m2": proposal.free_space.floor_area * (annotation.metres_per_unit or 1.0) ** 2})
    return rows


def table(rows) -> str:
    keys = ["scene", "span", "pairs", "spans 2", "close-ups", "shared", "proposals per pair", "floor m2", "seconds"]
    lines = ["| " + " | ".join(keys) + " |", "|" + " --- |" * len(keys)]
    for row in rows:
        name = row["scene"] + ("" if row["tuned"] else " (not tuned on)")
        cells = [name] + [_cell(row[key]) for key in keys[1:]]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _cell(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.2f}"
    return str(value)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--spans", type=float, nargs="+", default=[1.0, 1.25, 1.5, 1.75, 2.0])
    parser.add_argument("--pairs", type=int, default=12)
    parser.add_argument("--blend", nargs="*", default=[], help="further .blend files")
    parser.add_argument("--out", type=Path, default=None, help="also write the table here (markdown)")
    args = parser.parse_args()
    rows = []
    for path in scene_files(args.blend):
        rows += rows_of(path, args.spans, args.pairs)
        print(table(rows[-len(args.spans):]).splitlines()[-len(args.spans):], flush=True)
    text = table(rows)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
