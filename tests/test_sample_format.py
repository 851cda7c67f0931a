"""The sample format's declaration (demon_data/sample.py: MEMBERS and the meta.json fields) is
what the encoders, the reader's member decoding and verify's checks read."""

import numpy as np
import pytest

from demon_data import codecs
from demon_data.inspection import validate
from demon_data.inspection.validate import sample_problems
from demon_data.sample import MEMBERS, Sample, View, member_of
from demon_data.shards.reader import decode_member


def _view(rng, frame, depth=True, normals=False):
    k = np.array([[20.0, 0, 8], [0, 20.0, 6], [0, 0, 1]])
    return View(image=rng.integers(0, 256, (12, 16, 3), dtype=np.uint8), K=k, frame=frame, R=np.eye(3),
                t=rng.normal(size=3), depth=rng.uniform(1, 5, (12, 16)).astype(np.float32) if depth else None,
                normals=rng.normal(size=(12, 16, 3)).astype(np.float32) if normals else None)


def _decoded(record):
    return {name: value if name == "__key__" else decode_member(name, value) for name, value in record.items()}


def test_format_1_requires_what_it_always_required():
    assert validate.REQUIRED == ("image1.png", "image2.png", "depth1.exr", "meta.json")


@pytest.mark.parametrize("codec", ["png", "webp"])
def test_every_declared_member_is_written_and_decoded_as_declared(codec):
    rng = np.random.default_rng(1)
    sample = Sample(views=[_view(rng, "a", normals=True), _view(rng, "b", normals=True), _view(rng, "c", depth=False)],
                    source="x", scene="y")
    record = sample.encode(codec)
    extension = codecs.get_codec(codec).image_format
    assert sorted(record) == sorted(["__key__", "meta.json", f"image1.{extension}", f"image2.{extension}",
                                     f"image3.{extension}", "depth1.exr", "depth2.exr", "normals1.exr", "normals2.exr"])
    decoded = _decoded(record)
    for number, view in enumerate(sample.views, 1):
        for member in MEMBERS:
            name = member.name(number, codecs.get_codec(codec))
            assert member_of(name) is member
            if getattr(view, member.stem) is not None:
                assert np.array_equal(decoded[name], getattr(view, member.stem))
    assert sample_problems(decoded) == []


def test_a_pair_stores_the_members_format_1_declares_for_its_views():
    rng = np.random.default_rng(2)
    pair = Sample(views=[_view(rng, "a", normals=True), _view(rng, "b", normals=True)], source="x", scene="y")
    record = pair.encode()
    assert sorted(record) == ["__key__", "depth1.exr", "depth2.exr", "image1.png", "image2.png", "meta.json",
                              "normals1.exr"]  # format 1 keeps the key view's normals only
    read = Sample.from_decoded(_decoded(record))
    assert np.array_equal(read.views[0].normals, pair.views[0].normals)
    assert np.array_equal(read.views[1].depth, pair.views[1].depth)


def test_members_the_format_does_not_declare_decode_by_extension():
    depth = np.arange(6, dtype=np.float32).reshape(2, 3)
    assert np.array_equal(decode_member("other.exr", codecs.encode_depth(depth)), depth)
    assert decode_member("notes.txt", b"text") is None
    assert member_of("depth1.png") is None and member_of("mask1.exr") is None


def test_declared_meta_fields_are_checked_for_their_type_and_shape():
    rng = np.random.default_rng(3)
    record = _decoded(Sample(views=[_view(rng, "a"), _view(rng, "b"), _view(rng, "c")], source="x",
                             scene="y").encode())
    meta = record["meta.json"]
    meta["source"] = 3
    meta["views"][1]["frame"] = 7
    meta["views"][2]["scores"] = []
    del meta["metric_scale"]
    problems = sample_problems(record)
    assert "source must be a string" in problems
    assert "view 2 frame must be a string" in problems
    assert "view 3 scores must be an object" in problems
    assert "metric_scale is missing" in problems

    pair = _decoded(Sample(views=[_view(rng, "a"), _view(rng, "b")], source="x", scene="y").encode())
    pair["meta.json"]["pose1"] = [1, 2]
    pair["meta.json"]["motion_known"] = 1
    problems = sample_problems(pair)
    assert "pose1 must be 3x4 numbers or null" in problems
    assert "motion_known must be true or false" in problems
