"""Training, evaluation and prediction on small synth pairs (128 x 96, batch 2, width 0.125).
Training, evaluation and prediction run in this process (``train.main``, what ``python -m
demon_model.train`` runs, and likewise ``evaluate.main`` and ``predict.main``); a run that resumes
from a checkpoint runs in a process of its own forked from a clean one (``tests/forked.py``), so
that all it continues with comes from the checkpoint."""

import csv
import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import run_cli
from forked import run_forked
from demon_data.geometry import np as gnp
from demon_data.shards import reader
from demon_data import geometry
from demon_model import baseline, data, evaluate, metrics, predict, runlog, scoring, train
from demon_model import losses as L

SMALL = ["--size", "128x96", "--batch-size", "2", "--width", "0.125", "--workers", "0", "--no-tensorboard"]


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "D"
    assert run_cli("synth", "--n", 8, "--size", "128x96", "--out", out, "--workers", 0, "--quiet",
                   "--samples-per-shard", 4) == 0
    return str(out)


def _train(shards, out, *extra):
    """Train in this process; the rows of train.csv."""
    train.main(["--shards", shards, "--out", str(out), *SMALL, *extra])
    return runlog.read(Path(out) / "train.csv")[1]


def _train_command(shards, out, *extra):
    """Train in a process of its own that holds nothing of this process's runs (forked from the
    forkserver, :mod:`forked`: a clean process that never trained), as a user (re)runs the
    command; the rows of train.csv."""
    assert run_forked(train.main, ["--shards", shards, "--out", str(out), *SMALL, *extra]) == 0
    return runlog.read(Path(out) / "train.csv")[1]


def test_ground_truth_scores_perfectly_and_noise_scores_worse(shards):
    sample = next(reader.iter_pair_samples(shards))
    arrays = data.to_size(sample, (128, 96))
    gt = scoring.ground_truth(arrays)
    perfect = evaluate.score(gt["depth"], gt["R"], gt["t"], gt["flow"], gt)
    assert perfect["l1_inv"] == pytest.approx(0, abs=1e-9) and perfect["sc_inv"] == pytest.approx(0, abs=1e-6)
    assert perfect["a1"] == 1.0 and perfect["epe"] == pytest.approx(0, abs=1e-9)
    assert perfect["rot_deg"] == pytest.approx(0, abs=1e-3) and perfect["tran_deg"] == pytest.approx(0, abs=1e-3)
    worse = evaluate.score(gt["depth"] * 1.2, gt["R"].T, -gt["t"], gt["flow"] + 0.01, gt)
    assert worse["l1_rel"] == pytest.approx(0.2) and worse["tran_deg"] == pytest.approx(180)
    assert worse["epe"] == pytest.approx(0.01 * math.sqrt(2))


def test_pairs_without_motion_get_sc_inv_only(shards):
    sample = next(reader.iter_pair_samples(shards))
    sample = dataclasses.replace(sample, views=[dataclasses.replace(view, R=None, t=None) for view in sample.views],
                                 motion_known=False, stored_motion=None)
    gt = scoring.ground_truth(data.to_size(sample, (128, 96)))
    row = evaluate.score(gt["depth"] * 3.0, None, None, None, gt)
    assert list(row) == ["sc_inv"] and row["sc_inv"] == pytest.approx(0, abs=1e-6)
    assert not data.usable(sample)


def test_five_point_pose_recovers_an_exact_motion():
    """Projected random points in our pixel convention give back R12 and the direction of t12."""
    rng = np.random.default_rng(0)
    K = gnp.demon_intrinsics(256, 192)
    R = gnp.angle_axis_to_matrix(np.array([0.03, -0.08, 0.02]))
    t = np.array([0.4, -0.1, 0.2])
    X = np.concatenate([rng.uniform(-2, 2, (200, 2)), rng.uniform(3, 8, (200, 1))], 1)
    p1 = (X / X[:, 2:]) @ K.T
    X2 = X @ R.T + t
    p2 = (X2 / X2[:, 2:]) @ K.T
    R_est, t_est, inliers = baseline.relative_pose(p1[:, :2], p2[:, :2], K)
    assert inliers > 150
    assert metrics.rotation_error_deg(R_est, R) < 0.01
    assert metrics.translation_angle_deg(t_est, t) < 0.1


