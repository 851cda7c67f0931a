"""Volumes from the scene's own cameras and the sampler's framing criterion (how much of a view the
scene's cameras also see), on the scenes tests/stage_sets.py builds (no Blender)."""

import numpy as np
import pytest

from demon_data.annotations.format import Annotation, Box, Framing, parse_annotation
from demon_data.blendswap.camera_volumes import CameraVolumeOptions, camera_volumes, framed_annotation
from demon_data.blendswap.framing import SceneFraming, framing_of, seen_by
from demon_data.blendswap.sampling import PairSampler
from demon_data.blendswap.space import SceneSpace
from demon_data.geometry import np as geometry
from demon_data.scenes import raycast
from demon_data.scenes.description import Camera
from stage_sets import (CAMERA_CASES, HALL_LENGTH, HALL_WIDTH, INSIDE, LENGTH, WIDTH, closed_room, look_from,
                        stage_set)


def _as_view(scene_camera, width=128, height=96) -> Camera:
    """A sampler camera (DeMoN's intrinsics) at ``scene_camera``'s pose."""
    forward = -np.asarray(scene_camera.rotation)[:, 2]
    r, t = geometry.look_at(np.asarray(scene_camera.position), np.asarray(scene_camera.position) + forward)
    return Camera(r, t, geometry.demon_intrinsics(width, height), width, height)


def test_a_view_from_the_scene_cameras_pose_shares_all_it_sees_and_one_turned_away_nothing():
    space = SceneSpace(closed_room())
    camera = look_from("Camera", (0.0, -1.5, 1.6), INSIDE, fov_deg=75.0)
    framing = SceneFraming(space, (camera,), 0.3)
    assert framing.measure(_as_view(camera)) > 0.97  # a narrower view at the same pose
    behind = look_from("Behind", (0.0, -1.5, 1.6), (0.0, -5.0, 1.6))
    assert framing.measure(_as_view(behind)) < 0.02


def test_what_a_wall_hides_from_the_scene_camera_is_not_shared():
    space = SceneSpace(closed_room())
    outside = look_from("Outside", (0.0, -4.0, 1.6), INSIDE)  # in front of the room's closed front wall
    inside = look_from("Inside", (0.0, -1.5, 1.6), INSIDE)
    assert SceneFraming(space, (outside,), 0.3).measure(_as_view(inside)) < 0.02
    points = np.array([[0.0, 0.0, 0.6], [0.0, -WIDTH / 2 - 0.1, 1.0]])  # behind the front wall, and on its outside
    assert seen_by(space, outside, points).tolist() == [False, True]


def test_the_best_scene_camera_counts():
    space = SceneSpace(closed_room())
    inside = look_from("Inside", (0.0, -1.5, 1.6), INSIDE)
    outside = look_from("Outside", (0.0, -4.0, 1.6), INSIDE)
    view = _as_view(inside)
    fraction, name = SceneFraming(space, (outside, inside), 0.3).shared(view, raycast.cast(space.caster, view))
    assert name == "Inside" and fraction > 0.9


def test_a_camera_outside_a_set_gets_volumes_in_front_of_the_open_side_not_behind_it():
    mesh = stage_set(("x-", "x+", "y+"), False, landscape=True)
    space = SceneSpace(mesh)
    (found,) = camera_volumes(space, space, [look_from("Front", (0, -5, 1.7), INSIDE)])
    corners = found.camera_volume.corners()
    assert np.all(np.abs(corners[:, 0]) <= LENGTH / 2) and corners[:, 1].min() >= -5.0 - 1e-6
    assert corners[:, 1].max() < -WIDTH / 2 + 0.1  # halfway to what it shows, not into the set
    look = found.look_at.corners()
    assert np.all(np.abs(look[:, 0]) <= LENGTH / 2 + 0.5) and look[:, 1].min() > -WIDTH / 2 - 0.5


