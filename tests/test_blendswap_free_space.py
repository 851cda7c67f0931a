"""Where a camera may stand (demon_data/blendswap/free_space.py) and the volumes annotate proposes from
it (proposal.py), on scenes the tests build (trimesh, no Blender): the cameras of tests/stage_sets.py,
rooms with a garden or a sky dome around them, one-sided walls with flipped normals, a panoramic
camera, a closed box no camera may enter."""

import functools

import numpy as np
import pytest
import trimesh

from demon_data.annotations.checks import scene_problems
from demon_data.blendswap.framing import SceneFraming
from demon_data.blendswap.proposal import propose
from demon_data.blendswap.sampling import PairOptions, measure_free_space, scene_sampler
from demon_data.blendswap.scene_cameras import SceneCamera
from demon_data.blendswap.space import SceneSpace
from demon_data.scenes import raycast
from stage_sets import (CAMERA_CASES, HALL_LENGTH, HALL_WIDTH, HEIGHT, INSIDE, LENGTH, WIDTH, box, closed_room,
                        hallway, look_from, stage_set)


def _proposed(mesh, cameras=()):
    space = SceneSpace(mesh)
    return propose(space, space, list(cameras), "scene.blend", None, 1.0), space


@functools.cache
def _proposed_case(case):
    """``_proposed`` of a case of CAMERA_CASES with its camera, made once for the tests that check it."""
    build, camera = CAMERA_CASES[case]
    return _proposed(build(), [camera])


def _corners(annotation):
    return np.concatenate([b.corners() for b in annotation.camera_volumes])


def _sampled(proposal, space, count=4, cameras=()):
    annotation = proposal.annotation
    sampler = scene_sampler(space, measure_free_space(space, annotation, PairOptions()), annotation, list(cameras), 64, 48)
    return sampler.sample_pairs(np.random.default_rng(0), count), sampler


