from collections import Counter

import numpy as np
import pytest
import torch

from demon_data.geometry import np as gnp
from demon_data.shards.writer import write_shard
from demon_model import data
from pair_samples import pair_sample


def _arrays(w=64, h=48, seed=0):
    rng = np.random.default_rng(seed)
    K = gnp.demon_intrinsics(w, h)
    K[0, 2] += 3.3  # an off-centre principal point makes the flips' K change visible
    K[1, 2] -= 1.7
    yy, xx = np.mgrid[0:h, 0:w]
    depth = (3.0 + np.sin(xx / 7.0) + 0.5 * np.cos(yy / 5.0)).astype(np.float32)
    R = gnp.angle_axis_to_matrix(rng.normal(scale=0.05, size=3))
    t = rng.normal(size=3)
    image = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    return {"image1": image, "image2": image.copy(), "depth1": depth, "K": K, "R": R, "t": t,
            "normals1": gnp.depth_to_normals(depth, K).transpose(1, 2, 0), "key": "k"}


def _flow(a):
    return gnp.depth_to_flow(a["depth1"], a["K"], a["R"], a["t"])


def test_rotate180_moves_flow_like_the_image():
    a = _arrays()
    b = data.rotate180(a)
    assert np.linalg.det(b["R"]) == pytest.approx(1.0)
    f, g = _flow(a), _flow(b)
    # pixel (i, j) of the rotated view is pixel (H-1-i, W-1-j) of the original, flow reversed
    assert np.allclose(g, -f[:, ::-1, ::-1], atol=1e-6)
    assert np.array_equal(b["image1"], a["image1"][::-1, ::-1])


def test_mirror_moves_flow_like_the_image():
    a = _arrays()
    b = data.mirror(a)
    f, g = _flow(a), _flow(b)
    assert np.allclose(g[0], -f[0, :, ::-1], atol=1e-6)
    assert np.allclose(g[1], f[1, :, ::-1], atol=1e-6)


@pytest.mark.parametrize("flip", [data.mirror, data.rotate180])
def test_flipped_normals_match_normals_of_flipped_depth(flip):
    b = flip(_arrays())
    recomputed = gnp.depth_to_normals(b["depth1"], b["K"]).transpose(1, 2, 0)
    inner = (slice(2, -2), slice(2, -2))
    assert np.allclose(recomputed[inner], b["normals1"][inner], atol=1e-5)


def _write_shards(tmp_path, shards=2, per_shard=5, w=64, h=48, source="test"):
    for s in range(shards):
        records = []
        for i in range(per_shard):
            a = _arrays(w, h, seed=s * 100 + i)
            sample = pair_sample(image1=a["image1"], image2=a["image2"], depth1=a["depth1"], K=a["K"], R=a["R"],
                                 t=a["t"], source=source, scene=f"s{s}", frames=(str(i), str(i + 1)))
            records.append(sample.encode())
        write_shard(tmp_path / f"test-train-{s:06d}.tar", records)
    return str(tmp_path / "test-train-*.tar")


