"""The framing criterion's threshold: how much of each sampled view the scene's own cameras see, and
what it costs, at each ``min_shared``.

    python bench/framing.py                       # the scenes tests/stage_sets.py builds (no Blender)
    python bench/framing.py --thresholds 0 0.2 0.3 0.4
    python bench/framing.py --blend scene.blend   # a .blend too (opened as annotate opens it)

Each scene's volumes are proposed from its free space with its camera (:mod:`demon_data.blendswap.proposal`),
and ``--pairs`` pairs sampled with ``min_shared`` set to each threshold (0: the criterion off). Each
view is cast at 128 x 96 (not the sampler's 64 x 48 check grid) and its surface points projected
into every scene camera, occlusion included (:mod:`demon_data.blendswap.framing`). Prints, per scene
and threshold, the median and quartiles of the shared fractions and the share of camera proposals
that end in a sampled pair, relative to the criterion off.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent.parent
sys.path[0] = str(HERE)  # bench/render.py would shadow the package render
sys.path.insert(1, str(HERE / "tests"))

from demon_data.annotations.format import Framing  # noqa: E402
from demon_data.blendswap.framing import SceneFraming  # noqa: E402
from demon_data.blendswap.proposal import propose  # noqa: E402
from demon_data.blendswap.sampling import PairOptions, measure_free_space, scene_sampler  # noqa: E402
from demon_data.blendswap.space import SceneSpace  # noqa: E402


def shared_of_views(space, bounds, cameras, annotation, pairs: int, seed: int = 0):
    """``(shared fractions of every sampled view, share of camera proposals kept)``."""
    free = measure_free_space(bounds, annotation, PairOptions())
    sampler = scene_sampler(space, free, annotation, cameras, 256, 192)
    sampled = sampler.sample_pairs(np.random.default_rng(seed), pairs)
    measure = SceneFraming(space, tuple(c for c in cameras if c.kind == "perspective"), 0.0)
    shared = [measure.measure(camera) for pair in sampled for camera in (pair.camera1, pair.camera2)]
    proposals = sum(sampler.rejections.values()) + 2 * len(sampled)
    return np.array(shared), 2 * len(sampled) / max(proposals, 1)


def compare(name, space, bounds, cameras, thresholds, pairs):
    """One line per threshold; the share of proposals kept relative to the criterion off."""
    proposed = propose(space, bounds, cameras, "scene.blend", None, 1.0).annotation
    off = None
    for threshold in [0.0, *thresholds]:
        framing = Framing(proposed.framing.cameras, threshold) if proposed.framing else None
        shared, kept = shared_of_views(space, bounds, cameras, dataclasses.replace(proposed, framing=framing), pairs)
        off = kept if off is None else off
        quartiles = np.percentile(shared, [25, 50, 75]) if len(shared) else [np.nan] * 3
        print(f"{name:34s} min_shared {threshold:4.2f}  views {len(shared):3d}  shared median {quartiles[1]:.2f} "
              f"(quartiles {quartiles[0]:.2f}, {quartiles[2]:.2f})  proposals kept {100 * kept:.0f}% "
              f"({100 * kept / max(off, 1e-9):.0f}% of the criterion off)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--thresholds", type=float, nargs="+", default=[0.3])
    parser.add_argument("--pairs", type=int, default=12)
    parser.add_argument("--blend", type=Path, nargs="*", default=[], help=".blend scenes to measure too")
    parser.add_argument("--no-built", action="store_true", help="skip the scenes tests/stage_sets.py builds")
    args = parser.parse_args()
    if not args.no_built:
        from stage_sets import CAMERA_CASES

        for name, (build, camera) in CAMERA_CASES.items():
            space = SceneSpace(build())
            compare(name, space, space, [camera], args.thresholds, args.pairs)
    for path in args.blend:
        from demon_data.blendswap.opened_scene import open_scene

        scene = open_scene(path)
        compare(path.stem, scene.space, scene.bounds, list(scene.cameras + scene.panoramic), args.thresholds, args.pairs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
