"""Each stage of the training stream (demon_model/stream.py) on its own."""

import itertools
from collections import Counter

import numpy as np
import pytest

from webdataset import tariterators

from demon_data.shards.writer import write_shard
from demon_model import stream


class Counted:
    """An endless iterator of 0, 1, 2, ... that counts how many items were taken from it."""

    def __init__(self, prefix=""):
        self.prefix, self.taken = prefix, 0

    def __iter__(self):
        return self

    def __next__(self):
        self.taken += 1
        return f"{self.prefix}{self.taken - 1}"


def _take(items, n):
    return list(itertools.islice(items, n))


def test_resampled_shards_draw_every_shard_with_replacement_reproducibly():
    urls = ["a.tar", "b.tar", "c.tar"]
    drawn = [shard["url"] for shard in _take(stream.resampled_shards(urls, np.random.default_rng(1)), 300)]
    assert Counter(drawn).keys() == set(urls) and max(Counter(drawn).values()) < 150
    again = _take(stream.resampled_shards(urls, np.random.default_rng(1)), 300)
    other = _take(stream.resampled_shards(urls, np.random.default_rng(2)), 300)
    assert [shard["url"] for shard in again] == drawn != [shard["url"] for shard in other]


def test_resampled_shards_draw_one_number_per_shard_asked_for():
    rng, replay = np.random.default_rng(0), np.random.default_rng(0)
    shards = stream.resampled_shards(["a.tar", "b.tar"], rng)
    assert rng.integers(1000) == replay.integers(1000)  # nothing drawn before a shard is asked for
    next(shards), replay.integers(2)
    assert rng.integers(1000) == replay.integers(1000)


def _shard(path, keys):
    write_shard(path, [{"__key__": key, "txt": key.encode()} for key in keys])
    return str(path)


def test_resampled_shards_are_read_in_turn_each_drawn_past_the_last_record_of_the_one_before(tmp_path):
    shards = [_shard(tmp_path / "a.tar", ["a0", "a1"]), _shard(tmp_path / "b.tar", ["b0"])]
    rng, asked = np.random.default_rng(0), []

    def recorded(drawn):
        for shard in drawn:
            asked.append(shard["url"])
            yield shard

    records = tariterators.tarfile_samples(recorded(stream.resampled_shards(shards, rng)))
    order = [shards[i] for i in np.random.default_rng(0).integers(2, size=6)]
    keys, draws = [], []
    for record in itertools.islice(records, 8):
        assert record["__url__"] == asked[-1] and record["txt"] == record["__key__"].encode()
        keys.append(record["__key__"])
        draws.append(len(asked))
    assert asked == order[:len(asked)]
    expected = [key for shard in asked for key in (["a0", "a1"] if shard == shards[0] else ["b0"])]
    assert keys == expected[:8]
    # a shard is drawn when its first record is asked for, not while its predecessor's last is read
    assert draws == [sum(key.endswith("0") for key in keys[:i + 1]) for i in range(8)]


def test_mixed_sources_follow_their_weights():
    sources = [Counted("a"), Counted("b"), Counted("c")]
    drawn = _take(stream.mixed(sources, [3.0, 1.0, 0.0], np.random.default_rng(0)), 8000)
    share = Counter(item[0] for item in drawn)
    assert share["a"] / len(drawn) == pytest.approx(0.75, abs=0.02) and "c" not in share
    assert [s.taken for s in sources] == [share["a"], share["b"], 0]  # weight 0: never advanced
    assert [item for item in drawn if item[0] == "a"][:3] == ["a0", "a1", "a2"]  # each source keeps its order


def test_shuffled_gives_each_item_once_from_a_buffer_of_the_given_size():
    items = list(range(200))
    out = list(stream.shuffled(iter(items), 8, np.random.default_rng(0)))
    assert len(out) == 192 and len(set(out)) == 192  # the last 8 stay in the buffer of an ended input
    assert out != sorted(out) and set(out) <= set(items)
    assert all(item < i + 8 for i, item in enumerate(out))  # nothing given before it was read
    assert out == list(stream.shuffled(iter(items), 8, np.random.default_rng(0)))
    assert list(stream.shuffled(iter(items), 1, np.random.default_rng(0))) == items[:-1]  # buffer 1: in order


def test_positioned_records_draw_the_same_wherever_the_stream_started():
    full = _take(stream.positioned(Counted(), 0, seed=(3, 1000)), 10)
    resumed = _take(stream.positioned(Counted(), 6, seed=(3, 1000)), 4)
    assert [p.position for p in full] == list(range(1, 11)) and [p.value for p in full][:2] == ["0", "1"]
    assert [(p.position, p.value, p.rng.random()) for p in resumed] == \
        [(p.position, p.value, p.rng.random()) for p in full[6:]]
    other_seed = next(stream.positioned(Counted(), 0, seed=(4, 1000)))
    assert other_seed.rng.random() != next(stream.positioned(Counted(), 0, seed=(3, 1000))).rng.random()


def test_each_maps_a_value_with_its_records_generator_and_keeps_its_position():
    items = stream.positioned(Counted(), 2, seed=(0,))
    out = next(stream.each(lambda value, rng: (value, rng.integers(1000)))(items))
    expected = np.random.default_rng([0, 3]).integers(1000)
    assert out.position == 3 and out.value == ("2", expected)


def test_batched_gives_a_full_batch_without_reading_ahead():
    source = Counted()
    batches = stream.batched(source, 3)
    assert next(batches) == ["0", "1", "2"] and source.taken == 3
    assert next(batches) == ["3", "4", "5"] and source.taken == 6
    assert list(stream.batched(iter(range(7)), 3)) == [[0, 1, 2], [3, 4, 5]]  # no partial batch
