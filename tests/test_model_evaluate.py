"""evaluate on predictions folders: any method's maps, the checkpoint's saved ones, bad folders.
Scoring runs in this process (``evaluate.main``, what ``python -m demon_model.evaluate`` runs);
the errors a user meets run as the command would, in a process of its own (``tests/forked.py``)."""

import json

import numpy as np
import pytest

from conftest import run_cli
from forked import run_forked_command
from demon_data.shards import reader
from demon_model import evaluate, train

EVAL = ["--size", "128x96"]


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "D"
    assert run_cli("synth", "--n", 4, "--size", "128x96", "--out", out, "--workers", 0, "--quiet") == 0
    return str(out)


def _write_scaled(shards, folder, factor, method_json=True):
    """Every sample's true depth times ``factor``, exact motion, in the ground truth's unit."""
    folder.mkdir()
    if method_json:
        (folder / "method.json").write_text(json.dumps({"method": "scaled", "kind": "depth", "depth_unit": "gt"}))
    keys = []
    for sample in reader.iter_pair_samples(shards):
        np.save(folder / f"{sample.key}.npy", (sample.views[0].depth * factor).astype(np.float32))
        (folder / f"{sample.key}.json").write_text(json.dumps({"R": np.asarray(sample.motion().R).tolist(),
                                                               "t": np.asarray(sample.motion().t).tolist()}))
        keys.append(sample.key)
    return keys


def _evaluate(capsys, *args):
    """Evaluate in this process; what it printed (``out``, ``err``)."""
    capsys.readouterr()
    evaluate.main([*EVAL, *args])
    return capsys.readouterr()


def _command(*args):
    """Evaluate as the command a user types, in a process of its own forked from a clean one
    (:mod:`forked`), for the error it stops with: its exit status and standard error."""
    return run_forked_command(evaluate.main, [*EVAL, *args])


def test_a_known_depth_error_scores_as_computed_by_hand_under_every_protocol(shards, tmp_path, capsys):
    _write_scaled(shards, tmp_path / "P", 1.5)
    out = tmp_path / "m.json"
    _evaluate(capsys, "--predictions", str(tmp_path / "P"), "--shards", shards, "--references", "none", "--protocol",
              "all", "--metrics-json", str(out), "--csv", str(tmp_path / "e.csv"))
    m = json.loads(out.read_text())
    assert {"demon", "dpsnet", "robustmvd", "deepv2d", "by_source", "by_dataset"} <= set(m)
    demon, dpsnet, deepv2d = m["demon"]["scaled"], m["dpsnet"]["scaled"], m["deepv2d"]["scaled"]
    assert demon["l1_rel"] == pytest.approx(0.5) and demon["sc_inv"] == pytest.approx(0, abs=1e-6)
    assert demon["rot"] == pytest.approx(0, abs=1e-4) and demon["tran"] == pytest.approx(0, abs=1e-4)
    assert demon["epe"] is None and demon["pairs"] == 4 and demon["pixels"] > 0
    assert dpsnet["abs_rel"] == pytest.approx(0.5) and dpsnet["a1"] == 0 and dpsnet["a2"] == 1
    assert deepv2d["rel"] == pytest.approx(0, abs=1e-6) and deepv2d["trans_cm"] == pytest.approx(0, abs=1e-4)
    assert "median" in deepv2d["alignment"] and dpsnet["alignment"].startswith("none")
    assert m["by_source"]["synth"]["dpsnet"]["scaled"]["abs_rel"] == pytest.approx(0.5)
    header = (tmp_path / "e.csv").read_text().splitlines()[0].split(",")
    expected = {"demon.l1_inv", "dpsnet.abs_rel", "robustmvd.inliers103", "deepv2d.trans_cm", "dpsnet.pixels"}
    assert expected <= set(header)


