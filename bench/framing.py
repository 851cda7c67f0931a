"""How much of each sampled view the scene's own cameras see: today's placement (rooms, stage sets,
open space) against volumes from the scene's cameras with the sampler's framing criterion.

    python bench/framing.py                       # the scenes tests/stage_sets.py builds (no Blender)
    python bench/framing.py --thresholds 0 0.1 0.2 0.3
    python bench/framing.py --blend scene.blend   # a .blend too (opened as annotate opens it)

Each view is cast at 128 x 96 (not the sampler's 64 x 48 check grid) and its surface points
projected into every scene camera, occlusion included (:mod:`demon_data.blendswap.framing`).
Prints, per scene and placement, the median and quartiles of the shared fractions, and the
share of camera proposals the sampler kept.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent.parent
sys.path[0] = str(HERE)  # bench/render.py would shadow the package render
sys.path.insert(1, str(HERE / "tests"))

from demon_data.blendswap.camera_volumes import camera_volumes, framed_annotation  # noqa: E402
from demon_data.blendswap.framing import SceneFraming  # noqa: E402
from demon_data.blendswap.proposal import propose  # noqa: E402
from demon_data.blendswap.sampling import PairSampler  # noqa: E402
from demon_data.blendswap.space import SceneSpace  # noqa: E402


def shared_of_views(space, structure, cameras, annotation, framing, pairs: int, seed: int = 0):
    """``(shared fractions of every sampled view, share of camera proposals kept)``."""
    sampler = PairSampler(space, annotation, 256, 192, framing=framing)
    sampled = sampler.sample_pairs(np.random.default_rng(seed), pairs)
    measure = SceneFraming(space, tuple(cameras), 0.0)
    shared = [measure.measure(camera) for pair in sampled for camera in (pair.camera1, pair.camera2)]
    proposals = sum(sampler.rejections.values()) + 2 * len(sampled)
    return np.array(shared), 2 * len(sampled) / max(proposals, 1)


def compare(name, space, structure, bounds, cameras, thresholds, pairs):
    """One line per placement: today's (``propose`` as annotate called it) and the cameras' at each threshold."""
    rows = []
    try:
        today = propose(structure.mesh, "scene.blend", None, 1.0, space=structure, cameras=cameras).annotation
        rows.append(("today", *shared_of_views(space, structure, cameras, today, None, pairs)))
    except ValueError as error:
        print(f"{name}: today's placement fails: {error}")
    found = camera_volumes(bounds, space, cameras)
    for threshold in thresholds:
        if not found:
            print(f"{name}: no camera of the scene gives volumes")
            break
        annotation = framed_annotation(found, "scene.blend", None, 1.0, threshold)
        framing = SceneFraming(space, tuple(v.camera for v in found), threshold)
        rows.append((f"cameras, min_shared {threshold:g}", *shared_of_views(space, structure, cameras, annotation,
                                                                             framing, pairs)))
    for label, shared, kept in rows:
        quartiles = np.percentile(shared, [25, 50, 75]) if len(shared) else [np.nan] * 3
        print(f"{name:34s} {label:26s} views {len(shared):3d}  shared median {quartiles[1]:.2f} "
              f"(quartiles {quartiles[0]:.2f}, {quartiles[2]:.2f})  proposals kept {100 * kept:.0f}%")
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--thresholds", type=float, nargs="+", default=[0.2])
    parser.add_argument("--pairs", type=int, default=12)
    parser.add_argument("--blend", type=Path, nargs="*", default=[], help=".blend scenes to measure too")
    parser.add_argument("--no-built", action="store_true", help="skip the scenes tests/stage_sets.py builds")
    args = parser.parse_args()
    if not args.no_built:
        from stage_sets import CAMERA_CASES

        for name, (build, camera) in CAMERA_CASES.items():
            space = SceneSpace(build())
            compare(name, space, space, space, [camera], args.thresholds, args.pairs)
    for path in args.blend:
        from demon_data.blendswap.opened_scene import open_scene

        scene = open_scene(path)
        compare(path.stem, scene.space, scene.structure, scene.bounds, list(scene.cameras), args.thresholds, args.pairs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
