"""The writer registry: every writer command's job is a registered writer's (its unit id and
unit function), and every command that runs a job is a writer's or ``rebuild``."""

import inspect

import pytest

from demon_data import cli
from demon_data.commands import common
from demon_data.shards.manifest import LEGACY_UNITS, job_signature, unit_id_of_legacy
from demon_data.sources.registry import video_sources
from demon_data.writers import VIDEO_FILTER, all_writers, find_writer
from test_faults_determinism import WRITERS, inputs  # noqa: F401  (fixture)
from test_nyu_select import nyu_files  # noqa: F401  (fixture)


class Made(Exception):
    """Stops a command once it made its job, before any unit runs."""


def job_of(argv, monkeypatch, tmp_path):
    made = []

    def capture(job, out, **options):
        made.append(job)
        raise Made

    monkeypatch.setattr(common, "run_job", capture)
    with pytest.raises(Made):
        cli.main([str(arg) for arg in [*argv, "--out", tmp_path / "set", "--quiet"]])
    return made[0]


@pytest.mark.parametrize("writer", WRITERS, ids=lambda writer: writer.__name__.strip("_").replace("_", "-"))
def test_every_writer_commands_job_is_a_registered_writer(writer, inputs, tmp_path, request, monkeypatch):  # noqa: F811
    job = job_of(writer(inputs, tmp_path, request), monkeypatch, tmp_path)
    registered = find_writer(job.unit_id)
    assert registered is not None, f"{job.unit_id} is not in demon_data/writers.py"
    assert registered.unit_fn() is job.unit_fn


def test_every_command_that_runs_a_job_is_a_writers_or_rebuild():
    parser = cli.build_parser()
    (subparsers,) = [action for action in parser._actions if action.choices and "synth" in action.choices]
    running = {name for name, sub in subparsers.choices.items()
               if "run_with_executor" in inspect.getsource(inspect.getmodule(sub.get_default("func")))}
    writers = {"synth", "render-scenes11", "render-blendswap", "filter-colmap", "select-nyu", "import-h5",
               *(source.command for source in video_sources())}
    assert running == writers | {"rebuild"}
    assert {writer.id for writer in all_writers()} == {"synth", "scenes11", "blendswap", VIDEO_FILTER, "colmap", "nyu",
                                                       "h5-import"}


def test_a_manifest_naming_the_unit_by_its_old_import_path_has_the_writers_id():
    for path, unit_id in LEGACY_UNITS.items():
        assert unit_id_of_legacy(path) == unit_id
        assert job_signature({"job": {"unit_fn": path, "name": "x"}}) == {"unit": unit_id, "name": "x"}
    assert unit_id_of_legacy("somewhere.else_unit") == "somewhere.else_unit"


def test_every_old_unit_path_stands_for_a_registered_writer():
    """The manifest's table of old unit paths (below the registry, which reads it) names only writers' ids."""
    assert set(LEGACY_UNITS.values()) <= {writer.id for writer in all_writers()}
