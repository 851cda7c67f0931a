"""--codec choices: exact round trips for the lossless ones, bounded error for demon-h5-like, shards
any reader decodes (ours and plain webdataset), the codec in the manifest and the resume key."""

import json
import os
import tarfile
from pathlib import Path

import numpy as np
import pytest
import webdataset as wds

from conftest import run_cli
from demon_data import codecs
from demon_data.shards.reader import iter_pair_samples, resolve_shards
from demon_data.shards.writer import write_shard
from pair_samples import pair_fields
from realdata import TUM_SEQUENCE, needs_real_tum

LOSSLESS = [name for name, codec in codecs.CODECS.items() if codec.lossless]


def _round_trip(samples, codec: str, directory: Path) -> list:
    directory.mkdir()
    write_shard(directory / "x-000000.tar", [sample.encode(codec) for sample in samples])
    return list(iter_pair_samples(str(directory / "*.tar")))


def _special_depth(shape) -> np.ndarray:
    """Depth with every kind of value a sample holds: unknown, sky, near, far, sub-millimetre steps."""
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.3, 80.0, shape).astype(np.float32)
    depth[0, :5] = [0.0, np.inf, 1e-3, 9e4, np.float32(1.0) + np.float32(2 ** -20)]
    return depth


def test_every_codec_is_documented_and_the_default_is_lossless():
    assert codecs.CODECS[codecs.DEFAULT_CODEC].lossless
    assert {"png", "webp", "demon-h5-like"} <= set(codecs.CODECS) and "webp" in LOSSLESS
    assert not codecs.CODECS["demon-h5-like"].lossless
    assert all(codec.summary for codec in codecs.CODECS.values())


@pytest.mark.parametrize("codec", LOSSLESS)
def test_lossless_codecs_round_trip_every_member_bit_for_bit(tiny_synth, tmp_path, codec):
    samples = list(iter_pair_samples(str(tiny_synth)))
    samples[0].views[0].depth = _special_depth(samples[0].views[0].depth.shape)
    for ours, back in zip(samples, _round_trip(samples, codec, tmp_path / codec)):
        for name in ("image1", "image2", "depth1", "depth2", "normals1"):
            original, decoded = pair_fields(ours)[name], pair_fields(back)[name]
            assert decoded.dtype == original.dtype and decoded.shape == original.shape, name
            assert np.array_equal(decoded, original, equal_nan=True), f"{codec}: {name} changed"
        assert back.meta() == ours.meta()


def test_demon_h5_like_errors_are_bounded(tiny_synth, tmp_path):
    samples = list(iter_pair_samples(str(tiny_synth)))
    samples[0].views[0].depth = _special_depth(samples[0].views[0].depth.shape)
    for ours, back in zip(samples, _round_trip(samples, "demon-h5-like", tmp_path / "lossy")):
        for name in ("image1", "image2"):
            difference = pair_fields(back)[name].astype(float) - pair_fields(ours)[name]
            psnr = 10 * np.log10(255 ** 2 / np.mean(difference ** 2))
            assert psnr > 24, name  # WebP quality 90 on 64 x 48 textures (about 36 dB at 256 x 192: docs/shards.md)
        for name in ("depth1", "depth2"):
            original, decoded = pair_fields(ours)[name], pair_fields(back)[name]
            assert decoded.dtype == np.float32
            assert np.array_equal(np.isinf(decoded), np.isinf(original))  # sky stays sky
            assert np.array_equal(decoded == 0, original == 0)            # unknown stays unknown
            normal = np.isfinite(original) & (original >= 2 ** -14) & (original <= 65504)
            relative = np.abs(decoded[normal] - original[normal]) / original[normal]
            assert relative.max() <= 2 ** -11  # float16 rounding: half a unit in the last place
            far = np.isfinite(original) & (original > 65504)
            assert np.all(decoded[far] == 65504)  # clipped to float16's largest value, not turned into sky
        assert np.abs(back.views[0].normals - ours.views[0].normals).max() <= 2 ** -11
        assert back.meta() == ours.meta()  # K, motion, scores: exact in every codec