def test_classic_baseline_runs_on_a_synth_pair(shards):
    sample = next(reader.iter_pair_samples(shards))
    a = data.to_size(sample, (128, 96))
    est = baseline.estimate(a["image1"], a["image2"], a["K"])
    assert np.allclose(est.R @ est.R.T, np.eye(3), atol=1e-6) and np.linalg.norm(est.t) == pytest.approx(1.0)
    assert est.flow.shape == (2, 96, 128) and est.depth.shape == (96, 128)


@pytest.mark.slow
def test_training_overfits_two_pairs_and_writes_a_checkpoint(tmp_path):
    """At 64 x 64, where the loss falls faster than at 128 x 96, 30 steps at a learning rate of
    3e-3 on two pairs take it below a third of the first step's."""
    two = tmp_path / "two"
    assert run_cli("synth", "--n", 2, "--size", "128x96", "--out", two, "--workers", 0, "--quiet") == 0
    rows = _train(str(two), tmp_path / "R", "--size", "64x64", "--stage", "joint", "--steps", "30", "--lr", "3e-3",
                  "--ramp", "0", "--no-augment", "--log-every", "1", "--shuffle-buffer", "1")
    losses = [float(r["joint/loss"]) for r in rows]
    assert len(losses) == 30 and losses[-1] < losses[0] / 3
    state = torch.load(tmp_path / "R" / "last.pt", weights_only=False)
    assert state["step"] == 30 and state["config"]["width"] == 0.125


@pytest.mark.slow
def test_resume_across_a_recipe_stage_boundary_matches_an_uninterrupted_run(shards, tmp_path):
    """12 steps of the released recipe: flow1 3, dm1 3, dm2 1, iterative 4, refine 1 (flow2's
    share rounds to 0). Stopping at the flow1 -> dm1 boundary and inside iterative, then
    resuming (in fresh processes), gives the same losses and learning rates as one run."""
    common = ["--recipe", "released-v2", "--steps", "12", "--log-every", "1", "--checkpoint-every", "100"]
    straight = _train(shards, tmp_path / "A", *common)
    _train(shards, tmp_path / "B", *common, "--until", "3")
    assert torch.load(tmp_path / "B" / "last.pt", weights_only=False)["stage"] == "flow1"
    _train_command(shards, tmp_path / "B", *common, "--until", "9")
    resumed = _train_command(shards, tmp_path / "B", *common)
    assert [r["step"] for r in resumed] == [str(i) for i in range(1, 13)]
    assert [r["stage"] for r in resumed] == ["flow1"] * 3 + ["dm1"] * 3 + ["dm2"] + ["iterative"] * 4 + ["refine"]
    for a, b in zip(straight, resumed):
        loss = f"{a['stage']}/loss"
        assert float(a[loss]) == pytest.approx(float(b[loss]), rel=1e-5)
        assert float(a["lr"]) == pytest.approx(float(b["lr"]))
    header, _ = runlog.read(tmp_path / "B" / "train.csv")
    assert header["recipe"]["name"] == "released-v2" and header["recipe"]["weights"]["translation"] == 45
    assert header["plan"][0] == ["flow1", 3]


def test_confidence_target_varies_on_real_flow_predictions(shards):
    """Against DIS optical flow (a real estimator) on synth pairs, the released target
    exp(-10 |w - w_gt|) spreads over most of [0, 1]; the paper's exp(-|w - w_gt|) stays
    near 1, leaving the confidence head little to learn."""
    targets = {1.0: [], 10.0: []}
    for sample in scoring.iter_samples(shards, 4):
        arrays = data.to_size(sample, (128, 96))
        gt = scoring.ground_truth(arrays)
        flow = geometry.normalize_flow(torch.from_numpy(baseline.dense_flow(arrays["image1"], arrays["image2"]))[None])
        for scale in targets:
            c = L.confidence_target(flow.float(), torch.from_numpy(gt["flow"])[None].float(), scale)
            targets[scale].append(c[torch.isfinite(c)])
    released, paper = (torch.cat(targets[s]).numpy() for s in (10.0, 1.0))
    low, high = np.percentile(released, [10, 90])
    assert high - low > 0.3 and released.std() > 0.15
    assert paper.std() < released.std() / 3 and np.percentile(paper, 25) > 0.9


