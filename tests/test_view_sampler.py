"""Views drawn from scene records at training time (demon_data/view_sampler.py, view_limits.py,
demon_model/scene_stream.py): limits by the filters' criteria, determinism, resumption, DataLoader
workers and ranks, the trainer on scene shards, one-line errors, and the real recording's
scenes against the pair filter."""

import json

import numpy as np
import pytest
import torch

from conftest import load_bench, run_cli
from demon_data.errors import InputError
from demon_data.shards.reader import iter_samples, resolve_shards
from demon_data.sources import sun3d
from demon_data.synth import video as synthetic
from demon_data.view_limits import ViewLimits
from demon_data.view_sampler import ViewSampler, read_scenes
from demon_model import scene_stream, train
from faults import SMALL
from realdata import REAL_RECORDINGS, first_frames

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """Two synthetic videos of 24 frames as scenes of at most 6 views, read for a sampler."""
    base = tmp_path_factory.mktemp("views")
    for seed, name in enumerate(("room/take", "hall/take")):
        K, images, depths, R, t = synthetic.video_with_faults(24, (64, 48), step=0.02, seed=seed)
        sun3d.write_sequence(str(base / "sun3d"), name, images, depths, K, R, t)
    assert run_cli("filter-sun3d", "--root", base / "sun3d", "--out", base / "out", "--size", "64x48",
                   "--scene-views", 6, *SMALL) == 0
    return base / "out", read_scenes(resolve_shards(str(base / "out")))


def _taken(items, count):
    return [(position, sample.key, sample.frames) for (position, _, sample), _ in zip(items, range(count))]


def test_presets_take_the_filters_settings_and_a_bad_limit_is_one_line():
    paper = ViewLimits.from_preset("paper")
    assert (paper.min_baseline, paper.max_rotation, paper.min_visibility, paper.max_pose_correction) == (
        0.05, 30.0, 0.5, 1.3)
    assert ViewLimits.from_preset("released-code").min_visibility is None
    assert ViewLimits.parse("paper", ["min_covisibility=0.3", "max_rotation=off"]).max_rotation is None
    for bad in (["min_covisibility"], ["nearness=1"], ["min_baseline=-1"], ["verdict=maybe"]):
        with pytest.raises(InputError, match="--view-limit"):
            ViewLimits.parse(None, bad)


def test_every_drawn_view_satisfies_the_limits_with_the_key_view(scenes):
    _, read = scenes
    limits = ViewLimits(min_covisibility=0.6, max_rotation=8.0)
    sampler = ViewSampler(read, limits, (2, 4))
    counts = set()
    for _ in range(60):
        s, views = sampler.draw(np.random.default_rng(_))
        counts.add(len(views))
        assert len(set(views)) == len(views)
        meta = sampler.scenes[s].meta["measurements"]
        for j in views[1:]:
            assert meta["verdict"][views[0]][j] == "kept"
            assert meta["covisibility"][views[0]][j] >= 0.6 and meta["rotation"][views[0]][j] <= 8.0
    assert counts == {2, 3, 4}


def test_without_the_verdict_the_measurements_alone_admit_a_pair(scenes):
    _, read = scenes
    raw, meta = read[0]
    rejected = json.loads(json.dumps(meta))
    rejected["measurements"]["verdict"][0][1] = "depth consistency"  # a criterion no matrix holds
    with_verdict = ViewSampler([(raw, rejected)], ViewLimits(), 2).scenes[0].admits
    alone = ViewSampler([(raw, rejected)], ViewLimits(verdict=False), 2).scenes[0].admits
    assert not with_verdict[0, 1] and alone[0, 1] and alone.sum() == with_verdict.sum() + 1


def test_an_item_is_its_views_key_view_first_with_their_arrays(scenes):
    out, read = scenes
    sampler = ViewSampler(read, ViewLimits(), 3)
    s, views = sampler.draw(np.random.default_rng(1))
    item = sampler.item(s, views)
    scene = [sample for sample in iter_samples(str(out)) if sample.scene == sampler.scenes[s].meta["scene"]]
    whole = next(sample for sample in scene if sample.frames[views[0]] == item.frames[0])
    assert item.keyview == 1 and item.frames == tuple(whole.frames[v] for v in views)
    for view, v in zip(item.views, views):
        assert np.array_equal(view.image, whole.views[v].image) and np.array_equal(view.depth, whole.views[v].depth)
        assert np.array_equal(view.R, whole.views[v].R)
    assert item.scene_record is None and len(item.pairs()) == 2


