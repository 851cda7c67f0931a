"""Remote shards: verify, stats, preview, card, check-splits, the trainer and the plain
webdataset recipe read a set from an http:// folder (a real server on 127.0.0.1) and from
pipe: commands as from the folder; a connection dropped mid-shard is resumed; a corrupted or
truncated shard is named by its URL and never used."""

import json
import shutil

import numpy as np
import pytest
import webdataset as wds

from conftest import run_cli
from forked import run_forked_command
from demon_data.errors import InputError
from demon_data.shards import remote
from demon_data.shards.reader import decode_member, iter_pair_samples, resolve_shards
from demon_model import runlog, train
from pair_samples import pair_fields
from remote_server import no_backoff, serve, synth_set  # noqa: F401  (fixtures)


def samples(spec):
    return {sample.key: sample for sample in iter_pair_samples(spec)}


def assert_same(first, second):
    assert sorted(first) == sorted(second) and first
    for key in first:
        for name in ("image1", "image2", "depth1", "K", "R", "t"):
            np.testing.assert_array_equal(pair_fields(first[key])[name], pair_fields(second[key])[name])


@pytest.mark.slow
def test_readers_take_a_folder_url_and_give_what_the_folder_gives(synth_set, serve, tmp_path, capsys):
    url = serve(synth_set.parent) + "set/"
    assert_same(samples(str(synth_set)), samples(url))
    assert run_cli("verify", synth_set, "--quiet") == 0
    local = capsys.readouterr().out
    assert run_cli("verify", url, "--quiet") == 0 and capsys.readouterr().out == local
    assert run_cli("stats", url, "--out", tmp_path / "remote.json", "--quiet") == 0
    assert run_cli("stats", synth_set, "--out", tmp_path / "local.json", "--quiet") == 0
    assert json.loads((tmp_path / "remote.json").read_text()) == json.loads((tmp_path / "local.json").read_text())
    assert run_cli("preview", url, "--out", tmp_path / "sheet.png", "--n", 2) == 0
    assert run_cli("card", url, "--out", tmp_path / "card" / "DATASET.md", "--quiet") == 0
    card = json.loads((tmp_path / "card" / "DATASET.json").read_text())
    assert card["sets"][0]["samples"] == 8 and card["sets"][0]["set"] == "set"
    assert run_cli("check-splits", url, synth_set, "--quiet") == 1
    assert run_cli("index", url, "--out", tmp_path / "remote.jsonl", "--quiet") == 0
    assert run_cli("index", synth_set, "--out", tmp_path / "local.jsonl", "--quiet") == 0
    assert (tmp_path / "remote.jsonl").read_text() == (tmp_path / "local.jsonl").read_text()


def test_the_plain_webdataset_recipe_and_pipe_commands_read_remote_shards(synth_set, serve):
    url = serve(synth_set.parent) + "set/"
    keys = [record["__key__"] for record in
            wds.WebDataset(resolve_shards(url), shardshuffle=False).decode(decode_member)]
    assert sorted(keys) == sorted(samples(str(synth_set)))
    first = sorted(synth_set.glob("*.tar"))[0]
    piped = samples(f"pipe:cat {first}")
    assert sorted(piped) == sorted(key for key in samples(str(first)))


def test_a_connection_dropped_mid_shard_is_resumed(synth_set, serve, capsys):
    names = [path.name for path in sorted(synth_set.glob("*.tar"))]
    url = serve(synth_set.parent, drops={name: 2 for name in names}) + "set/"
    assert_same(samples(str(synth_set)), samples(url))
    assert run_cli("verify", serve(synth_set.parent, drops={names[0]: 1}) + "set/", "--quiet") == 0


def test_a_connection_that_keeps_dropping_is_named(synth_set, serve, capsys):
    name = sorted(synth_set.glob("*.tar"))[0].name
    url = serve(synth_set.parent, drops={name: 99}) + "set/"
    with pytest.raises(InputError, match=f"{url}{name}: connection failed {remote.ATTEMPTS} times"):
        samples(url)
    assert run_cli("stats", url, "--quiet") == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and f"{url}{name}" in err


