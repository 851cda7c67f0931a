"""Sets written to an object store (``--out s3://...``): against a real S3 API (moto's server,
started here on the loopback address), compared byte for byte with the same run into a folder;
killed runs, decision records, job arrays and ``merge`` on the bucket, and the errors."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import run_cli
from forked import run_forked
from store_kills import run_killing_itself_at_upload

moto_server = pytest.importorskip("moto.server", reason="the S3 server of the tests: pip install 'moto[server]'")
s3fs = pytest.importorskip("s3fs", reason="S3 through fsspec: pip install s3fs")

import fsspec  # noqa: E402

from demon_data.shards import remote  # noqa: E402
from demon_data.shards.remote import redact  # noqa: E402
from demon_data.shards.store_output import staging_folder  # noqa: E402

SECRET = "not-a-real-secret-91c4"
SYNTH = ["synth", "--n", 8, "--seed", 3, "--size", "64x48", "--pairs-per-scene", 2, "--samples-per-shard", 2,
         "--workers", 0, "--quiet"]


@pytest.fixture(scope="module")
def s3(tmp_path_factory):
    """A local S3 server with an empty bucket ``writes``; the usual AWS variables point the clients
    at it and the staging folders go under a temporary cache. Yields a fresh ``s3fs`` client."""
    server = moto_server.ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    s3fs.S3FileSystem.clear_instance_cache()  # clients of another module's server
    with pytest.MonkeyPatch.context() as env:
        for name, value in dict(AWS_ACCESS_KEY_ID="testing", AWS_SECRET_ACCESS_KEY=SECRET,
                                AWS_DEFAULT_REGION="us-east-1", AWS_ENDPOINT_URL=f"http://{host}:{port}",
                                XDG_CACHE_HOME=str(tmp_path_factory.mktemp("cache"))).items():
            env.setenv(name, value)
        fs = fsspec.filesystem("s3", skip_instance_cache=True)
        fs.mkdir("writes")
        yield fs
        fs.rm("writes", recursive=True)  # moto keeps its buckets in this process, across servers
    s3fs.S3FileSystem.clear_instance_cache()
    server.stop()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The same synth run into a folder, with its decision record."""
    out = tmp_path_factory.mktemp("reference") / "set"
    assert run_cli(*SYNTH, "--out", out, "--decisions", out.parent / "decisions.jsonl") == 0
    return out


def objects(fs, prefix: str) -> dict[str, bytes]:
    """The objects under ``prefix`` by name (none: an empty dict)."""
    fs.invalidate_cache()
    paths = fs.ls(prefix) if fs.exists(prefix) else []
    return {path.rsplit("/", 1)[-1]: fs.cat_file(path) for path in paths}


def tars(files: dict[str, bytes]) -> dict[str, bytes]:
    return {name: data for name, data in files.items() if name.endswith(".tar")}


def local_files(folder: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted(folder.iterdir())}


def shard_entries(manifest: bytes | str) -> list[dict]:
    shards = json.loads(manifest)["shards"]
    return [{key: value for key, value in shard.items() if key != "timings"} for shard in shards]


@pytest.mark.slow
def test_a_set_written_to_s3_is_the_folders_byte_for_byte_and_verifies(s3, reference, capsys):
    assert run_cli(*SYNTH, "--out", "s3://writes/same") == 0
    output = capsys.readouterr()
    assert "manifest: s3://writes/same/manifest.json" in output.out
    stored, local = objects(s3, "writes/same"), local_files(reference)
    assert tars(stored) == tars(local) and len(tars(stored)) == 4
    assert sorted(stored) == sorted(name for name in local if not name.endswith(".jsonl"))  # nothing else
    manifest = json.loads(stored["manifest.json"])
    assert manifest["complete"] and shard_entries(stored["manifest.json"]) == [
        {key: value for key, value in entry.items() if key != "decisions"}
        for entry in shard_entries(local["manifest.json"])]
    assert run_cli("verify", "s3://writes/same", "--quiet") == 0
    assert SECRET not in stored["manifest.json"].decode() + output.out + output.err + capsys.readouterr().out
    assert not list(staging_folder("s3://writes/same").glob("*.tar"))  # staged shards are deleted once uploaded


