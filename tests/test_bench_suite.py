"""bench/read.py's layouts hold the same pairs, and bench/run.py's table and ratios."""

import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import load_bench, run_cli

BENCH = Path(__file__).resolve().parents[1] / "bench"


@pytest.fixture
def run_bench(capsys, monkeypatch):
    """``run_bench(name, *arguments)``: ``bench/<name>.py`` run as ``python bench/<name>.py
    arguments`` runs it (its ``__main__`` block, its folder first on the path), in this process:
    the interpreter's start-up is not what these tests check. Its exit status and output; the
    bench modules it imported are forgotten afterwards."""
    before = set(sys.modules)

    def run(name, *arguments) -> subprocess.CompletedProcess:
        script = BENCH / f"{name}.py"
        monkeypatch.setattr(sys, "argv", [str(script), *map(str, arguments)])
        monkeypatch.syspath_prepend(str(script.parent))
        try:
            runpy.run_path(str(script), run_name="__main__")
            status = 0
        except SystemExit as exit:
            status = exit.code
        out, err = capsys.readouterr()
        return subprocess.CompletedProcess(sys.argv, status, out, err)

    yield run
    for name in set(sys.modules) - before:
        if str(getattr(sys.modules[name], "__file__", None)).startswith(str(BENCH)):
            del sys.modules[name]


def test_h5_and_folder_baselines_read_back_the_shards_pairs(tmp_path):
    from demon_data.shards.reader import iter_pair_samples
    from demon_data.sources import demon_h5

    read = load_bench("read")
    assert run_cli("synth", "--n", 4, "--size", "64x48", "--pairs-per-scene", 2, "--out", tmp_path / "s",
                   "--workers", 0, "--quiet") == 0
    samples = list(iter_pair_samples(str(tmp_path / "s")))
    read.write_h5(samples, tmp_path / "scenes11_x.h5")
    read.write_folder(samples, tmp_path / "folder")
    folder_pairs = read.read_folder(tmp_path / "folder")
    assert len(read.read_shards(tmp_path / "s")) == len(read.read_h5(tmp_path / "scenes11_x.h5")) == \
        len(folder_pairs) == 4
    for sample, (images, depth, camera) in zip(samples, folder_pairs):
        np.testing.assert_array_equal(images[1], sample.views[1].image)
        np.testing.assert_array_equal(depth, sample.views[0].depth)
        np.testing.assert_array_equal(camera["K"], sample.views[0].K)
    with demon_h5.open_file(str(tmp_path / "scenes11_x.h5")) as h5:
        from_h5 = [s for g in demon_h5.list_groups(h5) for s in demon_h5.group_pairs(h5, "scenes11_x.h5", g)]
    for ours, theirs, folder in zip(samples, from_h5, sorted((tmp_path / "folder").iterdir())):
        np.testing.assert_array_equal(ours.views[0].image, theirs.views[0].image)  # lossless WebP
        np.testing.assert_allclose(ours.views[0].depth, theirs.views[0].depth, rtol=1e-3)  # float16
        np.testing.assert_array_equal(ours.views[0].depth, np.load(folder / "depth1.npy"))
        np.testing.assert_allclose(ours.motion().t, theirs.motion().t, atol=1e-9)


def test_table_ratios_favour_the_better_figure(capsys):
    run = load_bench("run")
    rows = [{"stage": "rate", "ours": 30.0, "baseline": 10.0},
            {"stage": "memory", "ours": 50.0, "baseline": 200.0, "higher_is_better": False},
            {"stage": "broken: no measure()", "error": True}]
    assert [run.ratio(row) for row in rows] == [3.0, 4.0, None]
    run.print_table(rows, markdown=True)
    lines = capsys.readouterr().out.splitlines()
    assert lines[2] == "| rate | 30 | 10 | 3.00x |" and lines[3] == "| memory | 50 | 200 | 4.00x |"
    assert lines[4] == "| broken: no measure() |  |  |  |"


def test_nyu_threshold_bench_explains_itself_with_help(run_bench):
    result = run_bench("nyu_threshold", "--help")
    assert result.returncode == 0 and result.stdout.startswith("usage: nyu_threshold.py"), result.stderr[-500:]
    assert "noise floor" in result.stdout and "--images" in result.stdout
    assert "threshold/floor" not in result.stdout  # --help measures nothing


def test_performance_table_is_regenerated_for_the_benchmarks_run_only():
    run = load_bench("run")
    page = "\n".join(["# Performance", run.TABLE_BEGIN, "| stage | ours | baseline | ratio | bench |",
                      "|---|---:|---:|---:|---|", "| rendering | 30 | 3 | 10.00x | bench/render.py |",
                      "| old synth | 2 | 1 | 2.00x | bench/synth.py |", "| loader | 9 | 3 | 3.00x | bench/train.py |",
                      run.TABLE_END, "text after"])
    rows = [{"stage": "synth, pairs/s", "ours": 12.0, "baseline": 1.5, "bench": "synth"},
            {"stage": "train: failed (no torch)", "error": True, "bench": "train"}]
    lines = run.update_page(page, rows).splitlines()
    assert lines[4:7] == ["| rendering | 30 | 3 | 10.00x | bench/render.py |",
                          "| synth, pairs/s | 12 | 1.5 | 8.00x | bench/synth.py |",
                          "| loader | 9 | 3 | 3.00x | bench/train.py |"]  # a failed benchmark keeps its rows
    assert lines[:4] == page.splitlines()[:4] and lines[7:] == [run.TABLE_END, "text after"]