@pytest.mark.parametrize("damage, problem", [
    (lambda data: data[: len(data) // 3], "truncated"),
    (lambda data: data[:3000] + bytes([data[3000] ^ 0xFF]) + data[3001:], "sha256 differs from the manifest"),
])
def test_a_damaged_remote_shard_is_named_and_never_used(synth_set, serve, tmp_path, capsys, damage, problem):
    copy = tmp_path / "set"
    shutil.copytree(synth_set, copy)
    bad = sorted(copy.glob("*.tar"))[0]
    bad.write_bytes(damage(bad.read_bytes()))
    url = serve(tmp_path) + "set/"
    used = []
    with pytest.raises(InputError, match=f"{url}{bad.name}: {problem}"):
        for sample in iter_pair_samples(url):
            used.append(sample.key)
    assert used == []  # the damaged shard is the first: nothing of it, nor after it, was used
    assert run_cli("verify", url, "--quiet") == 1
    assert f"{url}{bad.name}: {problem}" in capsys.readouterr().err
    assert run_cli("preview", url, "--out", tmp_path / "sheet.png") == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and f"{url}{bad.name}: {problem}" in err


def test_a_pipe_command_is_checked_against_the_manifest_beside_its_shard(synth_set, tmp_path):
    copy = tmp_path / "set"
    shutil.copytree(synth_set, copy)
    bad = sorted(copy.glob("*.tar"))[0]
    bad.write_bytes(bad.read_bytes()[:-1024])
    with pytest.raises(InputError, match="truncated"):
        samples(f"pipe:cat {bad}")
    with pytest.raises(InputError, match="the command failed"):
        samples(f"pipe:cat {tmp_path / 'nothing.tar'}")


@pytest.mark.slow
def test_training_from_a_url_equals_training_from_the_folder(synth_set, serve, tmp_path):
    """Three steps on the set's URL give the losses of three on its folder (both trained in this
    process); the command stops at a truncated shard behind a URL with one error line naming it."""
    url = serve(synth_set.parent) + "set/"
    losses = []
    for name, shards in (("folder", str(synth_set)), ("url", url)):
        train.main(["--shards", shards, "--out", str(tmp_path / name), "--size", "64x64", "--batch-size", "2",
                    "--width", "0.125", "--workers", "0", "--no-tensorboard", "--steps", "3", "--log-every", "1",
                    "--stage", "joint"])
        losses.append([row["joint/loss"] for row in runlog.read(tmp_path / name / "train.csv")[1]])
    assert len(losses[0]) == 3 and losses[0] == losses[1]
    copy = tmp_path / "damaged" / "set"
    shutil.copytree(synth_set, copy)
    bad = sorted(copy.glob("*.tar"))[1]
    bad.write_bytes(bad.read_bytes()[:-4096])
    url = serve(copy.parent) + "set/"
    failed = run_forked_command(train.main, ["--shards", url, "--out", str(tmp_path / "bad"), "--size", "64x64",
                                             "--batch-size", "2", "--width", "0.125", "--workers", "0",
                                             "--no-tensorboard", "--steps", "20", "--stage", "joint"])
    expected = (f"error: {url}{bad.name}: truncated: {bad.stat().st_size} bytes, manifest says "
                f"{(synth_set / bad.name).stat().st_size}; not used")
    assert failed.returncode == 2 and expected in failed.stderr and "Traceback" not in failed.stderr


def test_a_shard_whose_manifest_cannot_be_fetched_is_not_read_unchecked(synth_set, serve, tmp_path):
    first = sorted(synth_set.glob("*.tar"))[0].name
    url = serve(synth_set.parent, drops={"manifest.json": 99}) + "set/"
    with pytest.raises(InputError, match=f"{url}manifest.json: connection failed"):
        samples(url + first)
    (tmp_path / "bare").mkdir()
    shutil.copy(synth_set / first, tmp_path / "bare" / first)
    without = serve(tmp_path / "bare")  # a shard without a manifest beside it (404): read as it is
    assert sorted(samples(without + first)) == sorted(samples(str(synth_set / first)))