def test_a_rerun_of_a_complete_set_on_s3_makes_nothing_again(s3, capsys):
    assert run_cli(*SYNTH, "--out", "s3://writes/again") == 0
    before = objects(s3, "writes/again")
    capsys.readouterr()
    assert run_cli(*SYNTH, "--out", "s3://writes/again/") == 0
    assert "0 new shards (4 already complete)" in capsys.readouterr().out
    after = objects(s3, "writes/again")
    assert tars(after) == tars(before) and shard_entries(after["manifest.json"]) == \
        shard_entries(before["manifest.json"])


def _kill_at(argv, point: str, when: int) -> int:
    """The command run in a process forked from the forkserver (tests/forked.py), killed at the
    ``when``-th shard it publishes (``point``: tests/store_kills.py); its exit status."""
    return run_forked(run_killing_itself_at_upload, point, when, [str(arg) for arg in argv])


@pytest.mark.slow
def test_a_killed_run_leaves_only_complete_objects_and_its_rerun_completes_the_set(s3, reference):
    argv = [*SYNTH, "--out", "s3://writes/killed"]
    assert _kill_at(argv, "before-shard", 2) == -signal.SIGKILL
    stored, local = objects(s3, "writes/killed"), local_files(reference)
    assert sorted(tars(stored)) == ["synth-train-000000.tar"] and tars(stored).items() <= local.items()
    assert [entry["index"] for entry in shard_entries(stored["manifest.json"])] == [0]
    assert _kill_at(argv, "after-shard", 1) == -signal.SIGKILL  # shard 1 uploaded, its manifest not
    stored = objects(s3, "writes/killed")
    assert sorted(tars(stored)) == ["synth-train-000000.tar", "synth-train-000001.tar"]
    assert tars(stored).items() <= local.items()  # every shard object is complete
    assert [entry["index"] for entry in shard_entries(stored["manifest.json"])] == [0]
    assert run_cli(*argv) == 0
    stored = objects(s3, "writes/killed")
    assert tars(stored) == tars(local) and json.loads(stored["manifest.json"])["complete"]
    assert shard_entries(stored["manifest.json"]) == [
        {key: value for key, value in entry.items() if key != "decisions"}
        for entry in shard_entries(local["manifest.json"])]
    assert not [name for name in stored if name.endswith((".part", ".tmp"))]


# Publishes one file in 5 MiB parts (an S3 multipart upload) and SIGKILLs itself at the second part.
_KILLED_MID_UPLOAD = r"""
import os, signal, sys
from pathlib import Path
from s3fs import core
from demon_data.shards.store_output import StoreOutput

call_s3, parts = core.S3FileSystem._call_s3, []

async def killing_call_s3(self, method, *args, **kwargs):
    if method == "upload_part":
        parts.append(method)
        if len(parts) == 2:
            os.killpg(0, signal.SIGKILL)
    return await call_s3(self, method, *args, **kwargs)

core.S3FileSystem._call_s3 = killing_call_s3
core.calculate_chunksize = lambda size, chunksize=None, **kwargs: 5 << 20
StoreOutput(sys.argv[1], Path(sys.argv[2])).publish(Path(sys.argv[2]) / sys.argv[3], keep=True)
"""


def test_a_multipart_upload_killed_midway_leaves_no_object_under_the_name(s3, tmp_path):
    shard = tmp_path / "big-train-000000.tar"
    shard.write_bytes(os.urandom(11 << 20))
    process = subprocess.run([sys.executable, "-c", _KILLED_MID_UPLOAD, "s3://writes/big", str(tmp_path), shard.name],
                             capture_output=True, start_new_session=True, timeout=120)
    assert process.returncode == -signal.SIGKILL, process.stderr.decode()[-2000:]
    assert not objects(s3, "writes/big")  # the parts sent are invisible: no object until it completes
    assert s3.list_multipart_uploads("writes")  # kept until aborted (a lifecycle rule's work)
    from demon_data.shards.store_output import StoreOutput

    StoreOutput("s3://writes/big", tmp_path).publish(shard, keep=True)
    assert objects(s3, "writes/big") == {shard.name: shard.read_bytes()}