def _mixture(tmp_path, weights):
    """Shard sets "a" (64 x 48) and "b" (128 x 96, resampled in training) of 3 shards of 2 pairs."""
    specs = []
    for (name, weight), w in zip(weights.items(), (64, 128)):
        (tmp_path / name).mkdir()
        specs.append([_write_shards(tmp_path / name, 3, 2, w=w, h=w * 3 // 4, source=name), weight])
    return data.shard_sets(specs)


def _keys(stream, n):
    out = []
    for batch in stream:
        out.append((batch["key"], batch["stream"], batch["image1"].sum().item()))
        if len(out) == n:
            return out


def test_stream_resumes_exactly_from_a_recorded_position(tmp_path):
    spec = _write_shards(tmp_path)
    sets = data.shard_sets([[spec]])
    full = _keys(data.TrainStream(sets, 2, (64, 48), seed=3, shuffle_buffer=4), 5)
    sid, consumed = full[1][1]
    resumed = _keys(data.TrainStream(sets, 2, (64, 48), seed=3, shuffle_buffer=4, positions={sid: consumed}), 3)
    assert resumed == full[2:]
    other_seed = _keys(data.TrainStream(sets, 2, (64, 48), seed=4, shuffle_buffer=4), 5)
    assert [k for k, _, _ in other_seed] != [k for k, _, _ in full]


def test_a_mixed_stream_has_one_order_per_seed_and_follows_the_weights(tmp_path):
    sets = _mixture(tmp_path, {"a": "3", "b": "1"})
    first = _keys(data.TrainStream(sets, 8, (64, 48), seed=5, shuffle_buffer=4), 20)
    assert first == _keys(data.TrainStream(sets, 8, (64, 48), seed=5, shuffle_buffer=4), 20)
    other_seed = _keys(data.TrainStream(sets, 8, (64, 48), seed=6, shuffle_buffer=4), 20)
    assert [k for k, _, _ in other_seed] != [k for k, _, _ in first]
    sources = Counter(key.split("-")[0] for keys, _, _ in first for key in keys)
    assert sources["a"] / 160 == pytest.approx(0.75, abs=0.07)


def test_a_mixed_stream_resumes_exactly_after_any_batch(tmp_path):
    sets = _mixture(tmp_path, {"a": "1", "b": "1"})
    full = _keys(data.TrainStream(sets, 3, (64, 48), seed=2, shuffle_buffer=5), 12)
    for cut in (0, 4, 9):
        sid, consumed = full[cut][1]
        resumed = data.TrainStream(sets, 3, (64, 48), seed=2, shuffle_buffer=5, positions={sid: consumed})
        assert _keys(resumed, 2) == full[cut + 1:cut + 3]


def test_batches_have_training_layout_and_mixture_weights_apply(tmp_path):
    a = tmp_path / "a"
    b = tmp_path / "b"
    a.mkdir(), b.mkdir()
    spec_a, spec_b = _write_shards(a, 1, 4), _write_shards(b, 1, 4, w=128, h=96)  # b is resampled to 64 x 48
    sets = data.shard_sets([[spec_a, "1"], [spec_b, "0"]])
    batch = next(iter(data.TrainStream(sets, 3, (64, 48), augmentation=False)))
    assert batch["image1"].shape == (3, 3, 48, 64) and batch["image1"].dtype == torch.float32
    assert batch["depth1"].shape == (3, 48, 64) and batch["K"].shape == (3, 3, 3)
    assert batch["R"].shape == (3, 3, 3) and batch["t"].shape == (3, 3)
    assert 0.0 <= batch["image1"].min() and batch["image1"].max() <= 1.0
    assert torch.allclose(batch["K"][:, 0, 2], torch.tensor(32 + 3.3))  # set a's own K: weight 0 never drew b
    only_b = next(iter(data.TrainStream(data.shard_sets([[spec_a, "0"], [spec_b, "1"]]), 2, (64, 48))))
    assert only_b["depth1"].shape == (2, 48, 64)
    assert torch.allclose(only_b["K"][0], torch.from_numpy(gnp.demon_intrinsics(64, 48)).float(), atol=1e-4)


def test_bad_shard_arguments_are_input_errors(tmp_path):
    from demon_data.errors import InputError

    spec = _write_shards(tmp_path, 1, 1)
    for bad in ([[spec, "x"]], [[spec, "1", "2"]], [[spec, "-1"]], [[spec, "0"]], [[str(tmp_path / "none")]]):
        with pytest.raises(InputError):
            data.shard_sets(bad)
    with pytest.raises(InputError):
        data.network_size("256x190")


def test_a_member_that_cannot_be_decoded_names_its_shard_and_key(tmp_path):
    from demon_data.errors import InputError

    a = _arrays()
    record = pair_sample(image1=a["image1"], image2=a["image2"], depth1=a["depth1"], K=a["K"], R=a["R"], t=a["t"],
                         source="test", scene="s", frames=("0", "1")).encode()
    record["depth1.exr"] = b"not an exr"
    write_shard(tmp_path / "test-train-000000.tar", [record])
    stream = data.TrainStream(data.shard_sets([[str(tmp_path / "test-train-*.tar")]]), 1, (64, 48))
    with pytest.raises(InputError, match=r"test-train-000000\.tar \[test-s-0-1\]: cannot decode depth1\.exr"):
        next(iter(stream))


def test_n_view_shards_train_on_the_key_view_with_a_drawn_source(tmp_path):
    from demon_data.sample import Sample, View

    records, motions = [], {}
    for i in range(4):
        a, b, c = (_arrays(seed=10 * i + j) for j in range(3))
        wide = _arrays(96, 72, seed=10 * i + 3)  # a source view of another size and K
        views = [View(x["image1"], x["K"], f"{i}.{n}", x["R"], x["t"], depth=x["depth1"] if n == 0 else None)
                 for n, x in enumerate((a, b, c, wide))]
        sample = Sample(views=views, source="test", scene="s")
        records.append(sample.encode())
        for number in (2, 3, 4):
            key, source = views[0], views[number - 1]
            r12 = source.R @ key.R.T
            motions[f"test-s-{i}_0-{i}_{number - 1}"] = (r12, source.t - r12 @ key.t)
    write_shard(tmp_path / "v-train-000000.tar", records)
    stream = data.TrainStream(data.shard_sets([[str(tmp_path / "v-train-000000.tar")]]), 2, (64, 48),
                              augmentation=False)
    seen = set()
    for batch, _ in zip(stream, range(12)):
        for key, r, t, k in zip(batch["key"], batch["R"], batch["t"], batch["K"]):
            seen.add(key.rsplit("_", 1)[1])
            assert torch.allclose(r, torch.from_numpy(motions[key][0]).float(), atol=1e-5)
            assert torch.allclose(t, torch.from_numpy(motions[key][1]).float(), atol=1e-5)
            if key.endswith("_3"):  # the 96 x 72 view: both resampled to DeMoN's K
                assert torch.allclose(k, torch.from_numpy(gnp.demon_intrinsics(64, 48)).float(), atol=1e-4)
    assert seen == {"1", "2", "3"}
