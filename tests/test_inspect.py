"""The inspection commands, and verify against each kind of bad input."""

import json
import shutil

import numpy as np
import pytest
import trimesh
from PIL import Image

from demon_data.cli import build_parser
from demon_data.codecs import encode_json
from demon_data.hashing import sha256_of
from demon_data.shards.manifest import write_json_atomically
from demon_data.shards.reader import iter_pair_samples
from demon_data.shards.writer import write_shard
from conftest import run_cli


def test_help_lists_the_foundation_commands(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--help"])
    text = capsys.readouterr().out
    for command in ("synth", "verify", "stats", "preview", "export-ply", "merge"):
        assert command in text


def test_verify_passes_on_synth_output(tiny_synth, capsys):
    assert run_cli("verify", tiny_synth, "--quiet") == 0
    assert "OK: 8 samples in 4 shards" in capsys.readouterr().out


def test_stats_reports_the_table1_angles(tiny_synth, tmp_path):
    out = tmp_path / "stats.json"
    assert run_cli("stats", tiny_synth, "--out", out, "--quiet") == 0
    stats = json.loads(out.read_text())
    assert stats["samples"] == 8
    rotation = stats["statistics"]["rotation_deg"]
    samples = list(iter_pair_samples(str(tiny_synth)))
    from demon_data.geometry import np as gn
    angles = [np.degrees(gn.rotation_angle(s.motion().R)) for s in samples]
    assert rotation["mean"] == pytest.approx(np.mean(angles))
    assert 0 < stats["statistics"]["triangulation_deg"]["mean"] < 30
    assert out.with_suffix(".png").stat().st_size > 1000


def test_preview_writes_a_sheet_of_six_columns(tiny_synth, tmp_path):
    out = tmp_path / "sheet.png"
    assert run_cli("preview", tiny_synth, "--out", out, "--n", 3) == 0
    width, height = Image.open(out).size
    assert (width, height) == (6 * 64 + 5 * 4, 3 * 48 + 2 * 4)


def test_export_ply_writes_view1_points(tiny_synth, tmp_path):
    sample = next(iter_pair_samples(str(tiny_synth)))
    out = tmp_path / "cloud.ply"
    assert run_cli("export-ply", tiny_synth, sample.key, "--out", out) == 0
    cloud = trimesh.load(out)
    finite = np.isfinite(sample.views[0].depth) & (sample.views[0].depth > 0)
    assert len(cloud.vertices) == finite.sum()
    assert np.allclose(cloud.vertices[:, 2], sample.views[0].depth[finite], rtol=1e-6)
    assert run_cli("export-ply", tiny_synth, "no-such-key", "--out", out) == 2


@pytest.fixture
def copy_of(tiny_synth, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(tiny_synth, out)
    return out


def _rewrite_first_shard(directory, change):
    """Rewrite shard 0 with ``change(records)`` and update the manifest to match (valid hashes)."""
    import tarfile

    path = directory / "synth-train-000000.tar"
    records, record = [], {}
    with tarfile.open(path) as archive:
        for member in archive:
            key, _, extension = member.name.partition(".")
            if record and record["__key__"] != key:
                records.append(record)
                record = {}
            record["__key__"] = key
            record[extension] = archive.extractfile(member).read()
    records.append(record)
    info = write_shard(path, change(records))
    manifest = json.loads((directory / "manifest.json").read_text())
    manifest["shards"][0].update(info)
    write_json_atomically(directory / "manifest.json", manifest)


def _expect_problem(directory, capsys, text):
    assert run_cli("verify", directory, "--quiet") == 1
    err = capsys.readouterr().err
    assert text in err, err
    assert "synth-train-000000.tar" in err


def test_verify_names_a_truncated_tar(copy_of, capsys):
    path = copy_of / "synth-train-000000.tar"
    path.write_bytes(path.read_bytes()[:5000])
    _expect_problem(copy_of, capsys, "bytes, manifest says")


def test_verify_names_a_flipped_byte(copy_of, capsys):
    path = copy_of / "synth-train-000000.tar"
    data = bytearray(path.read_bytes())
    data[3000] ^= 0xFF
    path.write_bytes(bytes(data))
    _expect_problem(copy_of, capsys, "sha256 differs")


def test_verify_names_a_sample_without_depth(copy_of, capsys):
    _rewrite_first_shard(copy_of, lambda records: [{k: v for k, v in r.items() if k != "depth1.exr"} for r in records])
    _expect_problem(copy_of, capsys, "missing depth1.exr")


def test_verify_names_nan_in_k(copy_of, capsys):
    def poison(records):
        meta = json.loads(records[0]["meta.json"])
        meta["K"][0][0] = float("nan")
        records[0]["meta.json"] = json.dumps(meta).encode()  # NaN is what a broken writer would emit
        return records

    _rewrite_first_shard(copy_of, poison)
    _expect_problem(copy_of, capsys, "K is not finite")


def test_verify_names_a_non_rotation(copy_of, capsys):
    def skew(records):
        meta = json.loads(records[1]["meta.json"])
        meta["R"][0][0] = 1.5
        records[1]["meta.json"] = encode_json(meta)
        return records

    _rewrite_first_shard(copy_of, skew)
    _expect_problem(copy_of, capsys, "R is not a rotation")


def test_missing_and_empty_directories_are_one_line_errors(tmp_path, capsys):
    assert run_cli("verify", tmp_path / "nowhere") == 2
    assert "nowhere: no such file or directory" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert run_cli("verify", tmp_path / "empty") == 2
    err = capsys.readouterr().err.strip()
    assert "no manifest" in err and len(err.splitlines()) == 1


def test_verify_leaves_the_files_untouched(copy_of):
    before = {p.name: sha256_of(p) for p in copy_of.iterdir()}
    path = copy_of / "synth-train-000001.tar"
    path.write_bytes(path.read_bytes()[:3000])
    before[path.name] = sha256_of(path)
    run_cli("verify", copy_of, "--quiet")
    assert {p.name: sha256_of(p) for p in copy_of.iterdir()} == before