def test_decisions_of_a_run_to_s3_are_the_folders_and_a_resume_joins_them_again(s3, reference, tmp_path, capsys):
    path = tmp_path / "decisions.jsonl"
    assert run_cli(*SYNTH, "--out", "s3://writes/decided", "--decisions", path) == 0
    whole = (reference.parent / "decisions.jsonl").read_bytes()
    assert path.read_bytes() == whole
    stored, local = objects(s3, "writes/decided"), local_files(reference)
    assert {name: data for name, data in stored.items() if name.endswith(".jsonl")} == \
        {name: data for name, data in local.items() if name.endswith(".jsonl")}
    assert shard_entries(stored["manifest.json"]) == shard_entries(local["manifest.json"])
    assert not list(staging_folder("s3://writes/decided").iterdir())  # nothing staged is left
    path.unlink()
    capsys.readouterr()
    assert run_cli(*SYNTH, "--out", "s3://writes/decided", "--decisions", path) == 0  # lines fetched from the store
    assert "(4 already complete)" in capsys.readouterr().out and path.read_bytes() == whole


def test_shards_on_s3_made_without_decisions_get_them_on_a_rerun_with_decisions(s3, reference, tmp_path):
    path = tmp_path / "decisions.jsonl"
    assert run_cli(*SYNTH, "--out", "s3://writes/late") == 0
    before = tars(objects(s3, "writes/late"))
    assert run_cli(*SYNTH, "--out", "s3://writes/late", "--decisions", path) == 0
    stored = objects(s3, "writes/late")
    assert tars(stored) == before and path.read_bytes() == (reference.parent / "decisions.jsonl").read_bytes()
    assert shard_entries(stored["manifest.json"]) == shard_entries(local_files(reference)["manifest.json"])


