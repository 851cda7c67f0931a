"""The Base-Oracle (plane sweep with the true motion) and the benchmark table's paper rows."""

import numpy as np
import pytest

from conftest import run_cli
from demon_data.shards import reader
from demon_model import benchmark, oracle


def test_a_plane_homography_maps_a_point_of_the_plane_to_its_projection():
    K = np.array([[200.0, 0, 64], [0, 200.0, 48], [0, 0, 1]])
    a = np.radians(4.0)
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    t = np.array([0.6, -0.1, 0.2])
    X1 = np.array([0.3, -0.2, 2.5])  # on the plane z = 2.5, xi = 0.4
    project = lambda X: (K @ X)[:2] / X[2] - 0.5  # noqa: E731  (OpenCV's integer centres)
    p1, p2 = project(X1), project(R @ X1 + t)
    mapped = oracle.plane_homography(K, R, t, 0.4) @ np.array([*p1, 1.0])
    assert mapped[:2] / mapped[2] == pytest.approx(p2)


def test_the_oracle_recovers_rendered_depth_from_the_true_motion(tmp_path):
    out = tmp_path / "D"
    assert run_cli("synth", "--n", 2, "--size", "128x96", "--out", out, "--workers", 0, "--quiet", "--seed", 3) == 0
    for sample in reader.iter_pair_samples(str(out)):
        depth = oracle.depth(sample.views[0].image, sample.views[1].image, sample.views[0].K, *sample.motion())
        truth = sample.views[0].depth / np.linalg.norm(sample.motion().t)
        ok = (depth > 0) & np.isfinite(truth) & (truth > 0)
        ratio = depth[ok] / truth[ok]
        assert ok.mean() > 0.5 and np.median(ratio) == pytest.approx(1.0, abs=0.03)
        assert np.mean(np.abs(ratio - 1) < 0.1) > 0.4  # winner-take-all: flat and occluded parts fail


def test_demons_table_shows_the_papers_figures_beside_a_matching_test_set():
    rows = [{"dataset": d, "source": s, "key": f"{s}-{i}", "method": "ours", "demon.l1_inv": 0.1, "demon.sc_inv": 0.2,
             "demon.l1_rel": 0.3, "demon.rot": 1.0, "demon.tran": 9.0, "demon.epe": float("nan"), "demon.pixels": 10}
            for d, s in (("a", "tum"), ("b", "synth")) for i in range(2)]
    text = benchmark.table(rows, "demon")
    paper = next(line for line in text.splitlines() if line.startswith("| DeMoN (paper)"))
    cells = [c.strip() for c in paper.strip("|").split("|")]
    assert cells[1:6] == ["0.028", "0.130", "0.212", "2.641", "20.585"] and cells[7:] == [""] * 6
    assert "CVPR 2017" in text and "tum: 2 pairs" in text
