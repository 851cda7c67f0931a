"""The sampler's framing criterion (how much of a view the scene's cameras also see), on the scenes
tests/stage_sets.py builds (no Blender)."""

import numpy as np
import pytest

from demon_data.annotations.format import Annotation, Box, Framing, parse_annotation
from demon_data.blendswap.framing import SceneFraming, framing_of, seen_by
from demon_data.blendswap.space import SceneSpace
from demon_data.geometry import np as geometry
from demon_data.scenes import raycast
from demon_data.scenes.description import Camera
from stage_sets import INSIDE, WIDTH, closed_room, look_from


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
