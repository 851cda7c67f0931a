"""Pairs built from format 1's fields: one K, the motion from view 1 to view 2, poses where known."""

import numpy as np

from demon_data.sample import Motion, Sample, View, pose_matrix


def pair_sample(image1, image2, depth1, K, R, t, source, scene, frames, pose1=None, pose2=None, *, depth2=None,
                normals1=None, scores=None, metric_scale=True, motion_known=True) -> Sample:
    """A 2-view :class:`Sample` as a format-1 record reads: both views at ``K``; at ``pose1``,
    ``pose2`` where given, else view 1 at the origin and view 2 at ``(R, t)``; ``(R, t)`` its
    stored motion (None where the motion is unknown)."""
    world_poses = pose1 is not None and pose2 is not None
    poses = [None, None]
    if motion_known:
        poses = [pose1, pose2] if world_poses else [pose_matrix(np.eye(3), np.zeros(3)), pose_matrix(R, t)]
    K = np.asarray(K, np.float64)
    views = [View(image, K, frame, *((None, None) if pose is None else (pose[:, :3], pose[:, 3])), depth=depth)
             for image, frame, pose, depth in zip((image1, image2), frames, poses, (depth1, depth2))]
    views[0].normals = normals1
    return Sample(views=views, source=source, scene=scene, metric_scale=metric_scale, motion_known=motion_known,
                  scores=dict(scores or {}), world_poses=world_poses,
                  stored_motion=Motion(R, t) if motion_known else None)


def pair_fields(pair: Sample) -> dict:
    """A pair's values under format 1's names: ``image1``, ``image2``, ``depth1``, ``depth2``,
    ``normals1``, ``K``, ``R``, ``t``."""
    key, source = pair.views
    motion = pair.motion()
    return {"image1": key.image, "image2": source.image, "depth1": key.depth, "depth2": source.depth,
            "normals1": key.normals, "K": key.K, "R": motion.R, "t": motion.t}
