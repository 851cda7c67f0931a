"""Each writer's parameters: declared once, serialised as the manifest's identity, read back by
the unit; a pair is one Sample of two views, written as format 1."""

import dataclasses
import json

import numpy as np
import pytest

from conftest import run_cli
from demon_data.jobs.blendswap import BlendScene, BlendswapParams, Block
from demon_data.jobs.colmap import ColmapParams
from demon_data.jobs.h5_import import H5ImportParams
from demon_data.jobs.nyu import NyuParams
from demon_data.jobs.scenes11 import Scenes11Params
from demon_data.jobs.synth import SynthParams
from demon_data.jobs.video import VideoParams
from demon_data.pairs.presets import settings_for
from demon_data.sample import Sample, View, pose_matrix

EXAMPLES = [
    SynthParams(n=3, views=4, depth_all=True, codec="webp"),
    Scenes11Params(samples=4, samples_per_scene=2, seed_stream=(1,), split="test"),
    BlendswapParams(scenes=(BlendScene("a.blend", "a.json", {"name": "a"}),), blocks=(Block(0, 0, 2),), views=3),
    VideoParams.planned(5, source="tum", root="/r", sequences=("a", "b"), reader={}, settings=settings_for("paper"),
                        size=(64, 48), split="test", views=3),
    ColmapParams(model="m", images="i", depth="d", scene="s", units=((1, 2), (3,)), size=None,
                 settings=settings_for("paper"), depth_all=True),
    NyuParams(labeled="l.mat", raw="raw", indices=(0, 4), size=(64, 48)),
    H5ImportParams(files=("a.h5",), bytes=(10,), units=((0, 0, 3),)),
]


@pytest.mark.parametrize("params", EXAMPLES, ids=lambda params: type(params).__name__)
def test_parameters_read_back_from_their_json_identity(params):
    identity = json.loads(json.dumps(params.to_dict()))
    assert type(params).from_dict(identity) == params
    assert type(params).read(params) is params
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.codec = "png"


def test_fields_added_later_are_left_out_of_the_identity_at_their_default():
    identity = SynthParams(n=3).to_dict()
    assert not {"views", "depth_all", "codec", "depth2", "source_separation"} & set(identity)
    views = SynthParams(n=3, views=3, depth_all=True).to_dict()
    assert views["views"] == {"count": 3, "source_separation": 0.25} and views["depth_all"] is True


def test_a_renderer_manifest_naming_depth_all_depth2_reads_back():
    old = {**SynthParams(n=3).to_dict(), "depth2": True, "views": {"count": 3, "source_separation": 0.5}}
    params = SynthParams.from_dict(old)
    assert params.depth_all and params.views == 3 and params.source_separation == 0.5


def test_a_scenes11_manifest_counting_pairs_reads_back_as_samples():
    params = Scenes11Params(samples=4, samples_per_scene=2)
    old = {("pairs" if name == "samples" else "pairs_per_scene" if name == "samples_per_scene" else name): value
           for name, value in json.loads(json.dumps(params.to_dict())).items()}
    assert "pairs" in old and Scenes11Params.from_dict(old) == params


def test_an_output_written_when_depth_all_was_depth2_resumes(tmp_path):
    out = tmp_path / "synth"
    argv = ["synth", "--n", "2", "--pairs-per-scene", "1", "--size", "32x24", "--samples-per-shard", "1",
            "--workers", "0", "--quiet", "--out", str(out)]
    assert run_cli(*argv) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["job"]["params"]["depth2"] = False  # as a release before --depth-all recorded it
    (out / "manifest.json").write_text(json.dumps(manifest))
    before = {path.name: path.read_bytes() for path in out.glob("*.tar")}
    assert run_cli(*argv) == 0
    assert {path.name: path.read_bytes() for path in out.glob("*.tar")} == before
    assert "depth2" not in json.loads((out / "manifest.json").read_text())["job"]["params"]


def test_two_views_of_one_size_and_k_encode_as_the_pair_they_read_as():
    rng = np.random.default_rng(0)
    k = np.array([[14.0, 0, 8], [0, 14.0, 6], [0, 0, 1]])
    views = [View(rng.integers(0, 256, (12, 16, 3), dtype=np.uint8), k, str(i), np.eye(3), rng.normal(size=3),
                  rng.uniform(1, 5, (12, 16)).astype(np.float32), scores={"baseline": 0.2} if i else {})
             for i in range(2)]
    sample = Sample(views=views, source="synth", scene="s", generator={"seed": 1})
    pair = sample.pair(2)
    assert sample.is_pair and isinstance(pair, Sample)
    assert sample.encode() == pair.encode() and json.loads(sample.encode()["meta.json"])["format"] == 1
    assert np.array_equal(pair.views[1].pose, pose_matrix(views[1].R, views[1].t)) and pair.scores == {"baseline": 0.2}
    other_k = Sample(views=[views[0], dataclasses.replace(views[1], K=2 * k)], source="synth", scene="s")
    assert not other_k.is_pair and json.loads(other_k.encode()["meta.json"])["format"] == 2
