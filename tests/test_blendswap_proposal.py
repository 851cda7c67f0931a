"""Automatic volume proposals on the demo rooms: aligned with the walls, free, and usable."""

import numpy as np
import pytest
import trimesh

from demon_data.annotations.checks import scene_problems
from demon_data.blendswap.demo import description, rooms
from demon_data.blendswap.proposal import propose
from demon_data.blendswap.sampling import PairSampler
from demon_data.blendswap.space import SceneSpace
from demon_data.geometry import np as geometry


@pytest.fixture(scope="module", params=[room.name for room in rooms()])
def proposed(request):
    room = next(r for r in rooms() if r.name == request.param)
    space = SceneSpace(description(room).world_mesh())
    return room, space, propose(space.mesh, f"{room.name}.blend", None, 1.0, space=space)


def _room_frame(room, points):
    """World points in the room's own frame (independently of the Box code)."""
    yaw = np.radians(room.yaw_deg)
    c, s = np.cos(yaw), np.sin(yaw)
    shifted = np.atleast_2d(points)[:, :2] - np.asarray(room.offset)
    return np.stack([c * shifted[:, 0] + s * shifted[:, 1], -s * shifted[:, 0] + c * shifted[:, 1]], 1)


def test_floor_ceiling_and_orientation(proposed):
    room, _, result = proposed
    assert abs(result.floor) < 0.02 and abs(result.ceiling - room.height) < 0.02
    for box in (*result.annotation.camera_volumes, *result.annotation.look_at_volumes):
        turn = (box.yaw_deg - room.yaw_deg + 45) % 90 - 45
        assert abs(turn) < 1.0


def test_volumes_lie_inside_the_room(proposed):
    room, _, result = proposed
    half = np.array([room.length, room.width]) / 2
    for box in (*result.annotation.camera_volumes, *result.annotation.look_at_volumes):
        corners = box.corners()
        assert np.all(np.abs(_room_frame(room, corners)) <= half + 1e-6)
        assert corners[:, 2].min() >= 0.0 and corners[:, 2].max() <= room.height
    area = sum(box.size[0] * box.size[1] for box in result.annotation.camera_volumes)  # disjoint boxes
    assert area > 0.4 * room.length * room.width  # not shrunk to a corner
    assert result.free_share >= 0.9


def test_proposal_has_no_problems_and_its_cameras_pass(proposed):
    room, space, result = proposed
    assert scene_problems(result.annotation, space, space.mesh.bounds) == []
    sampler = PairSampler(space, result.annotation, 64, 48)
    pairs = sampler.sample_pairs(np.random.default_rng(0), 8)
    assert len(pairs) == 8
    proposals = sum(sampler.rejections.values()) + 16
    assert len(pairs) * 2 / proposals > 0.1, sampler.rejections
    for pair in pairs:
        for camera in (pair.camera1, pair.camera2):
            centre = geometry.camera_center(camera.R, camera.t)
            assert not space.inside(centre)[0] and space.clearance(centre)[0] >= 0.2
            assert np.all(np.abs(_room_frame(room, centre)) < np.array([room.length, room.width]) / 2)


def test_open_scene_has_no_ceiling():
    ground = trimesh.Trimesh([[-10, -10, 0], [10, -10, 0], [10, 10, 0], [-10, 10, 0]], [[0, 1, 2], [0, 2, 3]])
    crate = trimesh.creation.box((1, 1, 1))
    crate.apply_translation((2, 1, 0.5))
    result = propose(trimesh.util.concatenate([ground, crate]), "yard.blend", None)
    assert result.ceiling is None
    target = result.annotation.look_at_volumes[0]
    assert target.contains(np.array([[2.0, 1.0, 0.5]]))[0]  # the only furniture is the crate
