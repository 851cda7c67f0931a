"""Scenes11 camera pairs: Table 1 statistics from ray casts alone, and counted rejections."""

import numpy as np
import pytest
import trimesh

from demon_data.geometry import np as geometry
from demon_data.scenes import Camera, MeshObject, SceneDescription, raycast
from demon_data.scenes.camera_sampler import relative_visibility
from demon_data.scenes.cameras import Scenes11CameraOptions, Scenes11CameraSampler
from demon_data.scenes.scenes11 import Scenes11SceneOptions, sample_scene


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _within(values, mean, sd, sigmas=4.0):
    """Sample mean and sd agree with (mean, sd) to ``sigmas`` standard errors.

    The standard error of the mean is s / sqrt(n); that of the standard deviation is
    s * sqrt((kurtosis - 1) / (4 n)) (delta method), with the sample's own kurtosis, which
    matters here because the angles are skewed (gamma-like).
    """
    values = np.asarray(values)
    n, s = len(values), values.std(ddof=1)
    kurtosis = np.mean((values - values.mean()) ** 4) / values.var() ** 2
    error_mean = s / np.sqrt(n)
    error_sd = s * np.sqrt((kurtosis - 1) / (4 * n))
    assert abs(values.mean() - mean) < sigmas * error_mean, (values.mean(), mean, error_mean)
    assert abs(s - sd) < sigmas * error_sd, (s, sd, error_sd)


@pytest.mark.slow
def test_default_pairs_reproduce_table_1_for_scenes11():
    """300 pairs in 25 scenes, re-measured with a finer, independent ray cast (128 x 96).

    Tolerance: 4 standard errors of the sample statistics (about 0.5 deg on the means for
    300 pairs); the sampler's own coarse measurements are not reused.
    """
    rotations, triangulations, visible = [], [], []
    k = geometry.demon_intrinsics(128, 96)
    for index in range(25):
        rng = np.random.default_rng(np.random.SeedSequence([7, index]))
        sampler = Scenes11CameraSampler(sample_scene(rng, Scenes11SceneOptions(), f"scene{index}"), 256, 192)
        for pair in sampler.sample_pairs(rng, 12):
            c1, c2 = pair.camera1, pair.camera2
            r12, t12 = geometry.relative_motion(c1.R, c1.t, c2.R, c2.t)
            depth = raycast.cast(sampler.caster, c1, 128, 96).depth
            rotations.append(np.degrees(geometry.rotation_angle(r12)))
            triangulations.append(np.degrees(geometry.median_triangulation_angle(depth, k, r12, t12)))
            visible.append(geometry.visible_fraction(depth, k, r12, t12, (96, 128)))
    assert len(rotations) >= 290
    _within(rotations, 3.3, 2.1)
    _within(triangulations, 5.3, 4.4)
    assert min(visible) >= 0.45  # 0.5 at the check resolution; a finer grid moves it a little


def _box_scene():
    box = trimesh.creation.box((2.0, 2.0, 2.0))
    pose = np.eye(4)
    pose[:3, 3] = [0, 0, 1]
    ground = MeshObject(
        "ground", np.array([[-50.0, -50, 0], [50, -50, 0], [50, 50, 0], [-50, 50, 0]]), np.array([[0, 1, 2], [0, 2, 3]])
    )
    return SceneDescription("box", [ground, MeshObject("box", box.vertices, box.faces, pose)], [])


def _camera(sampler, eye, target):
    r, t = geometry.look_at(np.asarray(eye, float), np.asarray(target, float))
    return Camera(r, t, sampler.K, sampler.width, sampler.height)


def test_rejection_reasons_are_counted():
    sampler = Scenes11CameraSampler(_box_scene(), 64, 48)
    assert sampler._check_view(_camera(sampler, [0.1, 0.2, 1.3], [3, 0, 1])) is None
    assert sampler.rejections["inside_geometry"] == 1
    assert sampler._check_view(_camera(sampler, [1.1, 0, 1], [5, 0, 1])) is None
    assert sampler.rejections["too_close"] == 1
    assert sampler._check_view(_camera(sampler, [6, 0, 1.5], [10, 0, 6])) is None
    assert sampler.rejections["mostly_sky"] == 1
    good = _camera(sampler, [6, 0, 2], [0, 0, 1])
    assert sampler._check_view(good) is not None
    assert sum(sampler.rejections.values()) == 3


def test_low_visibility_is_rejected():
    options = Scenes11CameraOptions(rotation_mean=40.0, rotation_sd=1.0)  # turning 40 deg loses most of view 1
    sampler = Scenes11CameraSampler(_box_scene(), 64, 48, options)
    pairs = sampler.sample_pairs(np.random.default_rng(0), 3)
    assert sampler.rejections["low_visibility"] > 0
    for pair in pairs:
        assert pair.visible >= options.min_visible


def test_pairs_are_deterministic_in_the_seed():
    def draw():
        rng = np.random.default_rng(np.random.SeedSequence([3, 1]))
        sampler = Scenes11CameraSampler(sample_scene(rng, Scenes11SceneOptions(), "s"), 64, 48)
        return sampler.sample_pairs(rng, 2)

    for a, b in zip(draw(), draw()):
        np.testing.assert_array_equal(a.camera2.R, b.camera2.R)
        np.testing.assert_array_equal(a.camera2.t, b.camera2.t)


def test_an_object_only_camera_2_sees_makes_the_pair_rejected():
    """Camera 2 stands behind camera 1 with a box right in front of it, out of camera 1's view:
    every view-1 point projects into image 2, but the box hides most of them."""
    wall = trimesh.creation.box((40.0, 1.0, 8.0))
    wall_pose = np.eye(4)
    wall_pose[:3, 3] = [0, 20.5, 4]
    blocker = trimesh.creation.box((0.6, 0.6, 0.6))
    blocker_pose = np.eye(4)
    blocker_pose[:3, 3] = [0, -0.8, 2]
    scene = _box_scene()
    scene.objects[1:] = [MeshObject("wall", wall.vertices, wall.faces, wall_pose),
                         MeshObject("blocker", blocker.vertices, blocker.faces, blocker_pose)]
    sampler = Scenes11CameraSampler(scene, 64, 48)
    camera1 = _camera(sampler, [0, 0, 2], [0, 20, 2])
    camera2 = _camera(sampler, [0.05, -1.5, 2], [0, 20, 2])
    view1, view2 = sampler._check_view(camera1), sampler._check_view(camera2)
    assert view1 is not None and view2 is not None
    assert not np.isin(view1.triangle, np.flatnonzero(scene.face_objects() == 2)).any()  # camera 1 misses it
    r12, t12, visible = relative_visibility(camera1, camera2, view1, view2, sampler.check_K)
    in_image = geometry.visible_fraction(view1.depth, sampler.check_K, r12, t12, view2.depth.shape)
    assert in_image > 0.95
    assert visible < 0.3 < Scenes11CameraOptions().min_visible


def test_both_camera_samplers_implement_one_interface():
    """Scenes11's and Blendswap's samplers are one CameraSampler: each draws one pair and one
    N-view sample; drawing many, and recording them, is the interface's."""
    import inspect

    from demon_data.blendswap.sampling import PairSampler
    from demon_data.scenes.camera_sampler import CameraSampler

    assert CameraSampler.__abstractmethods__ == {"sample_pair", "sample_sources"}
    for sampler in (Scenes11CameraSampler, PairSampler):
        assert issubclass(sampler, CameraSampler) and not inspect.isabstract(sampler)
        assert sampler.sample_pairs is CameraSampler.sample_pairs and sampler.sample_views is CameraSampler.sample_views
