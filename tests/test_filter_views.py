"""The video filters' --views N: a key frame and N-1 kept partners spread over the baseline."""

import collections
import json

import numpy as np
import pytest

from conftest import run_cli
from demon_data import geometry
from demon_data.pairs.engine import Pair
from demon_data.pairs.views import spread_by_baseline, view_groups
from demon_data.shards.reader import iter_pair_samples, iter_samples
from demon_data.sources import sun3d
from demon_data.sources.tum import camera_matrix
from demon_data.synth import video as synthetic
from realdata import TUM_ROOT, needs_real_tum
from warping import warp_errors

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _pairs(i, baselines):
    return [Pair(i, i + 1 + k, {"baseline": b}) for k, b in enumerate(baselines)]


def test_partners_spread_from_the_shortest_to_the_longest_baseline():
    pairs = _pairs(0, [0.30, 0.05, 0.12, 0.08, 0.20])
    assert [p.scores["baseline"] for p in spread_by_baseline(pairs, 2)] == [0.30, 0.05]  # frame order
    assert sorted(p.scores["baseline"] for p in spread_by_baseline(pairs, 3)) == [0.05, 0.12, 0.30]
    assert spread_by_baseline(pairs, 5) == pairs


def test_key_frames_with_too_few_kept_partners_give_no_sample():
    groups = view_groups(_pairs(0, [0.1]) + _pairs(10, [0.1, 0.2, 0.3]) + _pairs(20, [0.1, 0.2]), 3)
    assert [(g.i, [p.j for p in g.partners]) for g in groups] == [(10, [11, 13]), (20, [21, 22])]
    assert groups[0].frames == [10, 11, 13]


def test_n_view_test_samples_keep_every_frame_apart():
    from demon_data.pairs.testset import diverse_pairs
    from demon_data.pairs.views import ViewGroup

    def group(i, js, error=0.02):
        return ViewGroup(i, [Pair(i, j, {"baseline": 0.1, "photo_error": error}) for j in js])

    first, middle, later = group(0, [20, 40], error=0.01), group(17, [22, 23]), group(50, [51, 52])
    # The second sample's frames are 17 and 23 from the first's key and last frame, but 2 from its frame 20.
    assert diverse_pairs([first, middle, later], 2, lambda g: g.frames) == [first, later]


def test_only_pairs_tested_with_the_key_frame_are_partners():
    # The released code's groups also hold partner-reference and untested partner-partner pairs.
    pairs = _pairs(0, [0.1, 0.2]) + [Pair(1, 0, {"baseline": 0.1, "tested": "partner-reference"}),
                                     Pair(1, 2, {"baseline": 0.1, "tested": "untested"})]
    counters = collections.Counter()
    assert [(g.i, [p.j for p in g.partners]) for g in view_groups(pairs, 3, counters)] == [(0, [1, 2])]
    assert counters == {"partners left out: not tested from the key frame": 2, "partners left out: baseline spread": 0}


@pytest.mark.slow
@needs_real_tum
def test_filter_rgbd_views_3_native_on_real_frames(tmp_path, capsys):
    common = ["filter-rgbd", "--root", TUM_ROOT, "--workers", 0, "--quiet"]
    assert run_cli(*common, "--views", 3, "--size", "native", "--out", tmp_path / "views") == 0
    assert run_cli(*common, "--max-partners", 4, "--out", tmp_path / "pairs") == 0  # the partners --views 3 draws from
    capsys.readouterr()
    samples = list(iter_samples(str(tmp_path / "views")))
    assert len(samples) >= 3
    K = camera_matrix("fr1")
    kept = {(p.frames, round(p.scores["pose_correction"], 9)) for p in iter_pair_samples(str(tmp_path / "pairs"))}
    for sample in samples:
        assert len(sample.views) == 3 and sample.keyview == 1
        assert all(view.size == (640, 480) and np.allclose(view.K, K) for view in sample.views)
        frames = [view.frame for view in sample.views]
        assert frames == sorted(frames)  # a key frame and later partners, in frame order
        for view in sample.views[1:]:
            assert view.scores["baseline"] >= 0.05 and view.scores["pose_correction"] <= 1.3
            # each source view with the key frame is a pair the pair filter keeps
            assert ((frames[0], view.frame), round(view.scores["pose_correction"], 9)) in kept
    # the pose check's kept and rejected counts are the pair filter's, per source view
    counters = [json.loads((tmp_path / name / "manifest.json").read_text())["counters"] for name in ("views", "pairs")]
    for name in ("measured: pose check", "rejected: pose correction", "pairs kept"):
        assert counters[0].get(name) == counters[1].get(name), name
    assert run_cli("verify", tmp_path / "views", "--quiet") == 0