def test_the_stream_is_deterministic_and_resumes_at_an_exact_position(scenes):
    _, read = scenes
    sampler = ViewSampler(read, ViewLimits(), (2, 5))
    first = _taken(sampler.items(seed=3), 20)
    assert first == _taken(sampler.items(seed=3), 20)
    assert first != _taken(sampler.items(seed=4), 20)
    assert _taken(sampler.items(seed=3, start=13), 7) == first[13:]


def test_loader_workers_and_ranks_draw_their_own_streams_and_resume(scenes):
    _, read = scenes
    sampler = ViewSampler(read, ViewLimits(), 2)
    loader = torch.utils.data.DataLoader(scene_stream.SceneViews(sampler, seed=5, rank=1), batch_size=None,
                                         num_workers=2, collate_fn=lambda item: item)
    drawn = {}
    for (stream, position, sample), _ in zip(loader, range(16)):
        drawn.setdefault(stream, []).append((position, sample.key))
    assert sorted(drawn) == [1000, 1001]
    for stream, got in drawn.items():
        assert got == [(p, key) for p, key, _ in _taken(sampler.items(5, stream), len(got))]
    assert drawn[1000] != drawn[1001]
    resumed = scene_stream.SceneViews(sampler, seed=5, rank=1, positions={1000: 3})
    assert [(p, s.key) for _, p, s in _first(resumed, 2)] == drawn[1000][3:5]


def _first(dataset, count):
    return [item for item, _ in zip(dataset, range(count))]


def test_limits_no_pair_satisfies_and_too_many_views_are_one_line(scenes, tmp_path):
    _, read = scenes
    with pytest.raises(InputError, match=r"^view limits: min_covisibility 0.999 leaves 0 of the \d+ ordered pairs"):
        ViewSampler(read, ViewLimits(min_covisibility=0.999), 2)
    with pytest.raises(InputError, match=r"^views 7: no key view has 6 admitted partners .* \(the most: 5\)"):
        ViewSampler(read, ViewLimits(), 7)
    with pytest.raises(InputError, match="at least 2 views"):
        ViewSampler(read, ViewLimits(), 1)


def test_pair_shards_are_no_scenes_for_the_sampler(tiny_synth):
    with pytest.raises(InputError, match=r"\]: not a scene record"):
        read_scenes(resolve_shards(str(tiny_synth)))


def test_the_trainer_draws_pairs_the_limits_admit_and_resumes_its_stream(scenes, tmp_path):
    out, _ = scenes
    argv = ["--shards", str(out), "--out", str(tmp_path / "run"), "--size", "64x64", "--batch-size", "3",
            "--view-limit", "min_covisibility=0.5", "--workers", "0"]
    config = train.parse_config(argv)
    batches = _first(config.train_loader(3, rank=0), 3)
    admitted = {f"sun3d-{sample.scene.replace('/', '_')}-{sample.frames[i]}-{sample.frames[j]}"
                for sample in iter_samples(str(out))
                for i, j in zip(*np.nonzero(ViewLimits(min_covisibility=0.5).admitted(sample.scene_record)))}
    for batch in batches:
        assert batch["image1"].shape == (3, 3, 64, 64) and all(key in admitted for key in batch["key"])
    assert [tuple(b["stream"]) for b in batches] == [(0, 3), (0, 6), (0, 9)]
    resumed = _first(config.train_loader(3, rank=0, positions={0: 6}), 1)[0]
    assert resumed["key"] == batches[2]["key"] and torch.equal(resumed["image1"], batches[2]["image1"])


def test_scene_and_pair_sets_do_not_mix_in_the_trainer(scenes, tiny_synth, tmp_path):
    out, _ = scenes
    config = train.parse_config(["--shards", str(out), "--shards", str(tiny_synth), "--out", str(tmp_path)])
    with pytest.raises(InputError, match="scene sets and pair sets do not mix"):
        config.train_loader(2, rank=0)


#: The pair filter's reasons that a scene stores the measurement of (and ``kept``).
MEASURED_VERDICTS = ("kept", "baseline", "rotation", "visibility", "pose correction")


def _decisions(path):
    return {tuple(line["frames"]): (line["reason"] or "kept", line["index"])
            for line in map(json.loads, path.read_text().splitlines())}


#: The first frames of a real recording that the paper-limits test judges (the others: all):
#: fr1/rpy's first 130 hold 59 pairs both judged (2 kept, the rest rejected by baseline) and the
#: 4 scenes holding all 14 pairs its scenes admit; the key frames' first 24, 84 pairs both judged (52
#: kept; rejected by rotation, pose correction and the pose check's uncertainty).
JUDGED_FRAMES = {"tum": 130, "tum-keyframes": 24}


