"""Annotation files: loading, round trip, errors that name file and field, agreement with the JSON Schema."""

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from demon_data.annotations.format import AnnotationError, Box, load_annotation, parse_annotation
from demon_data.blendswap.demo import annotation, rooms

ROOT = Path(__file__).resolve().parents[1] / "annotations"


def _valid():
    return annotation(rooms()[1], "ab" * 32).to_json()


def test_demo_templates_are_what_the_generator_writes():
    for room in rooms():
        shipped = json.loads((ROOT / "demo" / f"{room.name}.json").read_text())
        assert shipped == annotation(room).to_json()
        assert shipped["scene"]["sha256"] is None


def test_round_trip(tmp_path):
    path = tmp_path / "kitchen.json"
    path.write_text(parse_annotation(_valid()).dumps())
    loaded = load_annotation(path)
    assert loaded.to_json() == _valid()
    assert loaded.scene_name == "kitchen" and loaded.camera_volumes[0].yaw_deg == 25.0


BAD = [  # (edit of a valid annotation, field the message must name)
    (lambda d: d.pop("camera_volumes"), "camera_volumes: missing"),
    (lambda d: d["scene"].pop("sha256"), "scene.sha256: missing"),
    (lambda d: d["scene"].update(sha256="xyz"), "scene.sha256"),
    (lambda d: d["scene"].update(file="/abs/room.blend"), "scene.file"),
    (lambda d: d["scene"].update(file="../room.blend"), "scene.file"),
    (lambda d: d["camera_volumes"][0].update(size=[1, 2, -0.8]), "camera_volumes[0].size[2]"),
    (lambda d: d["camera_volumes"][0].update(center=[1, 2]), "camera_volumes[0].center"),
    (lambda d: d["look_at_volumes"][0].update(centre=[1, 2, 3]), "look_at_volumes[0]: unknown field 'centre'"),
    (lambda d: d.update(look_at_volumes=[]), "look_at_volumes: needs at least one box"),
    (lambda d: d.update(overrides={"pairs": 0}), "overrides.pairs"),
    (lambda d: d.update(overrides={"noise_factor": -1}), "overrides.noise_factor"),
    (lambda d: d.update(overrides={"lights": 2}), "overrides: unknown field 'lights'"),
    (lambda d: d.update(version=2), "version"),
    (lambda d: d.update(format="other"), "format"),
]


@pytest.mark.parametrize("edit, field", BAD, ids=[field for _, field in BAD])
def test_errors_name_file_and_field(tmp_path, edit, field):
    data = _valid()
    edit(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(AnnotationError) as error:
        load_annotation(path)
    message = str(error.value)
    assert message.startswith(f"{path}: ") and field in message and "\n" not in message


def test_unreadable_files(tmp_path):
    with pytest.raises(AnnotationError, match="no such annotation file"):
        load_annotation(tmp_path / "missing.json")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(AnnotationError, match="broken.json: not JSON"):
        load_annotation(tmp_path / "broken.json")


def test_schema_agrees_with_the_loader():
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((ROOT / "schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    for path in sorted((ROOT / "demo").glob("*.json")):
        validator.validate(json.loads(path.read_text()))
    validator.validate(_valid())
    for edit, field in BAD:
        data = copy.deepcopy(_valid())
        edit(data)
        assert not validator.is_valid(data), field


def test_box_geometry_against_explicit_rotation():
    box = Box((1.0, -2.0, 0.5), (2.0, 1.0, 0.6), yaw_deg=30.0)
    rng = np.random.default_rng(0)
    points = box.sample(rng, 2000)
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    offsets = points - box.center
    along = offsets[:, 0] * c + offsets[:, 1] * s  # onto the box's turned x axis
    across = -offsets[:, 0] * s + offsets[:, 1] * c
    assert np.all(np.abs(along) <= 1.0) and np.all(np.abs(across) <= 0.5) and np.all(np.abs(offsets[:, 2]) <= 0.3)
    assert abs(along.std() - 2.0 / np.sqrt(12)) < 0.03  # uniform along the edge
    assert box.contains(points).all()
    assert not box.contains(np.array(box.center) + np.array([c * 1.05, s * 1.05, 0]))[0]
    assert box.contains(np.array(box.center) + np.array([c * 0.95, s * 0.95, 0]))[0]
    assert np.isclose(box.volume, 1.2)
