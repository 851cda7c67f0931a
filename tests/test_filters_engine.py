"""The pair filter on synthetic videos with planted faults: the right pairs survive, and each
rejected candidate is rejected for the right reason."""

import numpy as np
import pytest

from demon_data.pairs.engine import SequenceFilter
from demon_data.pairs.presets import OFF, settings_for
from demon_data.pairs.registry import PHOTO_ERROR_DEFAULT
from demon_data.sources import sun3d
from demon_data.synth import video as synthetic

SIZE = (80, 60)
PERTURBED, WRONG_DEPTH, AWAY = 20, 10, 45  # frame 10 carries frame 45's depth map


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    root = tmp_path_factory.mktemp("sun3d")
    K, images, depths, R, t = synthetic.video_with_faults(
        60, SIZE, perturbed=PERTURBED, wrong_depth=(WRONG_DEPTH, AWAY), looking_away=AWAY)
    sun3d.write_sequence(str(root), "room/take_1", images, depths, K, R, t)
    return sun3d.read_sequence(str(root), "room/take_1"), R, t


def _centres(R, t):
    """Camera centres by hand: C = -R^T t."""
    return -np.einsum("nji,nj->ni", R, t)


@pytest.fixture(scope="module")
def paper_decisions(video):
    """The paper preset's decision on every candidate of the video (shared: the pose check of
    every candidate is the slowest part of these tests)."""
    return _decisions(video[0])


def _engine(sequence, **overrides):
    """The paper preset on every candidate, with no partner limit, recording its decisions."""
    settings = settings_for("paper", stride=1, max_partners=10_000, **overrides)
    return SequenceFilter(sequence, settings, np.random.SeedSequence(0), record=True)


def _reasons(engine):
    return {(i, j): reason for i, j, reason in engine.decisions}


def _decisions(sequence, **overrides):
    engine = _engine(sequence, **overrides)
    result = engine.run()
    return _reasons(engine), result


def _reference_decisions(sequence, references, **overrides):
    """The decisions on the candidates of the reference frames ``references`` alone: those the
    whole run makes on them, as without a partner limit no reference's candidates depend on
    another reference's."""
    engine = _engine(sequence, **overrides)
    for i in references:
        engine.partners(i, engine.candidates(i, [j for j in engine.usable if j > i]))
    return _reasons(engine)


@pytest.mark.slow
def test_paper_preset_rejects_each_fault_for_its_reason(video, paper_decisions):
    sequence, R, t = video
    decisions, result = paper_decisions
    centres = _centres(R, t)
    assert len(decisions) == result.counters["candidates"]
    for (i, j), reason in decisions.items():
        baseline = np.linalg.norm(centres[i] - centres[j])
        if baseline < 0.05:
            assert reason == "baseline", (i, j, baseline)
            continue
        assert reason != "baseline"
        if AWAY in (i, j):  # turned by 150 degrees: past the rotation limit, tested before visibility
            assert reason in ("rotation", "visibility"), (i, j)
        elif i == WRONG_DEPTH and (baseline >= 0.45 or PERTURBED == j):
            # A wrong depth map is a parallax error that a rotation partly absorbs at short
            # baselines; the depth-consistency criterion catches it there (below). Its residuals
            # also leave the alignment's rotation poorly determined: the check may say so.
            assert reason in ("pose correction", "visibility", "pose check cannot judge: rotation uncertainty"), \
                (i, j, reason)
        elif PERTURBED in (i, j):
            assert reason in ("pose correction", "visibility"), (i, j, reason)
    clean = [reason for (i, j), reason in decisions.items()
             if not {i, j} & {PERTURBED, WRONG_DEPTH, AWAY} and 0.05 <= np.linalg.norm(centres[i] - centres[j]) <= 0.3]
    assert clean.count("kept") >= 0.9 * len(clean)
    kept = [(p.i, p.j) for p in result.pairs]
    assert all(PERTURBED not in pair and AWAY not in pair for pair in kept)
    # The perturbation is caught by the pose check, not by anything cheaper.
    checked = [pair for pair, reason in decisions.items() if reason == "pose correction"]
    assert sum(PERTURBED in pair for pair in checked) >= 20
    # Every frame was decoded once although many candidates share it; the one turned away, whose
    # candidates all fail the rotation limit on their poses, never.
    assert result.frames.decodes == len(sequence.usable) - 1
    limit = settings_for("paper").max_pose_correction
    for pair in result.pairs:
        assert pair.scores["baseline"] >= 0.05 and pair.scores["visibility"] >= 0.5
        assert pair.scores["pose_correction"] <= limit and pair.scores["photo_error"] < 0.1
    # With two-way depth consistency added, the wrong depth map goes at every baseline (its
    # frame's candidates judged again).
    decisions = _reference_decisions(sequence, [WRONG_DEPTH], depth_ratio=0.9, max_pose_correction=OFF)
    wrong = [reason for (i, j), reason in decisions.items() if i == WRONG_DEPTH and reason != "baseline"]
    assert wrong and "kept" not in wrong


def test_old_absolute_photo_criterion_is_an_option(video):
    """The candidates of the faulty frames' references (the wrong depth map's and the perturbed
    pose's) under the absolute photo criterion instead of the pose check."""
    sequence, R, t = video
    decisions = _reference_decisions(sequence, [WRONG_DEPTH, PERTURBED], max_pose_correction=OFF,
                                     max_photo_error=PHOTO_ERROR_DEFAULT)
    photo = [pair for pair, reason in decisions.items() if reason == "photo consistency"]
    assert sum(PERTURBED in pair for pair in photo) >= 20
    assert sum(pair[0] == WRONG_DEPTH for pair in photo) >= 10
    assert "pose correction" not in decisions.values()