@pytest.mark.slow
def test_evaluation_at_the_ground_truth_resolution_maps_the_prediction(tmp_path):
    """The ground truth at 256x192 predicted at 128x96: mapped back it scores almost perfectly,
    and a 1.2x depth / +0.01 flow error comes out as 0.2 L1-rel / 0.01 sqrt(2) EPE."""
    big = tmp_path / "big"
    assert run_cli("synth", "--n", 1, "--size", "256x192", "--out", big, "--workers", 0, "--quiet") == 0
    sample = next(reader.iter_pair_samples(str(big)))
    arrays = data.to_size(sample, (128, 96))
    low = scoring.ground_truth(arrays)
    gt = scoring.ground_truth(scoring.native_arrays(sample))
    assert gt["depth"].shape == (192, 256)
    for factor, offset, l1_rel, epe in ((1.0, 0.0, 0.0, 0.0), (1.2, 0.01, 0.2, 0.01 * math.sqrt(2))):
        pred = {"depth": low["depth"] * factor, "R": low["R"], "t": low["t"], "flow": low["flow"] + offset}
        p = scoring.to_gt_frame(pred, arrays["K"], gt["K"], (256, 192))
        row = evaluate.score(p["depth"], p["R"], p["t"], p["flow"], gt)
        assert row["l1_rel"] == pytest.approx(l1_rel, abs=0.01) and row["epe"] == pytest.approx(epe, abs=1e-3)
        assert row["rot_deg"] == pytest.approx(0, abs=1e-6) and row["tran_deg"] == pytest.approx(0, abs=1e-4)


@pytest.mark.slow
def test_evaluate_and_predict_run_on_a_checkpoint(shards, tmp_path, capsys):
    _train(shards, tmp_path / "R", "--steps", "2", "--val-shards", shards, "--val-samples", "2")
    val = runlog.read(tmp_path / "R" / "val.csv")[1]
    assert val[0]["step"] == "2" and float(val[0]["pairs"]) == 2 and float(val[0]["l1_inv"]) >= 0
    ckpt = tmp_path / "R" / "last.pt"
    capsys.readouterr()
    evaluate.main(["--checkpoint", str(ckpt), "--shards", shards, "--limit", "3", "--csv",
                   str(tmp_path / "eval.csv")])
    out = capsys.readouterr().out
    assert "DeMoN" in out and "SIFT+5pt" in out and "l1_inv" in out
    with open(tmp_path / "eval.csv") as f:
        rows = list(csv.DictReader(f))
    assert sorted({r["method"] for r in rows}) == ["DeMoN", "SIFT+5pt"] and len(rows) == 6
    assert all(float(r["demon.rot"]) >= 0 for r in rows)

    sample = next(reader.iter_pair_samples(shards))
    from PIL import Image

    Image.fromarray(sample.views[0].image).save(tmp_path / "a.png")
    Image.fromarray(sample.views[1].image).save(tmp_path / "b.png")
    k = sample.views[0].K
    predict.main(["--checkpoint", str(ckpt), str(tmp_path / "a.png"), str(tmp_path / "b.png"), "--out",
                  str(tmp_path / "P"), "--K", f"{k[0, 0]},{k[1, 1]},{k[0, 2]},{k[1, 2]}"])
    motion = json.loads((tmp_path / "P" / "motion.json").read_text())
    assert np.asarray(motion["R"]).shape == (3, 3) and len(motion["t"]) == 3
    from demon_data import codecs

    depth = codecs.decode_depth((tmp_path / "P" / "depth.exr").read_bytes())
    assert depth.shape == (96, 128)
    import trimesh

    cloud = trimesh.load(tmp_path / "P" / "points.ply")
    assert len(cloud.vertices) > 0 and np.isfinite(cloud.vertices).all()


