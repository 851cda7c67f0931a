"""The video-source registry: a registered source gets its own filter command, reader options
generated from its options dataclass, and shards under its own name."""

import dataclasses

import pytest

from demon_data import cli
from demon_data.shards.reader import iter_pair_samples
from demon_data.sources import registry, sun3d
from demon_data.synth import video as synthetic


@dataclasses.dataclass(frozen=True)
class MirrorOptions:
    depth_dir: str | None = dataclasses.field(default=None, metadata={"help": "depth folder name"})
    max_depth_dt: float = dataclasses.field(default=0.05, metadata={"help": "largest timestamp gap", "metavar": "S", "minimum": 0})


@pytest.fixture
def mirror(monkeypatch):
    """A source 'mirror' in SUN3D's layout whose reader records the options it was given."""
    calls = []

    def read_sequence(root, name, **options):
        calls.append(options)
        return sun3d.read_sequence(root, name, **options)

    monkeypatch.setattr(registry, "_SOURCES", dict(registry._SOURCES))
    registry.register_source(registry.VideoSource(
        name="mirror", title="Mirror", shard_name="mirrored", command="filter-mirror", help="mirror test source",
        description="SUN3D's layout under another name.", list_sequences=sun3d.list_sequences,
        read_sequence=read_sequence, options=MirrorOptions, layout="{location}/{sequence}/image/"))
    return calls


def test_a_registered_source_is_a_filter_command_with_its_reader_options(mirror, tmp_path, capsys):
    K, images, depths, R, t = synthetic.video_with_faults(24, (80, 60), seed=0)
    sun3d.write_sequence(str(tmp_path / "root"), "office/take_1", images, depths, K, R, t)
    with pytest.raises(SystemExit):
        cli.main(["filter-mirror", "--help"])
    assert "Mirror reader" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        cli.main(["filter-mirror", "--root", str(tmp_path / "root"), "--out", str(tmp_path / "x"), "--max-depth-dt", "-1"])
    assert "--max-depth-dt" in capsys.readouterr().err  # checked at parse time, before any work
    status = cli.main(["filter-mirror", "--root", str(tmp_path / "root"), "--out", str(tmp_path / "out"),
                       "--max-depth-dt", "0.04", "--workers", "0", "--quiet", "--size", "64x48", "--stride", "3"])
    assert status == 0
    assert mirror == [{"depth_dir": None, "max_depth_dt": 0.04}]
    shards = sorted(path.name for path in (tmp_path / "out").glob("*.tar"))
    assert shards == ["mirrored-train-000000.tar"]
    assert list(iter_pair_samples(str(tmp_path / "out")))


def test_an_unknown_source_is_a_one_line_error():
    with pytest.raises(registry.InputError, match="unknown video source 'nope'; known: .*sun3d.*tum"):
        registry.get_source("nope")
