"""Blender's depth, normals and camera against an independent trimesh ray cast."""

import numpy as np
import pytest
import trimesh

from demon_data.geometry import np as geometry
from demon_data.scenes import Camera, Material, MeshObject, SceneDescription
from demon_data.scenes import raycast
from render.render_settings import RenderSettings

pytest.importorskip("bpy")
pytestmark = pytest.mark.blender

WIDTH, HEIGHT = 64, 48


def _object(name, mesh, rotation_axis, angle, position):
    pose = trimesh.transformations.rotation_matrix(angle, rotation_axis)
    pose[:3, 3] = position
    return MeshObject(name, np.asarray(mesh.vertices), np.asarray(mesh.faces), pose)


@pytest.fixture(scope="module")
def scene():
    ground = MeshObject(
        "ground", np.array([[-30.0, -30, 0], [30, -30, 0], [30, 30, 0], [-30, 30, 0]]), np.array([[0, 1, 2], [0, 2, 3]])
    )
    objects = [
        ground,
        _object("box", trimesh.creation.box((1.0, 0.8, 1.2)), [0, 0, 1], 0.4, [0.4, 0.2, 0.6]),
        _object("sphere", trimesh.creation.icosphere(2, 0.6), [1, 1, 0], 0.7, [-1.2, 0.6, 1.4]),
        _object("cylinder", trimesh.creation.cylinder(0.3, 1.5, sections=24), [1, 0, 0], 1.1, [1.0, 1.6, 0.9]),
    ]
    return SceneDescription("depth-proof", objects, [Material("checker", (0.8, 0.2, 0.2), (0.2, 0.8, 0.3), scale=2.0)])


def _cameras():
    k = geometry.demon_intrinsics(WIDTH, HEIGHT)
    shifted = k.copy()
    shifted[0, 2] += 5.3  # an off-centre principal point exercises the sensor shift
    shifted[1, 2] -= 3.1
    r1, t1 = geometry.look_at(np.array([4.0, -3.0, 2.5]), np.array([0.0, 0.5, 0.7]))
    r2, t2 = geometry.look_at(np.array([-3.5, -2.0, 1.2]), np.array([0.3, 0.5, 1.6]))
    return [Camera(r1, t1, k, WIDTH, HEIGHT), Camera(r2, t2, shifted, WIDTH, HEIGHT)]


@pytest.fixture(scope="module")
def rendered(scene, tmp_path_factory):
    from render import blender_render, blender_state, exr

    cameras = _cameras()
    state = blender_state.build_scene(scene)
    settings = RenderSettings(samples=2, normals=True)
    blender_render.configure(state, settings, WIDTH, HEIGHT)
    paths = blender_render.render_views(state, cameras, settings, tmp_path_factory.mktemp("views"))
    return cameras, [exr.read_render(p, c, normals=True) for p, c in zip(paths, cameras)]


def _interior(object_ids):
    """Pixels whose 3x3 neighbourhood shows one object (or only sky): no depth edge nearby."""
    padded = np.pad(object_ids, 1, mode="edge")
    same = np.ones(object_ids.shape, bool)
    for dy in range(3):
        for dx in range(3):
            same &= padded[dy : dy + HEIGHT, dx : dx + WIDTH] == object_ids
    return same


def test_depth_equals_ray_cast_through_pixel_centres(scene, rendered):
    caster = raycast.intersector(scene.world_mesh())
    face_objects = np.append(scene.face_objects(), -1)  # index -1 (sky) maps to -1
    for camera, view in zip(*rendered):
        reference = raycast.cast(caster, camera)
        interior = _interior(face_objects[reference.triangle])
        sky = np.isinf(reference.depth)
        assert 0.05 < sky.mean() < 0.6, "the proof needs both sky and geometry"
        assert np.array_equal(np.isinf(view.depth)[interior], sky[interior])
        hit = interior & ~sky
        relative = np.abs(view.depth[hit] - reference.depth[hit]) / reference.depth[hit]
        assert hit.sum() > 0.3 * hit.size
        assert np.median(relative) <= 1e-4
        assert np.percentile(relative, 95) <= 1e-3


def test_workbench_depth_equals_ray_cast(scene, tmp_path):
    from render import blender_render, blender_state, exr

    camera = _cameras()[0]
    state = blender_state.build_scene(scene)
    settings = RenderSettings(engine="workbench")
    blender_render.configure(state, settings, WIDTH, HEIGHT)
    view = exr.read_render(blender_render.render_views(state, [camera], settings, tmp_path)[0], camera)
    reference = raycast.cast(raycast.intersector(scene.world_mesh()), camera)
    interior = _interior(np.append(scene.face_objects(), -1)[reference.triangle])
    assert np.array_equal(np.isinf(view.depth)[interior], np.isinf(reference.depth)[interior])
    hit = interior & np.isfinite(reference.depth)
    relative = np.abs(view.depth[hit] - reference.depth[hit]) / reference.depth[hit]
    assert np.median(relative) <= 1e-4


def test_normals_are_camera_frame_face_normals(scene, rendered):
    mesh = scene.world_mesh()
    caster = raycast.intersector(mesh)
    face_objects = np.append(scene.face_objects(), -1)
    for camera, view in zip(*rendered):
        reference = raycast.cast(caster, camera)
        hit = _interior(face_objects[reference.triangle]) & (reference.triangle >= 0)
        world = mesh.face_normals[reference.triangle[hit]]
        expected = world @ np.asarray(camera.R).T
        rays = geometry.backproject(np.ones((HEIGHT, WIDTH)), np.asarray(camera.K))[hit]
        expected *= -np.sign((expected * rays).sum(1, keepdims=True))  # towards the camera
        cosine = (view.normals[hit] * expected).sum(1)
        assert np.median(cosine) > np.cos(np.radians(1.0))
        assert np.all(view.normals[np.isinf(view.depth)] == 0)


def test_images_are_rgb8_and_reproducible(scene, rendered, tmp_path):
    from render import blender_render, blender_state, exr

    cameras, views = rendered
    assert views[0].image.dtype == np.uint8 and views[0].image.shape == (HEIGHT, WIDTH, 3)
    assert views[0].image.std() > 5
    state = blender_state.build_scene(scene)
    settings = RenderSettings(samples=2)
    blender_render.configure(state, settings, WIDTH, HEIGHT)
    again = exr.read_render(blender_render.render_views(state, cameras[:1], settings, tmp_path)[0], cameras[0])
    np.testing.assert_array_equal(again.image, views[0].image)
    np.testing.assert_array_equal(again.depth, views[0].depth)