@pytest.mark.slow
def test_mixed_precision_and_later_stages_run(shards, tmp_path):
    _train(shards, tmp_path / "J", "--steps", "1", "--amp", "bf16")
    rows = _train(shards, tmp_path / "I", "--steps", "2", "--stage", "iterative", "--init", str(tmp_path / "J" / "last.pt"))
    assert "dm2/depth" in rows[0] and "dm1/depth" not in rows[0]
    state = torch.load(tmp_path / "I" / "last.pt", weights_only=False)
    assert len(state["ranks"][0]["feedback"]["chunks"]) == 2


@pytest.mark.slow
def test_train_csv_is_a_plain_csv_with_a_loss_column_per_stage(shards, tmp_path):
    """Read with the csv module alone: one header row, a stage column, each stage's total
    in its own column (the sum of that stage's terms), empty outside the stage; the options
    in run.json."""
    _train(shards, tmp_path / "R", "--steps", "6", "--log-every", "1")
    with open(tmp_path / "R" / "train.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["step"] for r in rows] == [str(i) for i in range(1, 7)]
    assert [r["stage"] for r in rows] == ["flow1"] * 4 + ["dm1"] * 2  # the bootstrap curriculum, 7,500 : 4,000
    for r in rows:
        own = f"{r['stage']}/loss"
        other = "dm1/loss" if r["stage"] == "flow1" else "flow1/loss"
        terms = [float(v) for k, v in r.items() if k.startswith(r["stage"] + "/") and k != own]
        assert float(r[own]) == pytest.approx(sum(terms), rel=1e-4) and r[other] == ""
        assert float(r["lr"]) > 0 and float(r["minutes"]) > 0
    options = json.loads((tmp_path / "R" / "run.json").read_text())
    assert options["recipe"]["name"] == "bootstrap" and options["plan"] == [["flow1", 4], ["dm1", 2]]
    assert options["inference"] == {"iterations": 0, "refine": False}


@pytest.mark.slow
def test_minutes_stop_training_when_the_cpu_budget_is_spent(shards, tmp_path, capsys):
    """A 1.2-CPU-second budget stops a 100,000-step plan early with a checkpoint, the plan
    printed first; a rerun resumes with nothing left to spend; without --steps (3 seconds)
    the plan is the steps that fit the budget."""
    steady = ["--threads", "1", "--log-every", "1"]
    budget = ["--minutes", "0.02", "--steps", "100000", *steady]
    _train(shards, tmp_path / "R", *budget)
    printed = capsys.readouterr().err
    assert "plan: recipe bootstrap" in printed and re.search(r"flow1 +65,217 steps, lr 0.001", printed)
    state = torch.load(tmp_path / "R" / "last.pt", weights_only=False)
    assert 0 < state["step"] < 100_000 and state["budget_used_s"] >= 1.2
    rows = runlog.read(tmp_path / "R" / "train.csv")[1]
    assert int(rows[-1]["step"]) == state["step"] and float(rows[-1]["minutes"]) >= 0.02
    _train_command(shards, tmp_path / "R", *budget)
    assert torch.load(tmp_path / "R" / "last.pt", weights_only=False)["step"] == state["step"]

    _train(shards, tmp_path / "F", "--minutes", "0.05", *steady)  # room for the measurement of the cost per step
    options = json.loads((tmp_path / "F" / "run.json").read_text())
    fit = int(re.search(r"fit ([\d,]+) steps", options["why"])[1].replace(",", ""))
    assert sum(n for _, n in options["plan"]) == fit and [s for s, _ in options["plan"]] == ["flow1", "dm1"]
    assert set(options["cost"]) == {"flow1", "dm1"} and "budget spent" in capsys.readouterr().err
