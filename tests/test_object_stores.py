"""Sets on an object store, read by URL: against a real S3 API (moto's server, started here on
the loopback address), through the same readers, checks and trainer stream as files on disk,
and compared with the plain ``webdataset`` library reading the local copy."""

import importlib.util
import json
import os
from pathlib import Path

import pytest

from conftest import run_cli

moto_server = pytest.importorskip("moto.server", reason="the S3 server of the tests: pip install 'moto[server]'")
pytest.importorskip("s3fs", reason="S3 through fsspec: pip install s3fs")

import fsspec  # noqa: E402
import webdataset as wds  # noqa: E402

from demon_data.errors import InputError  # noqa: E402
from demon_data.shards import reader  # noqa: E402

SECRET = "not-a-real-secret-7f3a"


@pytest.fixture(scope="module")
def s3(tiny_synth):
    """A local S3 server with the tiny synth set under ``s3://sets/tiny/``, a copy with one
    shard's bytes changed (same size) under ``corrupt/`` and one with a shard cut short under
    ``truncated/``; the usual AWS variables point the clients at it."""
    server = moto_server.ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    with pytest.MonkeyPatch.context() as env:
        for name, value in dict(AWS_ACCESS_KEY_ID="testing", AWS_SECRET_ACCESS_KEY=SECRET,
                                AWS_DEFAULT_REGION="us-east-1", AWS_ENDPOINT_URL=f"http://{host}:{port}").items():
            env.setenv(name, value)
        fs = fsspec.filesystem("s3", skip_instance_cache=True)
        fs.mkdir("sets")
        files = sorted(Path(tiny_synth).iterdir())
        for folder in ("tiny", "corrupt", "truncated"):
            for file in files:
                fs.pipe(f"sets/{folder}/{file.name}", file.read_bytes())
        shard = next(file for file in files if file.suffix == ".tar")
        data = bytearray(shard.read_bytes())
        data[len(data) // 2] ^= 0xFF
        fs.pipe(f"sets/corrupt/{shard.name}", bytes(data))
        fs.pipe(f"sets/truncated/{shard.name}", bytes(data[: len(data) // 2]))
        yield {"url": "s3://sets/tiny", "local": Path(tiny_synth), "shard": shard.name}
    server.stop()


def members(dataset):
    """Every record's members as bytes, with its key and the URL it came from."""
    return [{name: value for name, value in record.items() if name != "__local_path__"} for record in dataset]


@pytest.mark.slow
def test_a_set_on_s3_reads_as_the_same_samples_and_verifies(s3, capsys):
    assert run_cli("verify", s3["url"], "--quiet") == 0
    assert "OK: 8 samples in 4 shards, 0 problems" in capsys.readouterr().out
    assert [sample.key for sample in reader.iter_samples(s3["url"])] == \
        [sample.key for sample in reader.iter_samples(s3["local"])]
    remote = members(wds.WebDataset(reader.resolve_shards(s3["url"]), shardshuffle=False))
    assert [record.pop("__url__").rsplit("/", 1)[0] for record in remote] == ["s3://sets/tiny"] * 8
    local = members(wds.WebDataset(reader.resolve_shards(s3["local"]), shardshuffle=False))
    assert {record.pop("__url__").rsplit("/", 1)[0] for record in local} == {str(s3["local"])}
    assert remote == local  # every member's bytes, in the same order


def test_a_glob_and_a_brace_pattern_on_s3_name_the_manifests_shards(s3):
    listed = reader.resolve_shards(s3["url"])
    assert reader.resolve_shards(s3["url"] + "/*.tar") == listed
    assert reader.resolve_shards(s3["url"] + "/synth-train-{000000..000003}.tar") == listed
    with pytest.raises(InputError, match=r"s3://sets/tiny/\*\.png: names no shards"):
        reader.resolve_shards(s3["url"] + "/*.png")


@pytest.mark.slow
def test_stats_preview_card_index_and_the_trainer_stream_read_s3(s3, tmp_path, capsys):
    from demon_model.data import TrainStream, shard_sets

    assert run_cli("stats", s3["url"], "--out", tmp_path / "stats") == 0
    assert run_cli("preview", s3["url"], "--out", tmp_path / "sheet.png", "--n", 2) == 0
    assert run_cli("card", s3["url"], "--out", tmp_path / "card.md", "--quiet") == 0
    assert run_cli("card", s3["local"], "--out", tmp_path / "local-card.md", "--quiet") == 0
    assert run_cli("index", s3["url"], "--out", tmp_path / "pairs.jsonl", "--quiet") == 0
    assert run_cli("index", s3["local"], "--out", tmp_path / "local-pairs.jsonl", "--quiet") == 0
    lines = [json.loads(line) for line in (tmp_path / "pairs.jsonl").read_text().splitlines()]
    local = [json.loads(line) for line in (tmp_path / "local-pairs.jsonl").read_text().splitlines()]
    assert [(line["key"], line["content_sha256"]) for line in lines] == \
        [(line["key"], line["content_sha256"]) for line in local] and len(lines) == 8
    assert (tmp_path / "sheet.png").stat().st_size > 0
    batch = next(iter(TrainStream(shard_sets([[s3["url"]]]), batch_size=2, size=(64, 64), augmentation=False)))
    assert batch["image1"].shape[0] == 2
    assert SECRET not in capsys.readouterr().out


def test_a_changed_or_cut_shard_on_s3_is_named_and_never_read(s3, capsys):
    for folder, problem in (("corrupt", "sha256 differs from the manifest"), ("truncated", "truncated")):
        url = f"s3://sets/{folder}"
        assert run_cli("verify", url, "--quiet") == 1
        output = capsys.readouterr()
        assert f"{url}/{s3['shard']}" in output.err and problem in output.err
        with pytest.raises(InputError, match=f"{url}/{s3['shard']}: .*{problem}"):
            list(reader.iter_samples(url))
        assert SECRET not in output.out + output.err


def test_a_missing_object_or_bucket_is_one_line_naming_it(s3, capsys):
    assert run_cli("verify", "s3://sets/tiny/synth-train-{000000..000007}.tar", "--quiet") == 2
    assert capsys.readouterr().err == ("demon-data: error: s3://sets/tiny/synth-train-000004.tar: "
                                       "not listed in s3://sets/tiny/manifest.json\n")
    with pytest.raises(InputError, match=r"^s3://sets/elsewhere/synth-train-000000.tar: no such object$"):
        list(reader.iter_samples("s3://sets/elsewhere/synth-train-000000.tar"))
    assert run_cli("stats", "s3://no-such-bucket/set", "--out", os.devnull) == 2
    error = capsys.readouterr().err
    assert error.startswith("demon-data: error: s3://no-such-bucket/set/manifest.json") and error.count("\n") == 1


def test_a_protocol_whose_package_is_missing_says_which(capsys):
    if importlib.util.find_spec("gcsfs") is not None:
        pytest.skip("gcsfs is installed here")
    assert run_cli("verify", "gs://bucket/set", "--quiet") == 2
    error = capsys.readouterr().err
    assert error.startswith("demon-data: error: gs://bucket/set/manifest.json: ") and "gcsfs" in error