def test_the_performance_page_holds_the_table_that_run_regenerates():
    run = load_bench("run")
    text = run.PAGE.read_text()
    assert run.PAGE.name == "performance.md" and run.TABLE_BEGIN in text and run.TABLE_END in text
    assert run.update_page(text, []) == text  # nothing measured: every row stays as it is


def test_bench_scripts_report_a_missing_input_in_one_line(tmp_path, run_bench):
    missing = tmp_path / "no-such-shards"
    for name, arguments in (("learn", ["--train", missing, "--val", missing, "--test", missing, "--real", missing,
                                       "--work", tmp_path / "new" / "work", "--out", tmp_path / "new" / "out"]),
                            ("read", ["--shards", missing])):
        result = run_bench(name, *arguments)
        assert result.returncode == 2, result.stderr[-500:]
        assert result.stderr.splitlines() == [f"{name}.py: error: {missing}: no such file or directory"]


@pytest.mark.parametrize("bench", ["scenes", "encode"])
def test_the_real_recording_benches_name_a_missing_recording_in_one_line(bench, tmp_path, run_bench):
    missing = tmp_path / "no-tum"
    result = run_bench(bench, "--root", missing)
    assert result.returncode == 2, result.stderr[-500:]
    assert result.stderr.splitlines() == [f"{bench}.py: error: {missing}: no recording in TUM's layout (a folder with "
                                          "rgb.txt) here; name one with --root"]


def test_the_block_bench_names_a_missing_scene_in_one_line(tmp_path, run_bench):
    missing = tmp_path / "no-scene.blend"
    result = run_bench("blocks", "--scene", missing)
    assert result.returncode == 2, result.stderr[-500:]
    assert result.stderr.splitlines() == [f"blocks.py: error: {missing}: no such .blend file; name one with --scene"]


def test_bench_scripts_report_a_bad_option_value_in_one_line(run_bench):
    result = run_bench("learn", "--minutes", "0")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.splitlines() == ["learn.py: error: argument --minutes: expected a number > 0, not '0' "
                                          "(see 'learn.py --help')"]


def test_the_filter_benchmark_and_its_studies_explain_themselves_with_help(capsys, monkeypatch):
    for name, option in (("filter", "--baseline-candidates"), ("studies/photo", "--videos"), ("studies/pose", "--real"),
                         ("studies/judge", "--real-report"), ("studies/generality", "--keyframes")):
        script = f"{Path(name).name}.py"
        monkeypatch.setattr(sys, "argv", [script, "--help"])
        with pytest.raises(SystemExit) as exit:
            load_bench(name).main()
        out = capsys.readouterr().out
        assert exit.value.code == 0 and out.startswith(f"usage: {script}") and option in out


def test_the_studies_report_a_missing_folder_or_a_bad_value_in_one_line(tmp_path, capsys, monkeypatch, run_bench):
    missing = tmp_path / "no-such-recording"
    result = run_bench("studies/judge", "--real-report", missing)
    assert result.returncode == 2
    assert result.stderr.splitlines() == [f"judge.py: error: {missing}: no such folder (--real-report)"]
    options = load_bench("studies/options")
    monkeypatch.setattr(sys, "argv", ["photo.py"])
    with pytest.raises(SystemExit) as exit:
        options.parse(options.study_parser("A study."), ["--videos", "0"])
    assert exit.value.code == 2 and capsys.readouterr().err.startswith("photo.py: error: argument --videos: ")


@pytest.mark.slow
def test_learn_writes_the_real_test_split_into_a_work_folder_it_creates(tmp_path, monkeypatch):
    from demon_data.errors import InputError

    learn = load_bench("learn")
    (tmp_path / "tum" / "empty-sequence").mkdir(parents=True)
    monkeypatch.setattr(learn, "REAL_ROOTS", [tmp_path / "tum"])
    data = tmp_path / "new" / "work" / "data"
    try:
        learn.make_real(data, "128x96")
    except InputError as error:  # a sequence without frames: filter-rgbd's own one line, not a traceback
        assert str(error).startswith("demon-data filter-rgbd: ")
    assert (data / "real-tum-sequences.txt").read_text() == "empty-sequence\n"


def test_realscenes_floor_area_is_the_union_of_the_camera_volumes_footprints():
    from demon_data.annotations.format import Annotation, Box

    realscenes = load_bench("realscenes")
    crossing = (Box((0, 0, 1.5), (2.0, 1.0, 0.6)), Box((0, 0, 1.0), (1.0, 2.0, 0.4)))  # a plus sign: 2 + 2 - 1
    annotation = Annotation("x.blend", None, 1.0, crossing, (Box((0, 0, 1), (1, 1, 1)),))
    assert abs(realscenes.floor_area(annotation, 1.0) - 3.0) < 0.05
    turned = Annotation("x.blend", None, 0.5, (Box((3, 1, 1), (2.0, 2.0, 1.0), yaw_deg=45.0),), crossing)
    assert abs(realscenes.floor_area(turned, 0.5) - 1.0) < 0.02  # 4 square units at half a metre each
    assert realscenes.main_rejection({"rejected: too close": 3, "rejected: pair given up": 1, "pairs": 2}) == \
        "too close 3 (75%)"
