"""An annotation against its scene: file, sha256, bounds and free space."""

import dataclasses

import numpy as np
import trimesh

from demon_data.annotations.checks import file_problems, scene_problems
from demon_data.annotations.format import Annotation, Box
from demon_data.blendswap.sampling import PairOptions, measure_free_space
from demon_data.blendswap.space import SceneSpace
from demon_data.hashing import sha256_of


def _scene():
    ground = trimesh.Trimesh([[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0]], [[0, 1, 2], [0, 2, 3]])
    pillar = trimesh.creation.box((2, 2, 3))
    pillar.apply_translation((0, 0, 1.5))
    return SceneSpace(trimesh.util.concatenate([ground, pillar]))


def _annotation(**changes):
    base = Annotation("room.blend", "0" * 64, 1.0, (Box((3, 3, 1.5), (1, 1, 1)),), (Box((0, 0, 1), (1, 1, 1)),))
    return dataclasses.replace(base, **changes)


def _problems(annotation, origin=""):
    space = _scene()
    free = measure_free_space(space, annotation, PairOptions())
    return scene_problems(annotation, space, free, origin), free


def test_good_annotation_has_no_problems():
    assert _problems(_annotation())[0] == []


def test_look_at_volume_far_outside_the_scene():
    problems, _ = _problems(_annotation(look_at_volumes=(Box((30, 0, 1), (1, 1, 1)),)), "a.json")
    assert [p.reason for p in problems] == ["look_at_outside_scene"]
    assert problems[0].message.startswith("a.json: look_at_volumes[0]: reaches outside")
    # A camera may frame the scene from outside its bounds (a set seen from in front of it).
    assert _problems(_annotation(camera_volumes=(Box((7, 0, 1.5), (1, 1, 1)),)))[0] == []


def test_camera_volume_inside_geometry():
    """A camera volume inside the pillar (a clear space, but shut off from the look-at volume beside it)."""
    beside = (Box((3, -3, 1), (1, 1, 1)),)
    problems, _ = _problems(_annotation(camera_volumes=(Box((0, 0, 1.5), (1, 1, 1)),), look_at_volumes=beside))
    assert [p.reason for p in problems] == ["camera_volume_in_geometry"]
    # Half inside the pillar is allowed: sampling rejects the cameras inside.
    half = _annotation(camera_volumes=(Box((1.0, 0, 1.5), (1, 1, 1)),), look_at_volumes=beside)
    problems, free = _problems(half)
    assert problems == []
    points = Box((1.0, 0, 1.5), (1, 1, 1)).sample(np.random.default_rng(0), 200)
    assert 0.3 < (~free.admits(points, free.holding(half.camera_volumes))).mean() < 0.7


def test_file_problems(tmp_path):
    assert [p.reason for p in file_problems(_annotation(), "a.json", tmp_path)] == ["missing_scene"]
    (tmp_path / "room.blend").write_bytes(b"not a blend file")
    assert [p.reason for p in file_problems(_annotation(), "a.json", tmp_path)] == ["unreadable_blend"]
    (tmp_path / "room.blend").write_bytes(b"BLENDER-v500 and more")
    problems = file_problems(_annotation(), "a.json", tmp_path)
    assert [p.reason for p in problems] == ["sha256_mismatch"] and "a.json: scene.sha256" in problems[0].message
    good = _annotation(sha256=sha256_of(tmp_path / "room.blend"))
    assert file_problems(good, "a.json", tmp_path) == []
    assert [p.reason for p in file_problems(_annotation(sha256=None), "a.json", tmp_path)] == ["no_sha256"]