@pytest.mark.slow
def test_a_missing_prediction_names_the_key_or_is_skipped_and_counted(shards, tmp_path, capsys):
    keys = _write_scaled(shards, tmp_path / "P", 1.0)
    (tmp_path / "P" / f"{keys[1]}.npy").unlink()
    failed = _command("--predictions", str(tmp_path / "P"), "--shards", shards, "--references", "none",
                      "--csv", str(tmp_path / "e.csv"))
    assert failed.returncode == 2 and keys[1] in failed.stderr and "Traceback" not in failed.stderr
    assert failed.stderr.strip().splitlines()[-1].startswith("error:")
    skipped = _evaluate(capsys, "--predictions", str(tmp_path / "P"), "--shards", shards, "--references", "none",
                        "--allow-missing", "--metrics-json", str(tmp_path / "m.json"), "--csv", str(tmp_path / "e.csv"))
    assert "skipped 1 samples" in skipped.err
    assert json.loads((tmp_path / "m.json").read_text())["demon"]["scaled"]["pairs"] == 3


@pytest.mark.slow
def test_a_misshapen_prediction_and_an_unsaid_kind_are_one_line_errors(shards, tmp_path, capsys):
    keys = _write_scaled(shards, tmp_path / "P", 1.0)
    np.save(tmp_path / "P" / f"{keys[0]}.npy", np.zeros((48, 64), np.float32))
    failed = _command("--predictions", str(tmp_path / "P"), "--shards", shards, "--references", "none")
    assert failed.returncode == 2 and keys[0] in failed.stderr and "Traceback" not in failed.stderr
    assert "(64, 48)" in failed.stderr and "(128, 96)" in failed.stderr
    _write_scaled(shards, tmp_path / "Q", 1.0, method_json=False)
    unsaid = _command("--predictions", str(tmp_path / "Q"), "--shards", shards, "--references", "none")
    assert unsaid.returncode == 2 and str(tmp_path / "Q") in unsaid.stderr and "--prediction-kind" in unsaid.stderr
    said = _evaluate(capsys, "--predictions", f"mine={tmp_path / 'Q'}", "--prediction-kind", "depth", "--depth-unit",
                     "gt", "--shards", shards, "--references", "none", "--csv", str(tmp_path / "e.csv"))
    assert "| mine |" in said.out


@pytest.mark.slow
def test_saved_checkpoint_predictions_reproduce_its_figures_exactly(shards, tmp_path, capsys):
    train.main(["--shards", shards, "--out", str(tmp_path / "R"), "--size", "128x96", "--batch-size", "2", "--width",
                "0.125", "--workers", "0", "--no-tensorboard", "--steps", "2"])
    ckpt = str(tmp_path / "R" / "last.pt")
    common = ["--shards", shards, "--protocol", "all", "--references", "none", "--csv", str(tmp_path / "e.csv")]
    _evaluate(capsys, "--checkpoint", ckpt, "--save-predictions", str(tmp_path / "P"), "--metrics-json",
              str(tmp_path / "a.json"), *common)
    _evaluate(capsys, "--predictions", str(tmp_path / "P"), "--metrics-json", str(tmp_path / "b.json"), *common)
    a, b = (json.loads((tmp_path / n).read_text()) for n in ("a.json", "b.json"))
    for protocol in ("demon", "dpsnet", "robustmvd", "deepv2d"):
        ours, saved = a[protocol]["DeMoN"], b[protocol]["DeMoN"]
        assert {k: v for k, v in ours.items() if k != "epe"} == {k: v for k, v in saved.items() if k != "epe"}
    assert a["demon"]["DeMoN"]["epe"] is not None and b["demon"]["DeMoN"]["epe"] is None


def test_references_are_rows_of_every_table_and_the_oracle_has_the_true_motion(shards, tmp_path, capsys):
    out = tmp_path / "m.json"
    done = _evaluate(capsys, "--shards", shards, "--references", "constant,oracle", "--protocol", "demon,deepv2d",
                     "--metrics-json", str(out), "--csv", str(tmp_path / "e.csv"))
    assert "| constant |" in done.out and "| Base-Oracle |" in done.out and "### deepv2d" in done.out
    m = json.loads(out.read_text())
    oracle = m["demon"]["Base-Oracle"]
    assert oracle["rot"] == pytest.approx(0, abs=1e-6) and oracle["tran"] == pytest.approx(0, abs=1e-4)
    assert 0 < oracle["pixels"] <= m["demon"]["constant"]["pixels"] and oracle["epe"] is None
    assert m["demon"]["constant"]["rot"] > 0 and m["deepv2d"]["Base-Oracle"]["trans_cm"] == pytest.approx(0, abs=1e-4)
