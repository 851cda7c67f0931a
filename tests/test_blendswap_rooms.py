"""Room-aware proposals on scenes with an outside and with two rooms (no Blender)."""

import numpy as np
import pytest
import trimesh

from demon_data.blendswap.demo import DemoRoom, description
from demon_data.blendswap.proposal import propose
from demon_data.blendswap.rooms import cover_with_rectangles, largest_rectangle
from demon_data.blendswap.sampling import PairSampler
from demon_data.blendswap.space import SceneSpace
from demon_data.geometry import np as geometry


def _room(name, length, width, offset, windows, furniture=()):
    return DemoRoom(name, length, width, 2.6, 0.0, offset, "floor_wood", "plaster", windows=list(windows),
                    furniture=list(furniture), lamps=[], look_at=((0, 0, 0.8), (1, 1, 1)))


def _box(size, centre):
    box = trimesh.creation.box(size)
    box.apply_translation(centre)
    return box


def _inside(room, points, margin=0.0):
    half = np.array([room.length, room.width]) / 2 - margin
    return np.all(np.abs(np.atleast_2d(points)[:, :2] - np.asarray(room.offset)) <= half + 1e-6, axis=1)


@pytest.fixture(scope="module")
def room_with_garden():
    """A 4 x 4.5 m room with a 2.5 m window onto a 60 x 60 m garden: a car, a tree, a pergola."""
    room = _room("flat", 4.0, 4.5, (0.0, 0.0), [("x-", 0.0, 2.5, 0.5, 2.2)],
                 [("box", "wood", (1.6, 0.8, 0.75), (0.8, 1.2, 0.375), 0.0),
                  ("box", "wood", (0.5, 1.6, 2.0), (1.7, -1.2, 1.0), 0.0)])
    outside = [
        _box((60, 60, 0.1), (-20, 0, -0.07)),  # the garden, just below the room's floor
        _box((4.2, 1.8, 1.4), (-8, 3, 0.68)),  # a car
        _box((0.4, 0.4, 3.0), (-6, -4, 1.48)), _box((2.5, 2.5, 2.0), (-6, -4, 3.5)),  # a tree
        _box((4.0, 6.0, 0.1), (-5, 0, 2.9)), *[_box((0.15, 0.15, 2.9), (x, y, 1.43))  # a pergola
                                               for x in (-6.9, -3.1) for y in (-2.9, 2.9)],
    ]
    mesh = trimesh.util.concatenate([description(room).world_mesh(), *outside])
    space = SceneSpace(mesh)
    return room, space, propose(mesh, "flat.blend", None, 1.0, space=space)


@pytest.fixture(scope="module")
def two_rooms():
    """A 5 x 4 m room and a 3.5 x 4 m room side by side, joined by a 0.9 m door."""
    door = 0.9, 0.0, 2.0  # width, sill, top
    big = _room("big", 5.0, 4.0, (0.0, 0.0), [("x+", 0.5, *door)], [("box", "wood", (1.2, 0.7, 0.75), (-1, -1, 0.375), 0)])
    small = _room("small", 3.5, 4.0, (2.5 + 0.24 + 1.75, 0.0), [("x-", 0.5, *door)],
                  [("box", "wood", (1.0, 2.0, 0.45), (0.6, -0.8, 0.225), 0)])
    mesh = trimesh.util.concatenate([description(big).world_mesh(), description(small).world_mesh()])
    return big, small, SceneSpace(mesh)


def test_camera_volume_stays_in_the_room_with_a_garden_outside(room_with_garden):
    room, space, result = room_with_garden
    assert len(result.rooms) == 1 and result.room == 0
    corners = np.concatenate([box.corners() for box in result.annotation.camera_volumes])
    assert _inside(room, corners).all()
    assert _inside(room, result.annotation.look_at_volumes[0].center).all()
    assert abs(result.ceiling - room.height) < 0.05
    # The open-space proposal (outdoor mode) spreads into the garden: the case rooms fix.
    outdoor = propose(space.mesh, "flat.blend", None, 1.0, space=space, outdoor=True)
    assert outdoor.rooms == ()
    assert not _inside(room, np.concatenate([box.corners() for box in outdoor.annotation.camera_volumes])).all()


def test_sampled_cameras_stand_in_the_room(room_with_garden):
    room, space, result = room_with_garden
    sampler = PairSampler(space, result.annotation, 64, 48)
    pairs = sampler.sample_pairs(np.random.default_rng(1), 6)
    assert len(pairs) == 6
    for pair in pairs:
        for camera in (pair.camera1, pair.camera2):
            assert _inside(room, geometry.camera_center(camera.R, camera.t), margin=0.2).all()


def test_two_rooms_joined_by_a_door_get_one_proposal_each(two_rooms):
    big, small, space = two_rooms
    result = propose(space.mesh, "flat.blend", None, 1.0, space=space)
    assert len(result.rooms) == 2
    assert result.rooms[0].room.area > result.rooms[1].room.area  # ranked by size
    for proposal, room in zip(result.rooms, (big, small)):
        corners = np.concatenate([box.corners() for box in proposal.camera_volumes])
        assert _inside(room, corners).all()
        assert _inside(room, proposal.room.centre).all()
        area = sum(box.size[0] * box.size[1] for box in proposal.camera_volumes)
        assert area > 0.3 * room.length * room.width
        assert _inside(room, proposal.look_at.center).all()
    second = propose(space.mesh, "flat.blend", None, 1.0, space=space, room=1)
    assert second.annotation.camera_volumes == result.rooms[1].camera_volumes
    with pytest.raises(ValueError, match="room 2 asked for"):
        propose(space.mesh, "flat.blend", None, 1.0, space=space, room=2)


def test_rectangles_cover_an_l_shape():
    mask = np.zeros((10, 10), bool)
    mask[:, :4] = True  # a 10 x 4 bar
    mask[:4, :] = True  # and a 4 x 10 bar: an L
    assert largest_rectangle(mask) in {(0, 10, 0, 4), (0, 4, 0, 10)}
    rectangles = cover_with_rectangles(mask, 3, 0.1)
    assert len(rectangles) == 2
    covered = np.zeros_like(mask)
    for x0, x1, y0, y1 in rectangles:
        assert mask[x0:x1, y0:y1].all() and not covered[x0:x1, y0:y1].any()
        covered[x0:x1, y0:y1] = True
    assert (covered == mask).all()


def test_preview_marks_the_other_room_and_shows_a_view_from_it(two_rooms, tmp_path):
    from PIL import Image

    from demon_data.blendswap.annotation_preview import write_preview

    _, _, space = two_rooms
    result = propose(space.mesh, "flat.blend", None, 1.0, space=space)
    view = np.zeros((48, 64, 3), np.uint8)
    single = write_preview(tmp_path / "one.png", space, result.annotation, view=view)
    both = write_preview(tmp_path / "two.png", space, result.annotation, view=view,
                         other_rooms=[("room 1", result.rooms[1].camera_volumes)], room_views=[("room 1", view)])
    width_one, width_two = Image.open(single).size[0], Image.open(both).size[0]
    assert 1.4 < width_two / width_one < 1.6  # one more panel of the same width (2 -> 3)
