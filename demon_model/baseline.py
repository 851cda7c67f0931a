"""The classic two-view baseline: SIFT matches, the five-point essential matrix in RANSAC,
``recoverPose`` for the motion, and depth triangulated from dense DIS optical flow with
that motion (the same depth-from-flow the network's iterative net uses).

Everything is in our pixel convention (centres at +0.5, docs/conventions.md, Cameras):
OpenCV keypoints have centres at integers, so they are shifted by half a pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch

from demon_data import geometry

RATIO_TEST = 0.8
RANSAC_CONFIDENCE = 0.999
RANSAC_THRESHOLD_PX = 1.0
MIN_INLIERS = 8
SIFT_CONTRAST = 0.01  # below OpenCV's 0.04: rendered and indoor textures are often smooth
CHEIRALITY_RANGE = 1e4


@dataclass
class Estimate:
    R: np.ndarray
    t: np.ndarray  # unit length
    flow: np.ndarray  # (2,H,W) pixels
    depth: np.ndarray  # (H,W) in units of |t|
    inliers: int
    ok: bool


def _gray(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)


def match_sift(image1: np.ndarray, image2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Matched keypoints (N,2) in both images after Lowe's ratio test, our pixel convention."""
    sift = cv2.SIFT_create(contrastThreshold=SIFT_CONTRAST)
    k1, d1 = sift.detectAndCompute(_gray(image1), None)
    k2, d2 = sift.detectAndCompute(_gray(image2), None)
    if d1 is None or d2 is None or len(k1) < 2 or len(k2) < 2:
        return np.zeros((0, 2)), np.zeros((0, 2))
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(d1, d2, k=2)
    good = [m for m, n in (p for p in pairs if len(p) == 2) if m.distance < RATIO_TEST * n.distance]
    p1 = np.array([k1[m.queryIdx].pt for m in good], np.float64).reshape(-1, 2) + 0.5
    p2 = np.array([k2[m.trainIdx].pt for m in good], np.float64).reshape(-1, 2) + 0.5
    return p1, p2


def relative_pose(p1: np.ndarray, p2: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Five-point essential matrix in RANSAC, then the cheirality check of recoverPose.

    Returns (R12, unit t12, inlier count); identity and forward motion when it fails.
    """
    if len(p1) >= 5:
        E, mask = cv2.findEssentialMat(p1, p2, K, cv2.RANSAC, RANSAC_CONFIDENCE, RANSAC_THRESHOLD_PX)
        if E is not None and E.shape == (3, 3):
            # distanceThresh in units of |t|: the default (50) drops distant points of short baselines
            inliers, R, t, _, _ = cv2.recoverPose(E, p1, p2, K, distanceThresh=CHEIRALITY_RANGE, mask=mask)
            if inliers >= MIN_INLIERS:
                return R, t[:, 0] / np.linalg.norm(t), int(inliers)
    return np.eye(3), np.array([0.0, 0.0, 1.0]), 0


def dense_flow(image1: np.ndarray, image2: np.ndarray) -> np.ndarray:
    """DIS optical flow (2,H,W) in pixels from view 1 to view 2."""
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    return dis.calc(_gray(image1), _gray(image2), None).transpose(2, 0, 1).astype(np.float64)


def estimate(image1: np.ndarray, image2: np.ndarray, K: np.ndarray) -> Estimate:
    K = np.asarray(K, np.float64)
    p1, p2 = match_sift(image1, image2)
    R, t, inliers = relative_pose(p1, p2, K)
    flow = dense_flow(image1, image2)
    depth = geometry.flow_to_depth(torch.from_numpy(flow)[None], torch.from_numpy(K)[None],
                                   torch.from_numpy(R)[None], torch.from_numpy(t)[None])[0].numpy()
    return Estimate(R=R, t=t, flow=flow, depth=depth, inliers=inliers, ok=inliers > 0)
