"""The writer registry: every writer command's job is a registered writer's (its unit id and
unit function), every registered writer has an example run, and every command that runs a
job is a writer's or ``rebuild``. The expected writers and commands are the registry's and
the CLI's, never a list written here."""

import importlib.util
import inspect

import pytest

from conftest import run_cli
from demon_data import cli, executors
from demon_data.shards.manifest import LEGACY_UNITS, job_signature, unit_id_of_legacy
from demon_data.sources.registry import video_sources
from demon_data.writers import VIDEO_FILTER, all_writers, find_writer
from realdata import TUM_ROOT
from writer_examples import make_inputs

EXAMPLES = [(writer, example) for writer in all_writers() for example in writer.examples]


class Made(Exception):
    """Stops a command once it made its job, before any unit runs."""


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """The examples' inputs, less the real frames' layouts (bench/identity.py runs those)."""
    base = make_inputs(tmp_path_factory.mktemp("inputs"), real=False)
    if importlib.util.find_spec("bpy") is not None:
        assert run_cli("make-demo-scenes", "--out", base / "scenes", "--rooms", "kitchen", "--quiet") == 0
    return base


def job_of(argv, monkeypatch, tmp_path):
    made = []

    def capture(job, out, *options, **more):
        made.append(job)
        raise Made

    monkeypatch.setattr(executors, "run_job", capture)  # the commands import it when they run a job
    with pytest.raises(Made):
        cli.main([str(arg) for arg in [*argv, "--out", tmp_path / "set", "--quiet"]])
    return made[0]


def running_commands() -> set[str]:
    """The CLI's commands whose module runs a job."""
    parser = cli.build_parser()
    (subparsers,) = [action for action in parser._actions if action.choices and "synth" in action.choices]
    return {name for name, sub in subparsers.choices.items()
            if "run_with_executor" in inspect.getsource(inspect.getmodule(sub.get_default("func")))}


@pytest.mark.parametrize(("writer", "example"), EXAMPLES, ids=[example.name for _, example in EXAMPLES])
def test_every_writer_commands_job_is_a_registered_writer(writer, example, inputs, tmp_path, monkeypatch):
    if example.argv[0].startswith("render-") and importlib.util.find_spec("bpy") is None:
        pytest.skip("needs bpy")
    if not example.runs_on(inputs):
        pytest.skip(f"{example.needs}: the real frames' layouts are made by bench/identity.py")
    job = job_of(example.command(inputs, TUM_ROOT), monkeypatch, tmp_path)
    registered = find_writer(job.unit_id)
    assert registered is not None, f"{job.unit_id} is not a registered writer"
    assert registered is writer and registered.unit is job.unit_fn


def test_every_registered_writer_has_an_example_run():
    """bench/identity.py and the test above run each writer through its examples."""
    assert all_writers(), "no writer registered"
    assert [writer.id for writer in all_writers() if not writer.examples] == []
    names = [example.name for _, example in EXAMPLES]
    assert len(names) == len(set(names)), "two examples share a name"


def test_every_command_that_runs_a_job_is_a_writers_or_rebuild():
    """A writer's commands are its examples' and, for the video filter, every video source's."""
    writers = {example.argv[0] for _, example in EXAMPLES}
    videos = {source.command for source in video_sources()}
    assert videos & writers, "no example runs a video source's command"
    assert {example.argv[0] for writer, example in EXAMPLES if writer.id == VIDEO_FILTER} <= videos
    assert running_commands() == writers | videos | {"rebuild"}


def test_a_manifest_naming_the_unit_by_its_old_import_path_has_the_writers_id():
    for path, unit_id in LEGACY_UNITS.items():
        assert unit_id_of_legacy(path) == unit_id
        assert job_signature({"job": {"unit_fn": path, "name": "x"}}) == {"unit": unit_id, "name": "x"}
    assert unit_id_of_legacy("somewhere.else_unit") == "somewhere.else_unit"


def test_every_old_unit_path_stands_for_a_registered_writer():
    """The manifest's table of old unit paths (below the registry, which reads it) names only writers' ids."""
    assert set(LEGACY_UNITS.values()) <= {writer.id for writer in all_writers()}