def test_an_upload_that_fails_once_is_made_again(s3, reference):
    failures = []
    put_file = s3fs.S3FileSystem._put_file

    async def flaky_put_file(self, lpath, rpath, *args, **kwargs):
        if rpath.endswith("000001.tar") and not failures:
            failures.append(rpath)
            raise ConnectionResetError("connection reset by peer")
        return await put_file(self, lpath, rpath, *args, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(s3fs.S3FileSystem, "_put_file", flaky_put_file)
        s3fs.S3FileSystem.clear_instance_cache()  # clients bind their methods when made
        try:
            assert run_cli(*SYNTH, "--out", "s3://writes/flaky") == 0
        finally:
            s3fs.S3FileSystem.clear_instance_cache()
    assert failures and tars(objects(s3, "writes/flaky")) == tars(local_files(reference))


@pytest.mark.slow
def test_a_job_array_on_s3_merged_in_the_bucket_is_the_single_run(s3, reference, tmp_path, capsys):
    path = tmp_path / "decisions.jsonl"
    for task in (0, 1):
        assert run_cli(*SYNTH, "--out", "s3://writes/array", "--task-index", task, "--num-tasks", 2,
                       "--decisions", path) == 0
    assert sorted(name for name in objects(s3, "writes/array") if name.startswith("manifest")) == [
        "manifest.task-0000-of-0002.json", "manifest.task-0001-of-0002.json"]
    capsys.readouterr()
    assert run_cli("merge", "s3://writes/array", "--decisions", path) == 0
    assert "merged 4 shards, 8 samples into s3://writes/array/manifest.json" in capsys.readouterr().out
    stored, local = objects(s3, "writes/array"), local_files(reference)
    assert sorted(name for name in stored if name.startswith("manifest")) == ["manifest.json"]
    assert tars(stored) == tars(local)
    assert shard_entries(stored["manifest.json"]) == shard_entries(local["manifest.json"])
    assert path.read_bytes() == (reference.parent / "decisions.jsonl").read_bytes()
    assert run_cli("verify", "s3://writes/array", "--quiet") == 0
    assert run_cli("merge", "s3://writes/array") == 2
    assert "nothing to merge" in capsys.readouterr().err


def test_an_unwritable_target_is_one_line_naming_it(s3, capsys):
    assert run_cli(*SYNTH, "--out", "s3://no-such-bucket/set") == 2
    error = capsys.readouterr().err
    assert error == ("demon-data: error: s3://no-such-bucket/set/manifest.json: cannot write "
                     "(The specified bucket does not exist)\n")
    assert SECRET not in error
    with pytest.raises(SystemExit):
        run_cli(*SYNTH, "--out", "https://example.com/set")
    assert "cannot write shards to 'https://example.com/set'" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # the record is a local file, never a folder named 's3:'
        run_cli(*SYNTH, "--out", "s3://writes/record", "--decisions", "s3://writes/record.jsonl")
    assert "give a file on this machine" in capsys.readouterr().err


def test_a_protocol_whose_package_is_missing_says_which(tmp_path, capsys):
    try:
        import gcsfs  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("gcsfs is installed here")
    assert run_cli(*SYNTH, "--out", "gs://bucket/set", "--staging", tmp_path) == 2
    error = capsys.readouterr().err
    assert error.startswith("demon-data: error: gs://bucket/set: ") and "gcsfs" in error and error.count("\n") == 1


def test_a_store_without_atomic_writes_gets_each_file_under_a_temporary_name_then_moved(reference, tmp_path):
    """fsspec's in-memory store stands for one without atomic uploads: each file is moved into place."""
    moves = []
    memory = fsspec.filesystem("memory")
    mv = type(memory).mv

    def recording_mv(self, source, target, **kwargs):
        moves.append((source.rsplit("/", 1)[-1], target.rsplit("/", 1)[-1]))
        return mv(self, source, target, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(type(memory), "mv", recording_mv)
        assert run_cli(*SYNTH, "--out", "memory://sets/moved", "--staging", tmp_path) == 0
    stored = {path.rsplit("/", 1)[-1]: memory.cat_file(path) for path in memory.ls("/sets/moved", detail=False)}
    assert tars(stored) == tars(local_files(reference))
    assert all(source.startswith(target + ".") and source.endswith(".part") for source, target in moves)
    assert {target for _, target in moves} == set(stored)
    assert run_cli("verify", "memory://sets/moved", "--quiet") == 0
    memory.rm("/sets/moved", recursive=True)


def test_a_password_in_a_url_is_never_shown_or_recorded():
    assert redact("ftp://user:hunter2@host/sets/a") == "ftp://user:***@host/sets/a"
    assert redact("s3://bucket/set") == "s3://bucket/set"
    assert "hunter2" not in str(staging_folder("ftp://user:hunter2@host/sets/a"))


def test_the_staging_folder_is_keyed_by_the_url(tmp_path):
    assert staging_folder("s3://a/b", tmp_path) == tmp_path
    assert staging_folder("s3://a/b") != staging_folder("s3://a/c")
    assert staging_folder("s3://a/b").parent == Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") \
        / "demon-data" / "staging"
    assert remote.store_protocol("s3://a/b") == "s3"


def test_every_writer_takes_an_object_store_url_as_out():
    import argparse

    from demon_data.cli import build_parser
    from demon_data.commands.common import output_location

    commands = next(action for action in build_parser()._actions if isinstance(action, argparse._SubParsersAction))
    writers = {name: parser for name, parser in commands.choices.items()
               if any(action.dest == "workers" for action in parser._actions)}
    assert {"synth", "render-scenes11", "filter-rgbd", "filter-colmap", "import-h5", "rebuild"} <= set(writers)
    for name, parser in writers.items():
        out = next(action for action in parser._actions if action.dest == "out")
        assert out.type is output_location, name
    assert output_location("s3://bucket/set/") == "s3://bucket/set"
    assert output_location("sets/a") == Path("sets/a") and output_location("file:///tmp/a") == Path("/tmp/a")