def test_scores_match_an_independent_computation(video, paper_decisions):
    sequence, R, t = video
    _, result = paper_decisions
    pair = result.pairs[len(result.pairs) // 2]
    centres = _centres(R, t)
    assert pair.scores["baseline"] == pytest.approx(np.linalg.norm(centres[pair.i] - centres[pair.j]), abs=1e-9)
    cosine = R[pair.i][2] @ R[pair.j][2]  # optical axes are the third rows of R
    assert pair.scores["axis_angle"] == pytest.approx(np.degrees(np.arccos(cosine)), abs=1e-4)


@pytest.mark.slow
def test_random_partner_choice_is_seeded_and_bounded(video):
    sequence, _, _ = video
    settings = settings_for("paper", stride=5, max_partners=2)
    runs = [SequenceFilter(sequence, settings, np.random.SeedSequence(seed)).run() for seed in (1, 1, 2)]
    pairs = [[(p.i, p.j) for p in run.pairs] for run in runs]
    assert pairs[0] == pairs[1] and pairs[0] != pairs[2]
    per_reference = {}
    for i, _ in pairs[0]:
        per_reference[i] = per_reference.get(i, 0) + 1
    assert max(per_reference.values()) <= 2
    counters = runs[0].counters
    decided = sum(v for k, v in counters.items() if k.startswith("rejected: ")) + counters["pairs kept"]
    assert decided == counters["candidates"]


@pytest.mark.slow
def test_released_code_preset_groups(video):
    sequence, R, _ = video
    engine = SequenceFilter(sequence, settings_for("released-code", sharpness_window=2),
                            np.random.SeedSequence(0), record=True)
    result = engine.run()
    sharp = set(result.sharpness)
    assert sharp and AWAY not in {i for i, j, reason in engine.decisions if reason == "kept"} - {None}
    for i, j, reason in engine.decisions:
        assert i in sharp and j in sharp and j > i
        if AWAY in (i, j) and reason not in ("baseline", "partner limit"):
            assert reason == "axis angle"
    tested = [p for p in result.pairs if p.scores["tested"] == "reference-partner"]
    assert tested
    for pair in tested:
        lo, hi = settings_for("released-code").baseline_bins[pair.scores["baseline_bin"]]
        assert lo <= pair.scores["baseline"] < hi
        assert pair.scores["axis_angle"] <= 70
        assert min(pair.scores[f"depth_consistent_{d}"] for d in ("12", "21")) >= 0.7 - 1e-6  # float32
    # Every ordered pair inside a group is emitted, partner-to-partner ones untested.
    emitted = {(p.i, p.j, p.scores["baseline_bin"]) for p in result.pairs}
    for pair in tested:
        assert (pair.j, pair.i, pair.scores["baseline_bin"]) in emitted
    assert any(p.scores["tested"] == "untested" for p in result.pairs)


@pytest.mark.slow
def test_subgrid_measurement_agrees_with_every_pixel(tmp_path):
    K, images, depths, R, t = synthetic.video_with_faults(24, (160, 120), seed=5)
    sun3d.write_sequence(str(tmp_path), "room/take_2", images, depths, K, R, t)
    sequence = sun3d.read_sequence(str(tmp_path), "room/take_2")
    scores = {}
    for stride in (1, 3):
        settings = settings_for("paper", stride=4, max_partners=10_000, check_stride=stride,
                                max_photo_error=1.0, min_visibility=0.0)
        result = SequenceFilter(sequence, settings, np.random.SeedSequence(0)).run()
        scores[stride] = {(p.i, p.j): p.scores for p in result.pairs}
    assert scores[1].keys() == scores[3].keys() and len(scores[1]) > 10
    for key, full in scores[1].items():
        assert scores[3][key]["visibility"] == pytest.approx(full["visibility"], abs=0.01)
        assert scores[3][key]["photo_error"] == pytest.approx(full["photo_error"], abs=0.003)


def test_released_code_keeps_partial_depth_when_the_finite_ratios_agree(tmp_path):
    """The released script at its latest revision: finite ratios on >= 40 % of the pixels and
    >= 70 % of *those* consistent. A pair with about 60 % finite ratios, all consistent, passes
    (dividing the consistent count by all pixels, as an older revision did, would reject it)."""
    K = synthetic.geometry.demon_intrinsics(*SIZE).numpy()
    R, t = synthetic.orbit_trajectory(4, step=0.03)
    images, depths = synthetic.render_video(K, R, t, SIZE)
    blank = int(0.36 * SIZE[0])
    for depth in depths:
        depth[:, :blank] = 0.0  # the sensor saw nothing on the left
    sun3d.write_sequence(str(tmp_path), "room/partial", images, depths, K, R, t)
    sequence = sun3d.read_sequence(str(tmp_path), "room/partial")
    settings = settings_for("released-code", sharpness_window=1)
    engine = SequenceFilter(sequence, settings, np.random.SeedSequence(0), record=True)
    result = engine.run()
    tested = [p for p in result.pairs if p.scores["tested"] == "reference-partner"]
    assert tested, engine.decisions
    for pair in tested:
        for d in ("12", "21"):
            assert 0.4 <= pair.scores[f"depth_finite_{d}"] < 0.7
            assert pair.scores[f"depth_consistent_{d}"] > 0.85  # edges of the boxes differ
            assert pair.scores[f"depth_consistent_{d}"] * pair.scores[f"depth_finite_{d}"] < 0.7
    # Below 40 % finite ratios the pair goes.
    strict = settings.replace(min_depth_finite=0.7)
    rejected = SequenceFilter(sequence, strict, np.random.SeedSequence(0)).run()
    assert rejected.counters["rejected: depth consistency"] > 0 and not rejected.pairs
