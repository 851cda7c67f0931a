"""The sample format and shards: bit-exact round trips, plain webdataset, atomic writes."""

import io
import json
import tarfile

import numpy as np
import webdataset as wds
from PIL import Image

from demon_data.sample import sanitize_key
from demon_data.shards.reader import iter_pair_samples, pair_dataset, resolve_shards
from demon_data.shards.writer import write_shard
from pair_samples import pair_fields, pair_sample


def _sample(rng, scene="loc/seq.1", frames=("0001-123.45", "0002-124.5")):
    depth = rng.uniform(0.5, 9, (12, 16)).astype(np.float32)
    depth[0, :3] = np.inf
    depth[1, :2] = 0
    return pair_sample(
        image1=rng.integers(0, 256, (12, 16, 3), dtype=np.uint8),
        image2=rng.integers(0, 256, (12, 16, 3), dtype=np.uint8),
        depth1=depth,
        K=np.array([[14.0, 0, 8], [0, 14.0, 6], [0, 0, 1]]),
        R=np.eye(3),
        t=np.array([0.1, -0.2, 0.3]),
        source="sun3d",
        scene=scene,
        frames=frames,
        normals1=rng.normal(size=(12, 16, 3)).astype(np.float32),
        scores={"photo_consistency": 0.05},
    )


def test_keys_are_sanitised_and_names_kept_in_meta():
    sample = _sample(np.random.default_rng(0))
    assert sample.key == "sun3d-loc_seq_1-0001-123_45-0002-124_5"
    assert sanitize_key(sample.key) == sample.key
    assert sample.meta()["scene"] == "loc/seq.1" and sample.meta()["frames"] == ["0001-123.45", "0002-124.5"]


def test_shard_round_trip_is_bit_exact(tmp_path):
    rng = np.random.default_rng(1)
    samples = [_sample(rng, frames=(str(i), str(i + 1))) for i in range(3)]
    info = write_shard(tmp_path / "x-train-000000.tar", [s.encode() for s in samples])
    assert info["samples"] == 3 and not list(tmp_path.glob("*.part"))
    back = list(iter_pair_samples(str(tmp_path / "x-train-000000.tar")))
    for original, decoded in zip(samples, back, strict=True):
        assert decoded.key == original.key
        for name in ("image1", "image2", "depth1", "normals1", "K", "R", "t"):
            a, b = pair_fields(original)[name], pair_fields(decoded)[name]
            assert np.array_equal(a, b) and np.asarray(b).dtype == np.asarray(a).dtype, name
        assert decoded.scores == original.scores and decoded.frames == original.frames


def test_the_plain_webdataset_library_reads_our_shards(tmp_path):
    rng = np.random.default_rng(2)
    sample = _sample(rng)
    write_shard(tmp_path / "x-train-000000.tar", [sample.encode()])
    records = list(wds.WebDataset(str(tmp_path / "x-train-000000.tar"), shardshuffle=False))
    assert len(records) == 1
    record = records[0]
    assert record["__key__"] == sample.key
    assert set(record) >= {"image1.png", "image2.png", "depth1.exr", "normals1.exr", "meta.json"}
    assert np.array_equal(np.asarray(Image.open(io.BytesIO(record["image1.png"]))), sample.views[0].image)
    assert json.loads(record["meta.json"])["t"] == [0.1, -0.2, 0.3]
    decoded = next(iter(pair_dataset(str(tmp_path / "x-train-000000.tar"))))
    assert decoded["depth1.exr"].dtype == np.float32 and np.array_equal(decoded["depth1.exr"], sample.views[0].depth)


def test_same_records_give_identical_bytes_with_fixed_tar_metadata(tmp_path):
    records = [_sample(np.random.default_rng(3)).encode()]
    write_shard(tmp_path / "a.tar", records)
    write_shard(tmp_path / "b.tar", records)
    assert (tmp_path / "a.tar").read_bytes() == (tmp_path / "b.tar").read_bytes()
    with tarfile.open(tmp_path / "a.tar") as archive:
        members = archive.getmembers()
    assert [m.name.split(".", 1)[1] for m in members] == sorted(m.name.split(".", 1)[1] for m in members)
    assert all(m.mtime == 0 and m.uname == "demon" for m in members)


def test_long_keys_survive_the_tar_format(tmp_path):
    sample = _sample(np.random.default_rng(4), scene="a" * 150)
    write_shard(tmp_path / "x.tar", [sample.encode()])
    assert next(iter_pair_samples(str(tmp_path / "x.tar"))).scene == "a" * 150


def test_specs_directory_brace_and_glob_resolve_to_the_same_shards(tiny_synth):
    from_manifest = resolve_shards(str(tiny_synth))
    assert len(from_manifest) == 4
    assert resolve_shards(str(tiny_synth / "synth-train-{000000..000003}.tar")) == from_manifest
    assert resolve_shards(str(tiny_synth / "*.tar")) == from_manifest