@needs_real_tum
def test_lossless_webp_is_exact_on_real_frames_and_depth(tmp_path):
    """Real images (noise, blur) and real Kinect depth (quantised to 1/5000 m, holes)."""
    from PIL import Image

    from pair_samples import pair_sample

    rgb = sorted((TUM_SEQUENCE / "rgb").glob("*.png"))[:2]
    depth = sorted((TUM_SEQUENCE / "depth").glob("*.png"))[:1]
    images = [np.asarray(Image.open(path).convert("RGB")) for path in rgb]
    metres = np.asarray(Image.open(depth[0])).astype(np.float32) / 5000
    sample = pair_sample(images[0], images[1], metres, np.eye(3), np.eye(3), np.zeros(3), "tum", "rpy", ("0", "1"))
    back = _round_trip([sample], "webp", tmp_path / "real")[0]
    assert np.array_equal(back.views[0].image, images[0]) and np.array_equal(back.views[1].image, images[1])
    assert np.array_equal(back.views[0].depth, metres) and (metres == 0).any()


def test_plain_webdataset_decodes_webp_members(tiny_synth, tmp_path):
    samples = list(iter_pair_samples(str(tiny_synth)))
    _round_trip(samples, "webp", tmp_path / "webp")
    records = list(wds.WebDataset(resolve_shards(str(tmp_path / "webp" / "*.tar")), shardshuffle=False).decode("rgb8"))
    assert [record["__key__"] for record in records] == [sample.key for sample in samples]
    for record, sample in zip(records, samples):
        assert np.array_equal(record["image1.webp"], sample.views[0].image)
        assert np.array_equal(record["image2.webp"], sample.views[1].image)
        assert record["meta.json"] == json.loads(json.dumps(sample.meta()))


def test_the_manifest_records_the_codec_and_a_rerun_with_another_codec_is_refused(tmp_path, capsys):
    argv = ["synth", "--n", 4, "--size", "64x48", "--pairs-per-scene", 2, "--samples-per-shard", 2, "--workers", 0,
            "--quiet", "--seed", 3]
    assert run_cli(*argv, "--codec", "webp", "--out", tmp_path / "a") == 0
    assert run_cli(*argv, "--codec", "webp", "--out", tmp_path / "b") == 0
    manifest = json.loads((tmp_path / "a" / "manifest.json").read_text())
    assert manifest["codec"] == "webp" and manifest["job"]["params"]["codec"] == "webp"
    with tarfile.open(next((tmp_path / "a").glob("*.tar"))) as tar:
        extensions = sorted({name.split(".", 1)[1] for name in tar.getnames()})
    assert extensions == ["depth1.exr", "image1.webp", "image2.webp", "meta.json"]
    shards = sorted((tmp_path / "a").glob("*.tar"))
    assert [path.read_bytes() for path in shards] == [(tmp_path / "b" / path.name).read_bytes() for path in shards]
    assert run_cli("verify", tmp_path / "a", "--quiet") == 0
    (tmp_path / "a" / "manifest.json").write_text(json.dumps({**manifest, "codec": "png"}))
    capsys.readouterr()
    assert run_cli("verify", tmp_path / "a", "--quiet") == 1
    assert "image1, image2 not stored as .png, as the manifest's codec png says" in capsys.readouterr().err
    (tmp_path / "a" / "manifest.json").write_text(json.dumps(manifest))
    assert run_cli(*argv, "--out", tmp_path / "a") == 2  # the default codec: other bytes, so another job
    assert "different job" in capsys.readouterr().err
    assert run_cli(*argv, "--out", tmp_path / "default") == 0
    default = json.loads((tmp_path / "default" / "manifest.json").read_text())
    assert default["codec"] == "png" and "codec" not in default["job"]["params"]  # older directories still resume