@pytest.mark.parametrize("case", ["camera in a closed room", "camera down a hallway", "camera inside a stage set"])
def test_a_camera_inside_walls_gets_a_camera_volume_within_them_around_it(case):
    build, camera = CAMERA_CASES[case]
    space = SceneSpace(build())
    (found,) = camera_volumes(space, space, [camera])
    box = found.camera_volume
    corners = box.corners()
    if case == "camera down a hallway":
        assert np.all((corners[:, 0] > 0) & (corners[:, 0] < HALL_LENGTH)) and np.all(np.abs(corners[:, 1]) < HALL_WIDTH / 2)
    else:  # the stage set is open at y-: the volume may reach a little out there, never through a wall
        open_front = 0.5 if case == "camera inside a stage set" else 0.0
        assert np.all(np.abs(corners[:, 0]) < LENGTH / 2) and np.all(corners[:, 1] < WIDTH / 2)
        assert corners[:, 1].min() > -WIDTH / 2 - open_front
    assert box.contains(np.asarray(camera.position), margin=0.3)[0]  # grown from the camera
    assert box.size[0] * box.size[1] > 0.5  # room to move: not a sliver
    assert found.free_share >= 0.9


def test_a_camera_that_sees_nothing_gives_no_volumes():
    mesh = stage_set(("x-", "x+", "y+"), False, landscape=True)
    space = SceneSpace(mesh)
    sky = look_from("Sky", (0, -5, 1.7), (0, -9, 30))
    front = look_from("Front", (0, -5, 1.7), INSIDE)
    assert [v.camera.name for v in camera_volumes(space, space, [sky, front])] == ["Front"]
    annotation = framed_annotation(camera_volumes(space, space, [sky, front]), "set.blend", None, 1.0, 0.3)
    assert annotation.framing == Framing(("Front",), 0.3)


@pytest.mark.slow
@pytest.mark.parametrize("case", CAMERA_CASES)
def test_sampled_views_share_what_the_scene_camera_sees(case):
    """The issue's goal on every built scene: the median sampled view shares >= 30 % with the scene
    camera's view (cast at 128 x 96, not the sampler's check grid), and no view shares less than
    the threshold at the check grid."""
    build, camera = CAMERA_CASES[case]
    space = SceneSpace(build())
    found = camera_volumes(space, space, [camera])
    threshold = CameraVolumeOptions().min_shared
    framing = SceneFraming(space, (camera,), threshold)
    sampler = PairSampler(space, framed_annotation(found, "scene.blend", None, 1.0, threshold), 64, 48,
                          framing=framing)
    pairs = sampler.sample_pairs(np.random.default_rng(0), 3)
    assert len(pairs) == 3, sampler.rejections
    shared = [framing.measure(view) for pair in pairs for view in (pair.camera1, pair.camera2)]
    assert np.median(shared) >= 0.3, shared


def test_the_annotation_names_the_framing_cameras_and_the_scene_must_have_them():
    box = Box((0, 0, 1), (1, 1, 1))
    annotation = Annotation("set.blend", None, 1.0, (box,), (box,), framing=Framing(("Camera", "Side"), 0.3))
    data = annotation.to_json()
    assert data["framing"] == {"cameras": ["Camera", "Side"], "min_shared": 0.3}
    assert parse_annotation(data).framing == annotation.framing
    assert "framing" not in Annotation("set.blend", None, 1.0, (box,), (box,)).to_json()  # hand-made ones unchanged
    with pytest.raises(Exception, match=r"framing.min_shared: must be between 0 and 1"):
        parse_annotation({**data, "framing": {"cameras": ["Camera"], "min_shared": 1.5}})
    space = SceneSpace(closed_room())
    camera = look_from("Camera", (0.0, -1.5, 1.6), INSIDE)
    with pytest.raises(ValueError, match="camera 'Side', which the scene does not have"):
        framing_of(annotation, space, [camera])
    assert framing_of(Annotation("set.blend", None, 1.0, (box,), (box,)), space, [camera]) is None