# -- on a synthetic video: every source view warps into the key view --------------------------

SIZE = (64, 48)
COMMON = ["--workers", 0, "--quiet", "--size", "64x48", "--stride", 3, "--window", 20]
OTHER_K = np.array([[58.0, 0.0, 31.0], [0.0, 60.0, 25.0], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def sun3d_root(tmp_path_factory):
    """Two synthetic videos in the SUN3D layout: frame 12 of the first has a wrong pose, the
    second is filmed with a camera other than DeMoN's (:data:`OTHER_K`)."""
    root = tmp_path_factory.mktemp("views") / "sun3d"
    for name, seed, faults in (("office/take_1", 0, {"perturbed": 12}), ("hotel/take_2", 1, {"K": OTHER_K})):
        K, images, depths, R, t = synthetic.video_with_faults(30, SIZE, seed=seed, **faults)
        sun3d.write_sequence(str(root), name, images, depths, K, R, t)
    return root


def _source_pair(sample, number):
    """The key view with source view ``number``, its depth re-rendered from the stored pose."""
    pair = sample.pair(number)
    view = sample.views[number - 1]
    pair.views[1].depth = synthetic.render_room(view.K, view.R, view.t, view.size)[1]
    return pair


@pytest.mark.slow
def test_every_source_view_warps_into_the_key_view(sun3d_root, tmp_path, capsys):
    out = tmp_path / "views"
    assert run_cli("filter-sun3d", "--root", sun3d_root, "--out", out, "--views", 4, *COMMON) == 0
    table = capsys.readouterr().out
    samples = list(iter_samples(str(out)))
    assert len(samples) >= 4 and {s.scene for s in samples} == {"office/take_1", "hotel/take_2"}
    for sample in samples:
        assert len(sample.views) == 4 and sample.keyview == 1
        assert all(v.size == SIZE and np.allclose(v.K, geometry.demon_intrinsics(*SIZE).numpy()) for v in sample.views)
        key = sample.key_view
        valid = key.depth > 0  # a camera other than DeMoN's leaves an empty border at DeMoN's K
        relative = np.abs(key.depth - synthetic.render_room(key.K, key.R, key.t, SIZE)[1])[valid] / key.depth[valid]
        assert valid.mean() > 0.8 and np.median(relative) < 0.01 and np.mean(relative < 0.03) > 0.85
        for number in sample.source_numbers:
            error, tested = warp_errors(_source_pair(sample, number))
            assert error < 0.03 and tested > 0.3, (sample.key, number, error, tested)
            assert sample.views[number - 1].scores["baseline"] >= 0.05
        if sample.scene == "office/take_1":
            assert "0000013" not in "".join(sample.frames)  # the frame with the wrong pose (1-based names)
    counters = json.loads((out / "manifest.json").read_text())["counters"]
    left_out = sum(v for k, v in counters.items() if k.startswith("partners left out: "))
    assert counters["source views written"] == 3 * len(samples)
    assert counters["pairs kept"] == counters["source views written"] + left_out
    assert "source views written" in table and "partners left out: baseline spread" in table
    assert run_cli("verify", out, "--quiet") == 0


@pytest.mark.slow
def test_partners_are_the_kept_pairs_of_shortest_and_longest_baseline(sun3d_root, tmp_path, capsys):
    # --views 3 draws from 2(N-1) = 4 kept partners per key frame: the pair filter's with --max-partners 4.
    assert run_cli("filter-sun3d", "--root", sun3d_root, "--out", tmp_path / "views", "--views", 3, *COMMON) == 0
    assert run_cli("filter-sun3d", "--root", sun3d_root, "--out", tmp_path / "pairs", "--max-partners", 4,
                   *COMMON) == 0
    capsys.readouterr()
    kept = {}
    for pair in iter_pair_samples(str(tmp_path / "pairs")):
        kept.setdefault((pair.scene, pair.frames[0]), {})[pair.frames[1]] = pair.scores["baseline"]
    samples = list(iter_samples(str(tmp_path / "views")))
    assert samples
    for sample in samples:
        partners = kept[(sample.scene, sample.key_view.frame)]
        assert len(partners) >= 2
        chosen = {v.frame: v.scores["baseline"] for v in sample.views[1:]}
        assert set(chosen) <= set(partners)
        assert sorted(chosen.values()) == pytest.approx([min(partners.values()), max(partners.values())])


def test_test_split_builds_n_view_test_sets(sun3d_root, tmp_path, capsys):
    split = tmp_path / "test_scenes.txt"
    split.write_text("hotel\n")
    out = tmp_path / "test"
    assert run_cli("filter-sun3d", "--root", sun3d_root, "--out", out, "--views", 3, "--split", "test",
                   "--split-file", split, "--test-pairs", 2, *COMMON) == 0
    capsys.readouterr()
    samples = list(iter_samples(str(out)))
    assert len(samples) == 2 and {s.scene for s in samples} == {"hotel/take_2"}
    assert all(len(s.views) == 3 for s in samples)
    assert len({v.frame for s in samples for v in s.views}) == 6  # no frame shared between test samples
    assert json.loads((out / "manifest.json").read_text())["counters"]["test samples"] == 2


@pytest.mark.slow
def test_native_views_keep_the_cameras_size_and_k(sun3d_root, tmp_path, capsys):
    out = tmp_path / "native"
    assert run_cli("filter-sun3d", "--root", sun3d_root, "--out", out, "--views", 3, *COMMON, "--size", "native",
                   "--depth-all") == 0
    capsys.readouterr()
    samples = list(iter_samples(str(out)))
    assert {s.scene for s in samples} == {"office/take_1", "hotel/take_2"}
    for sample in samples:
        K = OTHER_K if sample.scene == "hotel/take_2" else geometry.demon_intrinsics(*SIZE).numpy()
        for view in sample.views:
            assert view.size == SIZE
            np.testing.assert_allclose(view.K, K, atol=1e-6)
            # --depth-all: every view's depth, the renderer's at native size (stored in whole millimetres)
            np.testing.assert_allclose(view.depth, synthetic.render_room(view.K, view.R, view.t, SIZE)[1], atol=5e-4)
        for number in sample.source_numbers:
            assert warp_errors(_source_pair(sample, number))[0] < 0.03


def test_too_few_partners_for_views_is_refused(sun3d_root, tmp_path, capsys):
    status = run_cli("filter-sun3d", "--root", sun3d_root, "--out", tmp_path / "x", "--views", 4,
                     "--max-partners", 2, *COMMON)
    err = capsys.readouterr().err
    assert status == 2 and "--max-partners 2" in err and len(err.strip().splitlines()) == 1


def test_released_code_groups_give_views_of_pairs_tested_from_the_key_frame(sun3d_root, tmp_path, capsys):
    out = tmp_path / "released"
    assert run_cli("filter-sun3d", "--root", sun3d_root, "--out", out, "--views", 3, "--preset", "released-code",
                   "--sharpness-window", 3, *COMMON[:-4]) == 0
    capsys.readouterr()
    samples = list(iter_samples(str(out)))
    assert samples and all(v.scores["tested"] == "reference-partner" for s in samples for v in s.views[1:])
    assert all(v.depth is not None for s in samples for v in s.views)  # depth consistency checked every partner
    counters = json.loads((out / "manifest.json").read_text())["counters"]
    left_out = sum(v for k, v in counters.items() if k.startswith("partners left out: "))
    assert counters["pairs kept"] == counters["source views written"] + left_out