@pytest.mark.slow
@pytest.mark.parametrize("recording", REAL_RECORDINGS)
def test_the_paper_limits_on_the_real_recordings_scenes_admit_what_the_pair_filter_keeps(recording, tmp_path):
    """On each real recording (its first frames of :data:`JUDGED_FRAMES`), every ordered
    pair that both the pair filter (every frame a reference, 10 frames ahead, 10 partners: the
    partner limit never binds) and a scene judged: the paper preset's view limits admit it
    exactly when the pair filter keeps it, and so do the limits on the stored measurements alone
    wherever the verdict is one of those measurements' (the pose check's own limits, which store
    none, are held by the verdict). The pair filter's other kept pairs have a frame the scenes
    thinned out or their frames in two scenes; the scenes' other admitted pairs lie behind view 1
    or beyond the window."""
    if recording.name in JUDGED_FRAMES:
        recording = first_frames(recording, JUDGED_FRAMES[recording.name], tmp_path / "first-frames")
    sequence = ["--root", recording, "--size", "128x96", *SMALL]
    assert run_cli("filter-rgbd", *sequence, "--out", tmp_path / "scenes", "--scene-views", 8,
                   "--decisions", tmp_path / "scenes.jsonl") == 0
    assert run_cli("filter-rgbd", *sequence, "--out", tmp_path / "pairs", "--stride", 1, "--window", 10,
                   "--max-partners", 10, "--decisions", tmp_path / "pairs.jsonl") == 0
    filtered = _decisions(tmp_path / "pairs.jsonl")
    limits, measured = ViewLimits.from_preset("paper"), ViewLimits.from_preset("paper", verdict=False)
    judged, scene_only, scene_of, admitted = 0, set(), {}, 0
    for k, sample in enumerate(iter_samples(str(tmp_path / "scenes"))):
        admits, by_measurement = limits.admitted(sample.scene_record), measured.admitted(sample.scene_record)
        admitted += int(admits.sum())
        for i, a in enumerate(sample.frames):
            scene_of[a] = k
            for j, b in enumerate(sample.frames):
                if i == j:
                    continue
                verdict = sample.scene_record.verdict[i][j]
                assert admits[i, j] == (verdict == "kept")
                if verdict in MEASURED_VERDICTS:
                    assert by_measurement[i, j] == admits[i, j], (a, b, verdict)
                if (a, b) in filtered:
                    assert (filtered[a, b][0] == "kept") == admits[i, j], (a, b)
                    assert filtered[a, b][0] == sample.scene_record.verdict[i][j]
                    judged += 1
                elif admits[i, j]:
                    scene_only.add((a, b))
    assert judged >= 50
    kept_elsewhere = [pair for pair, (reason, _) in filtered.items() if reason == "kept"
                      and not (pair[0] in scene_of and scene_of[pair[0]] == scene_of.get(pair[1]))]
    assert kept_elsewhere and all(a not in scene_of or b not in scene_of or scene_of[a] != scene_of[b]
                                  for a, b in kept_elsewhere)
    offsets = [index[1] - index[0] for pair, (_, index) in _decisions(tmp_path / "scenes.jsonl").items()
               if pair in scene_only]
    assert len(offsets) == len(scene_only) and all(offset < 0 or offset > 10 for offset in offsets)
    assert bool(scene_only) == bool(admitted)  # where scenes admit pairs, some lie where the filter never looks


def test_the_pair_stream_reads_a_scene_as_one_of_the_pairs_it_keeps(scenes):
    from demon_model import data

    out, _ = scenes
    kept = {f"sun3d-{sample.scene.replace('/', '_')}-{sample.frames[i]}-{sample.frames[j]}"
            for sample in iter_samples(str(out)) for i, j, _ in sample.scene_record.admitted()}
    stream = data.TrainStream(data.shard_sets([[str(out)]]), 4, (64, 64), shuffle_buffer=2)
    batches = _first(stream, 3)
    assert all(key in kept for batch in batches for key in batch["key"])


def test_the_benchmark_measures_the_sampler_and_the_scene_stream(scenes):
    out, _ = scenes
    rates = load_bench("view_sampler").sampler_rates(str(out), (64, 64), batch=2, views=3, items=4)
    assert rates["scenes"] == 3 and rates["plain"] > 0 and rates["stream"] > 0