@pytest.fixture(scope="module")
def writer_inputs(tmp_path_factory):
    from faults import make_inputs

    return make_inputs(tmp_path_factory.mktemp("inputs"))


@pytest.mark.slow
@pytest.mark.parametrize("writer", ["filter-sun3d", "filter-rgbd", "import-h5"])
def test_every_kind_of_writer_stores_with_the_chosen_codec(writer_inputs, tmp_path, writer):
    """The codec reaches each writer's work units (synth: above), and its samples decode."""
    from faults import SMALL

    source = {"filter-sun3d": ["--root", writer_inputs / "sun3d", "--stride", 3, "--window", 8],
              "filter-rgbd": ["--root", writer_inputs / "tum", "--stride", 3, "--window", 8],
              "import-h5": [writer_inputs / "sun3d_train.h5"]}[writer]
    out = tmp_path / "out"
    assert run_cli(writer, *source, "--size", "64x48", "--codec", "demon-h5-like", "--out", out, *SMALL) == 0
    members = set()
    for shard in sorted(out.glob("*.tar")):
        with tarfile.open(shard) as tar:
            members |= {name.split(".", 1)[1] for name in tar.getnames()}
    assert {"image1.webp", "image2.webp", "depth1.exr"} <= members and "image1.png" not in members
    assert json.loads((out / "manifest.json").read_text())["codec"] == "demon-h5-like"
    assert run_cli("verify", out, "--quiet") == 0


def test_corrupt_exr_bytes_are_one_value_error_and_the_terminal_stays_as_it_was(capfd):
    depth = np.random.default_rng(0).random((48, 64), dtype=np.float32)
    data = codecs.encode_depth(depth)
    stderr_before = os.fstat(2).st_ino
    for broken, reason in ((data[: len(data) // 2], "EXR_ERR_BAD_CHUNK_LEADER"), (data[:300], "corrupt EXR"),
                           (b"not an exr at all", "not an EXR file")):
        with pytest.raises(ValueError, match=reason):
            codecs.decode_depth(broken)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    assert os.fstat(2).st_ino == stderr_before  # file descriptor 2 points where it did
    np.testing.assert_array_equal(codecs.decode_depth(data), depth)  # and good bytes still decode exactly


@pytest.mark.parametrize("name", sorted(codecs.CODECS))
def test_a_repeated_encoding_gives_a_fresh_encodings_bytes_and_follows_the_arrays_content(name):
    """The codecs' memory of recent encodings (a reference frame stored with each partner)
    answers by content: the same array gives a fresh encoding's bytes, a changed one is encoded again."""
    codec = codecs.CODECS[name]
    rng = np.random.default_rng(3)
    image = rng.integers(0, 256, (12, 16, 3), dtype=np.uint8)
    depth = rng.uniform(0.5, 4.0, (12, 16)).astype(np.float32)
    remembered = [codec.encode_image(image), codec.encode_exr({"Z": depth}, codec.depth_compression)]
    again = [codec.encode_image(image.copy()), codec.encode_exr({"Z": depth.copy()}, codec.depth_compression)]
    image[:6] = 255 - image[:6]
    depth[:6] += 1
    changed = [codec.encode_image(image), codec.encode_exr({"Z": depth}, codec.depth_compression),
               codec.encode_exr({"Y": depth}, codec.depth_compression)]
    with codecs._RECENT.off():
        fresh = [codec.encode_image(image), codec.encode_exr({"Z": depth}, codec.depth_compression),
                 codec.encode_exr({"Y": depth}, codec.depth_compression)]
    assert again == remembered
    assert changed == fresh
    assert changed[0] != remembered[0] and changed[1] != remembered[1]
    assert codecs.decode_exr(changed[2])["Y"][0, 0] == pytest.approx(depth[0, 0], rel=1e-3)  # float16 too
