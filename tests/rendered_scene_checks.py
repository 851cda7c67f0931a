"""What the renderers' scene records (Scenes11's and Blendswap's) are checked against: their matrices
and verdicts, and covisibility computed anew by warping one rendered view's depth into another."""

import numpy as np
import pytest

from test_scene_records import _project


def check_record_matrices(sample, source_tolerance: float) -> None:
    """Every off-diagonal measure finite, no pose check, visibility at least covisibility, the key
    camera's sources within ``source_tolerance`` of the sampler's 0.5 visibility check (it ray-casts
    at its own size), and each verdict ``kept`` exactly where covisibility reaches 0.5."""
    count = len(sample.views)
    record = sample.scene_record
    off = ~np.eye(count, dtype=bool)
    for name in ("covisibility", "visibility", "baseline", "rotation"):
        assert np.isfinite(record.matrices[name][off]).all(), name
    assert np.isnan(record.matrices["pose_correction"]).all()
    assert (record.matrices["visibility"][off] >= record.matrices["covisibility"][off] - 1e-9).all()
    assert (record.matrices["covisibility"][0, 1:] >= 0.5 - source_tolerance).all()
    kept = record.matrices["covisibility"] >= 0.5
    assert all(record.verdict[i][j] == ("kept" if kept[i, j] else "low visibility")
               for i in range(count) for j in range(count) if i != j)


def hidden(u, v, z, depth2):
    """Points hidden in view 2: all four pixel centres around them nearer than 0.98 z (sky never hides)."""
    seen = np.where(np.isfinite(depth2) & (depth2 > 0), depth2, np.inf)
    height, width = depth2.shape
    farthest = np.full(z.shape, -np.inf)
    for dx in (0, 1):
        for dy in (0, 1):
            column = np.clip(np.floor(np.nan_to_num(u - 0.5)).astype(int) + dx, 0, width - 1)
            row = np.clip(np.floor(np.nan_to_num(v - 0.5)).astype(int) + dy, 0, height - 1)
            farthest = np.maximum(farthest, seen[row, column])
    return farthest < (1 - 0.02) * z


def check_covisibility_by_warping(sample) -> None:
    """The record's covisibility of a few ordered pairs equals the share of view i's depth that, warped by
    the true motion, lands inside view j and is not hidden there (to 1e-3)."""
    matrix = sample.scene_record.matrices["covisibility"]
    count = len(sample.views)
    for i, j in [(0, 1), (1, 0), (1, count - 1), (count - 1, 0)]:
        first, second = sample.views[i], sample.views[j]
        R12 = second.R @ first.R.T
        t12 = second.t - R12 @ first.t
        depth = np.where(np.isfinite(first.depth), first.depth, 0.0).astype(np.float64)
        u, v, z, inside = _project(depth, first.K, R12, t12, second.K, second.size)
        agree = inside & ~hidden(u, v, z, second.depth.astype(np.float64))
        assert matrix[i, j] == pytest.approx(agree.sum() / (depth > 0).sum(), abs=1e-3), (i, j)
