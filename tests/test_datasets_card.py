"""card: every writer's output is described with the manifests' counts, its licences and
citations, the shards' sha256, and the statistics stats measures."""

import collections
import json

import pytest

from conftest import run_cli
from demon_data.hashing import sha256_of
from demon_data.shards.reader import iter_pair_samples
from demon_data.sources.registry import video_sources
from demon_data.writers import VIDEO_FILTER, all_writers, writer_licence
from faults import SMALL
from test_faults_determinism import WRITERS, inputs  # noqa: F401  (fixture)
from test_nyu_select import nyu_files  # noqa: F401  (fixture)


def test_every_writer_and_video_source_names_its_licence_and_citation():
    jobs = [{"unit": writer.id} for writer in all_writers() if writer.id != VIDEO_FILTER]
    jobs += [{"unit": "video-filter", "params": {"source": source.name}} for source in video_sources()]
    for job in jobs:
        licence = writer_licence(job)
        assert licence is not None and licence.terms and licence.citation, job


def card_of(tmp_path, *sets):
    out = tmp_path / "card" / "DATASET.md"
    assert run_cli("card", *sets, "--out", out, "--quiet") == 0
    return out.read_text(), json.loads(out.with_suffix(".json").read_text())


def check_card(text, card, directory):
    """The card's counts equal the manifest's and the samples' own; its licence and shards are named."""
    manifest = json.loads((directory / "manifest.json").read_text())
    (entry,) = card["sets"]
    counted = collections.Counter((sample.source, sample.scene) for sample in iter_pair_samples(str(directory)))
    assert entry["samples"] == sum(shard["samples"] for shard in manifest["shards"]) == sum(counted.values())
    assert {(source, scene): samples for source, scenes in entry["scenes"].items()
            for scene, samples in scenes.items()} == dict(counted)
    assert [shard["sha256"] for shard in entry["shard_files"]] == [sha256_of(directory / shard["file"])
                                                                   for shard in manifest["shards"]]
    licence = writer_licence(manifest["job"])
    assert entry["licence"]["terms"] == licence.terms and licence.terms in text and licence.citation in text
    assert all(f"`{shard['sha256']}`" in text for shard in manifest["shards"])
    for source, scenes in entry["scenes"].items():
        assert all(f"| {source} | {scene} | {samples} |" in text for scene, samples in scenes.items())
    assert entry["statistics"]["sky_fraction"]["count"] == entry["samples"]  # measured on every sample


def test_card_of_two_sets_states_their_counts_sizes_and_seeds(tmp_path):
    for seed, n in ((1, 6), (2, 4)):
        assert run_cli("synth", "--n", n, "--seed", seed, "--size", "32x24", "--out", tmp_path / f"s{seed}", *SMALL) == 0
    text, card = card_of(tmp_path, tmp_path / "s1", tmp_path / "s2")
    assert [(entry["samples"], entry["seed"], entry["image_sizes"]) for entry in card["sets"]] == [
        (6, 1, {"32x24": 6}), (4, 2, {"32x24": 4})]
    assert "10 samples in 2 sets" in text and str(tmp_path) not in text  # no path of the writer's machine


def test_card_of_a_folder_without_manifest_is_a_one_line_error(tmp_path, capsys):
    assert run_cli("card", tmp_path, "--out", tmp_path / "DATASET.md") == 2
    assert str(tmp_path / "manifest.json") in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("writer", WRITERS, ids=lambda writer: writer.__name__.strip("_").replace("_", "-"))
def test_card_of_every_writer_states_the_manifest_counts_and_licences(writer, inputs, tmp_path, request):  # noqa: F811
    argv = [*writer(inputs, tmp_path, request), *SMALL]
    assert run_cli(*argv, "--out", tmp_path / "set") == 0
    text, card = card_of(tmp_path, tmp_path / "set")
    check_card(text, card, tmp_path / "set")
