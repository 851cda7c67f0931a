"""Hugging Face ``datasets`` (its own ``webdataset`` builder) loads the shards: one writer's
pairs and N-view samples as they are, and with :func:`demon_data.shards.huggingface.features`
any set, a mixture included, each row holding every member and ``meta.json`` key this
project's reader reads."""

import json

import numpy as np
import pytest

from conftest import run_cli
from demon_data import codecs
from demon_data.shards.huggingface import load_dataset
from demon_data.shards.reader import iter_samples, raw_dataset, resolve_shards

datasets = pytest.importorskip("datasets", reason="Hugging Face datasets: pip install 'demon-data[stores]'")


@pytest.fixture(scope="module")
def views3(tmp_path_factory):
    out = tmp_path_factory.mktemp("hf") / "views3"
    assert run_cli("synth", "--n", 4, "--views", 3, "--size", "64x48", "--seed", 5, "--out", out, "--workers", 0,
                   "--quiet") == 0
    return out


def load(files, cache):
    return datasets.load_dataset("webdataset", data_files={"train": files}, split="train", cache_dir=str(cache))


def assert_rows_are_the_samples(rows, sets):
    samples = [sample for spec in sets for sample in iter_samples(spec)]
    assert [row["__key__"] for row in rows] == [sample.key for sample in samples]
    for row, sample in zip(rows, samples):
        assert row["meta.json"]["frames"] == list(sample.frames)
        for number, view in enumerate(sample.views, 1):
            assert np.array_equal(np.asarray(row[f"image{number}.png"].convert("RGB")), view.image)
            stored = row.get(f"depth{number}.exr")
            assert (stored is not None) == (view.depth is not None)
            if stored is not None:
                assert np.array_equal(codecs.decode_depth(stored), view.depth)
        views = len(sample.views)
        assert all(row.get(f"image{number}.png") is None for number in range(views + 1, 4))


def test_pair_shards_load_as_they_are(tiny_synth, tmp_path):
    rows = load(resolve_shards(tiny_synth), tmp_path)
    assert len(rows) == 8
    assert_rows_are_the_samples(rows, [tiny_synth])
    assert np.allclose(rows[0]["meta.json"]["K"], next(iter_samples(tiny_synth)).views[0].K)


def test_n_view_shards_load_as_they_are(views3, tmp_path):
    assert_rows_are_the_samples(load(resolve_shards(views3), tmp_path), [views3])


def pruned(value):
    """``value`` without None entries at any depth (a key a sample lacks reads as None)."""
    if isinstance(value, dict):
        return {key: pruned(item) for key, item in value.items() if item is not None}
    return [pruned(item) for item in value] if isinstance(value, list) else value


def test_a_mixture_loses_what_its_first_samples_lack_unless_given_the_sets_features(tiny_synth, views3, tmp_path):
    mixture = resolve_shards(views3) + resolve_shards(tiny_synth)
    inferred = load(mixture, tmp_path / "inferred")
    assert "depth2.exr" not in inferred.column_names  # the builder's own inference: the pairs' depth2 dropped
    rows = load_dataset(mixture, cache_dir=str(tmp_path / "declared"))
    assert {"depth2.exr", "normals1.exr", "image3.png"} <= set(rows.column_names)
    assert_rows_are_the_samples(rows, [views3, tiny_synth])
    stored = [json.loads(record["meta.json"]) for record in raw_dataset(mixture)]
    assert [pruned(row["meta.json"]) for row in rows] == [pruned(meta) for meta in stored]
    for row, sample in zip(rows, [sample for spec in (views3, tiny_synth) for sample in iter_samples(spec)]):
        if sample.key_view.normals is not None:
            assert np.array_equal(codecs.decode_exr(row["normals1.exr"])["X"], sample.key_view.normals[..., 0])
