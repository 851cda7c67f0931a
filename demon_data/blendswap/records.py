"""A rendered Blendswap pair as a :class:`demon_data.sample.PairSample`."""

from __future__ import annotations

import numpy as np

from ..annotations.format import Annotation
from ..geometry import np as geometry
from ..sample import PairSample, pose_matrix
from .sampling import SampledPair

SOURCE = "blendswap"


def pair_sample(params: dict, unit: int, index: int, annotation: Annotation, pair: SampledPair, view1, view2) -> PairSample:
    """The pair with its motion and scores; lengths in metres when the annotation gives the unit.

    ``index`` numbers the pair within its scene (the frame names), ``unit`` is the work unit.
    """
    scale = annotation.metres_per_unit or 1.0
    c1, c2 = pair.camera1, pair.camera2
    t1, t2 = np.asarray(c1.t) * scale, np.asarray(c2.t) * scale
    depth1 = (view1.depth * scale).astype(np.float32)
    depth2 = (view2.depth * scale).astype(np.float32)
    r12, t12 = geometry.relative_motion(c1.R, t1, c2.R, t2)
    k = np.asarray(c1.K)
    scores = {
        "rotation_deg": float(np.degrees(geometry.rotation_angle(r12))),
        "triangulation_deg": float(np.degrees(geometry.median_triangulation_angle(depth1, k, r12, t12))),
        "visible": float(geometry.visible_fraction(depth1, k, r12, t12, depth2.shape, depth2=depth2)),
        "sky1": float(np.isinf(depth1).mean()),
        "sky2": float(np.isinf(depth2).mean()),
    }
    generator = {
        "seed": params["seed"],
        "unit": unit,
        "pair": index,
        "target": [round(float(v), 6) for v in pair.target],
        "aims": [[round(float(v), 6) for v in aim] for aim in pair.aims],
        "options": {key: params[key] for key in ("cameras", "render", "keep_scene_settings")},
        "annotation": annotation.to_json(),
    }
    return PairSample(
        image1=view1.image,
        image2=view2.image,
        depth1=depth1,
        K=k,
        R=r12,
        t=t12,
        source=SOURCE,
        scene=annotation.scene_name,
        frames=(f"{index:04d}a", f"{index:04d}b"),
        pose1=pose_matrix(c1.R, t1),
        pose2=pose_matrix(c2.R, t2),
        metric_scale=annotation.metres_per_unit is not None,
        motion_known=True,
        depth2=depth2 if params.get("depth2") else None,
        normals1=view1.normals if params["render"].get("normals") else None,
        scores={key: round(value, 6) for key, value in scores.items()},
        generator=generator,
    )
