"""A shard written by the release before sample format 2 (`tests/data/format1-synth`: `demon-data
synth --n 2 --size 64x48 --seed 3 --pairs-per-scene 2`, format 1, stored as it was written) is read,
verified, previewed, summarised and trained on by today's code."""

import io
import json
import tarfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from conftest import run_cli
from demon_data.shards.reader import iter_pair_samples, iter_samples
from demon_model import train

OLD_SET = Path(__file__).parent / "data" / "format1-synth"


def _members() -> dict[str, dict[str, bytes]]:
    """The shard's members by key, read with tarfile alone."""
    records: dict[str, dict[str, bytes]] = {}
    with tarfile.open(OLD_SET / "synth-train-000000.tar") as tar:
        for info in tar.getmembers():
            key, member = info.name.split(".", 1)
            records.setdefault(key, {})[member] = tar.extractfile(info).read()
    return records


def test_the_old_shard_is_format_1():
    assert json.loads((OLD_SET / "manifest.json").read_text())["format"] == 1
    assert all(json.loads(record["meta.json"]).get("format", 1) == 1 and "views" not in json.loads(record["meta.json"])
               for record in _members().values())


def test_the_old_shard_reads_as_two_views_equal_to_its_members():
    members = _members()
    samples = list(iter_samples(str(OLD_SET)))
    assert sorted(sample.key for sample in samples) == sorted(members)
    for sample in samples:
        meta = json.loads(members[sample.key]["meta.json"])
        assert len(sample.views) == 2 and sample.keyview == 1
        for number, view in enumerate(sample.views, 1):
            image = np.asarray(Image.open(io.BytesIO(members[sample.key][f"image{number}.png"])).convert("RGB"))
            assert np.array_equal(view.image, image)
            assert np.allclose(view.K, meta["K"])
        pair = sample.pairs()[0]
        assert np.allclose(pair.motion().R, meta["R"], atol=1e-9) and np.allclose(pair.motion().t, meta["t"], atol=1e-9)
    pairs = {pair.key: pair for pair in iter_pair_samples(str(OLD_SET))}
    for sample in samples:
        assert np.array_equal(pairs[sample.key].views[0].depth, sample.key_view.depth)


def test_the_old_shard_verifies_previews_and_has_statistics(tmp_path):
    assert run_cli("verify", OLD_SET, "--quiet") == 0
    sheet = tmp_path / "sheet.png"
    assert run_cli("preview", OLD_SET, "--out", sheet, "--n", 2) == 0
    assert Image.open(sheet).size == (6 * 64 + 5 * 4, 2 * 48 + 4)
    assert run_cli("stats", OLD_SET, "--out", tmp_path / "stats.json", "--quiet") == 0
    assert "rotation_deg" in (tmp_path / "stats.json").read_text()


@pytest.mark.slow
def test_the_old_shard_trains(tmp_path):
    train.main(["--shards", str(OLD_SET), "--out", str(tmp_path / "run"), "--size", "64x64", "--batch-size", "2",
                "--width", "0.125", "--workers", "0", "--no-tensorboard", "--steps", "2", "--log-every", "1",
                "--stage", "joint"])
    assert (tmp_path / "run" / "last.pt").is_file()