def _quad_walls(flip_every=2):
    """A closed 5 x 4 x 2.6 room made of one-sided quads (two triangles each, no thickness), every
    ``flip_every``-th triangle's normal turned the other way, and a closed crate inside."""
    x, y, z = LENGTH / 2, WIDTH / 2, HEIGHT
    corners = np.array([[-x, -y, 0], [x, -y, 0], [x, y, 0], [-x, y, 0], [-x, -y, z], [x, -y, z], [x, y, z], [-x, y, z]])
    quads = [(0, 1, 2, 3), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    faces = np.array([tri for a, b, c, d in quads for tri in ((a, b, c), (a, c, d))])
    faces[::flip_every] = faces[::flip_every, ::-1]
    room = trimesh.Trimesh(corners, faces, process=False)
    return trimesh.util.concatenate([room, box((1.2, 1.0, 1.8), (1.2, 0.8, 0.9))])


@functools.cache
def _proposed_quad_walls(flip_every=2):
    """``_proposed`` of ``_quad_walls(flip_every)``, made once for the tests that check it."""
    return _proposed(_quad_walls(flip_every))


def test_a_camera_outside_a_set_gets_volumes_in_front_of_the_open_side_not_behind_it():
    proposal, _ = _proposed(stage_set(("x-", "x+", "y+"), False, landscape=True),
                            [look_from("Front", (0, -5, 1.7), INSIDE)])
    corners = _corners(proposal.annotation)
    assert corners[:, 1].max() < WIDTH / 2  # never behind the back wall
    assert np.all(np.abs(corners[:, 0]) < LENGTH * 2)  # near the set, not across the landscape
    assert proposal.annotation.framing.cameras == ("Front",)
    look = proposal.annotation.look_at_volumes[0].corners()
    assert np.all(np.abs(look[:, 0]) <= LENGTH / 2 + 0.5) and look[:, 1].min() > -WIDTH / 2 - 0.5


@pytest.mark.parametrize("case", ["camera in a closed room", "camera down a hallway", "camera inside a stage set"])
def test_a_camera_inside_walls_gets_camera_volumes_within_them_around_it(case):
    _, camera = CAMERA_CASES[case]
    proposal, _ = _proposed_case(case)
    corners = _corners(proposal.annotation)
    if case == "camera down a hallway":
        assert np.all((corners[:, 0] > 0) & (corners[:, 0] < HALL_LENGTH)) and np.all(np.abs(corners[:, 1]) < HALL_WIDTH / 2)
    else:
        assert np.all(np.abs(corners[:, 0]) < LENGTH / 2) and np.all(corners[:, 1] < WIDTH / 2)
    assert any(b.contains(np.asarray(camera.position), margin=0.3)[0] for b in proposal.annotation.camera_volumes)
    assert proposal.free_space.floor_area > 0.5  # room to move: not a sliver


def test_a_camera_that_sees_nothing_decides_nothing():
    sky = look_from("Sky", (0, -5, 1.7), (0, -9, 30))
    front = look_from("Front", (0, -5, 1.7), INSIDE)
    proposal, _ = _proposed(stage_set(("x-", "x+", "y+"), False, landscape=True), [sky, front])
    assert proposal.free_space.cameras == ("Front",)
    assert [line.split(":")[0] for line in proposal.free_space.unused] == ["Sky"]


@pytest.mark.slow
def test_without_a_camera_the_room_is_chosen_not_the_garden_around_it():
    garden = [box((30, 30, 0.1), (-8, 0, -0.35)), box((4.2, 1.8, 1.4), (-8, 3, 0.4)),
              box((4.0, 6.0, 0.1), (-7, 0, 2.9)), *[box((0.15, 0.15, 2.9), (x, y, 1.2)) for x in (-9, -5) for y in (-3, 3)]]
    proposal, _ = _proposed(trimesh.util.concatenate([closed_room(), *garden]))
    corners = _corners(proposal.annotation)
    assert np.all(np.abs(corners[:, 0]) < LENGTH / 2) and np.all(np.abs(corners[:, 1]) < WIDTH / 2)
    assert "room" in proposal.free_space.evidence


def test_a_huge_sky_dome_around_a_room_does_not_hide_the_room():
    dome = trimesh.creation.icosphere(subdivisions=2, radius=150.0)  # a sky dome: few triangles, huge
    dome.invert()
    proposal, _ = _proposed(trimesh.util.concatenate([closed_room(), dome]))
    corners = _corners(proposal.annotation)
    assert np.all(np.abs(corners[:, 0]) < LENGTH / 2) and np.all(np.abs(corners[:, 1]) < WIDTH / 2)
    assert proposal.free_space.cell <= 0.1 + 1e-9  # measured again at full resolution over the room
    assert 5.0 < proposal.free_space.floor_area < LENGTH * WIDTH


def test_two_rooms_joined_by_a_door_the_larger_is_chosen():
    big = closed_room()
    small = closed_room()
    small.apply_translation((0, -WIDTH - 0.1, 0))
    small.apply_scale((1.0, 0.6, 1.0))
    proposal, _ = _proposed(trimesh.util.concatenate([big, small]))
    assert _corners(proposal.annotation)[:, 1].min() > -WIDTH / 2


@pytest.mark.parametrize("flip_every", [2, 3])
def test_one_sided_walls_with_flipped_normals_are_a_room_and_the_sampler_stays_in_it(flip_every):
    proposal, space = _proposed_quad_walls(flip_every)
    corners = _corners(proposal.annotation)
    assert np.all(np.abs(corners[:, 0]) < LENGTH / 2) and np.all(np.abs(corners[:, 1]) < WIDTH / 2)
    assert proposal.free_space.floor_area > 0.5 * LENGTH * WIDTH
    pairs, sampler = _sampled(proposal, space)
    assert len(pairs) == 4, sampler.rejections
    crate = box((1.2, 1.0, 1.8), (1.2, 0.8, 0.9))
    for pair in pairs:
        for camera in (pair.camera1, pair.camera2):
            assert not crate.contains([camera.centre])[0]
            assert np.all(np.abs(camera.centre[:2]) < (LENGTH / 2, WIDTH / 2))


def test_the_inside_of_a_closed_object_is_clear_but_no_place_for_a_camera():
    proposal, space = _proposed_quad_walls()
    free = measure_free_space(space, proposal.annotation, PairOptions())
    crate_middle = np.array([[1.2, 0.8, 0.9]])  # half a metre from the crate's walls
    assert free.clearance(crate_middle)[0] > 0.25
    assert not free.admits(crate_middle, free.holding(proposal.annotation.camera_volumes))[0]
    assert free.admits(np.array([[-1.0, -0.8, 1.5]]), free.holding(proposal.annotation.camera_volumes))[0]


def test_a_panoramic_camera_decides_where_cameras_stand():
    rotation = np.eye(3)[:, [0, 2, 1]] * np.array([1, 1, -1])  # looking along +y, up +z
    panorama = SceneCamera("Pano", (HALL_LENGTH - 0.6, 0.0, 1.6), rotation, (np.pi, np.pi / 2), "panoramic")
    proposal, _ = _proposed(hallway(), [panorama])
    assert proposal.free_space.cameras == ("Pano",) and proposal.annotation.framing is None
    corners = _corners(proposal.annotation)
    assert np.all((corners[:, 0] > 0) & (corners[:, 0] < HALL_LENGTH)) and np.all(np.abs(corners[:, 1]) < HALL_WIDTH / 2)


def test_a_camera_in_the_open_stands_over_nothing_the_scene_decides_its_height():
    """A table-top set framed from mid-air: the camera's own height holds, nothing below it needed."""
    table_top = trimesh.util.concatenate([box((0.6, 0.6, 0.02), (0, 0, 0)), box((0.1, 0.1, 0.2), (0.1, 0.0, 0.11))])
    camera = look_from("Camera", (0.0, -1.0, 0.4), (0.0, 0.0, 0.05))
    proposal, _ = _proposed(table_top, [camera])
    cells = proposal.free_space.centres(np.argwhere(proposal.free_space.camera_space))
    assert np.all(np.abs(cells[:, 2] - 0.4) <= 0.5 + 0.1)


def test_one_sided_faces_are_passed_from_behind_by_camera_rays():
    """A culled box (EEVEE's black box around a room): seen from outside, passed from inside."""
    culled = box((4.0, 4.0, 3.0), (0.0, 0.0, 1.5))
    plain = raycast.intersector(culled.copy())
    culled.metadata["one_sided"] = np.ones(len(culled.faces), bool)
    caster = raycast.intersector(culled)
    inside, outside = [[0.0, 0.0, 1.5]], [[5.0, 0.0, 1.5]]
    assert raycast.hit_distances(plain, inside, [[1.0, 0.0, 0.0]])[0] == pytest.approx(2.0)
    assert np.isinf(raycast.hit_distances(caster, inside, [[1.0, 0.0, 0.0]])[0])
    assert raycast.hit_distances(caster, outside, [[-1.0, 0.0, 0.0]])[0] == pytest.approx(3.0)


def test_what_annotate_proposes_the_checks_accept():
    proposal, space = _proposed_quad_walls()
    free = measure_free_space(space, proposal.annotation, PairOptions())
    assert scene_problems(proposal.annotation, space, free) == []


@pytest.mark.slow
@pytest.mark.parametrize("case", CAMERA_CASES)
def test_sampled_views_share_what_the_scene_camera_sees(case):
    """The median sampled view shares >= 30 % with the scene camera's view (cast at 128 x 96, not the
    sampler's check grid), on every built scene."""
    _, camera = CAMERA_CASES[case]
    proposal, space = _proposed_case(case)
    pairs, sampler = _sampled(proposal, space, 3, [camera])
    assert len(pairs) == 3, sampler.rejections
    framing = SceneFraming(space, (camera,), 0.3)
    shared = [framing.measure(view) for pair in pairs for view in (pair.camera1, pair.camera2)]
    assert np.median(shared) >= 0.3, shared
