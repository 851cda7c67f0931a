"""Read-time crops: a cropped, scaled view equals the view rendered at the K the crop gives."""

import numpy as np
import pytest

from demon_data.crops import crop_intrinsics, random_crop, random_window, to_intrinsics
from demon_data.geometry import np as gn
from demon_data.sample import Sample, View
from demon_data.synth.raycast import render_depth, render_image
from demon_data.synth.scene import sample_scene

from warping import warp_errors


def _k(size, focal):
    return np.array([[focal, 0, size[0] / 2], [0, focal, size[1] / 2], [0, 0, 1.0]])


@pytest.fixture(scope="module")
def scene():
    scene = sample_scene(np.random.default_rng(3))
    scene.texture.waves *= 0.3  # smooth enough not to alias at 64 x 48
    return scene


def _camera(scene, eye):
    return gn.look_at(np.asarray(eye, np.float64), scene.object_centres[0])


def _view(scene, pose, k, size, frame):
    depth, normals = render_depth(scene, *pose, k, size)
    return View(image=render_image(scene, *pose, k, size), K=k, frame=frame, R=pose[0], t=pose[1],
                depth=depth.astype(np.float32), normals=normals.astype(np.float32))


def _errors(view, scene, pose):
    """Median relative depth error and mean image error of ``view`` against the view rendered
    directly at its K and size."""
    direct = _view(scene, pose, view.K, view.size, "direct")
    both = np.isfinite(direct.depth) & np.isfinite(view.depth) & (view.depth > 0)
    depth = np.median(np.abs(view.depth[both] - direct.depth[both]) / direct.depth[both])
    return depth, np.abs(view.image / 255.0 - direct.image / 255.0).mean()


def test_a_random_crop_equals_rendering_at_the_crop_intrinsics(scene, one_torch_thread):
    pose = _camera(scene, scene.object_centres[0] + [5.0, 2.0, 2.5])
    source = _view(scene, pose, _k((160, 120), 150.0), (160, 120), "0")
    sample = Sample(views=[source, source], source="synth", scene="x")
    rng = np.random.default_rng(0)
    for _ in range(3):
        cropped = random_crop(sample, (64, 48), rng, scale=(1.0, 2.0), aspect=(0.8, 1.25)).views[0]
        depth_error, image_error = _errors(cropped, scene, pose)
        assert depth_error < 0.01 and image_error < 0.02, (depth_error, image_error)
        shifted = View(**{**cropped.__dict__, "K": cropped.K + [[0, 0, 1.0], [0, 0, 0], [0, 0, 0]]})
        assert _errors(shifted, scene, pose)[1] > 1.25 * image_error  # the test sees a K one pixel off


def test_views_of_their_own_sizes_resampled_to_one_k_form_consistent_pairs(scene, one_torch_thread):
    key_pose = _camera(scene, scene.object_centres[0] + [5.0, 2.0, 2.5])
    source_pose = _camera(scene, scene.object_centres[0] + [5.0, 2.6, 2.6])
    sample = Sample(views=[_view(scene, key_pose, _k((96, 72), 80.0), (96, 72), "0"),
                           _view(scene, source_pose, _k((160, 90), 120.0), (160, 90), "1")],
                    source="synth", scene="x")
    with pytest.raises(ValueError, match="differ in size or K"):
        sample.pairs()
    resampled = to_intrinsics(sample, (64, 48))
    assert all(np.array_equal(view.K, gn.demon_intrinsics(64, 48)) and view.size == (64, 48)
               for view in resampled.views)
    (pair,) = resampled.pairs()
    error, tested = warp_errors(pair)
    assert tested > 0.3 and error < 0.03, (error, tested)
    assert _errors(resampled.views[1], scene, source_pose)[0] < 0.01


def test_a_crop_window_fits_and_its_k_maps_window_corners_to_image_corners():
    rng = np.random.default_rng(1)
    for _ in range(20):
        x0, y0, w, h = window = random_window((640, 480), (64, 48), rng, scale=(1.0, 3.0), aspect=(0.5, 2.0))
        assert x0 >= 0 and y0 >= 0 and x0 + w <= 640 + 1e-9 and y0 + h <= 480 + 1e-9
        k0 = _k((640, 480), 500.0)
        k1 = crop_intrinsics(k0, window, (64, 48))
        ray = np.linalg.inv(k0) @ [x0 + w, y0 + h, 1.0]  # the window's far corner ...
        assert np.allclose(k1 @ ray / (k1 @ ray)[2], [64, 48, 1])  # ... is the output's far corner
    assert random_window((640, 480), (64, 48), rng)[2:] == (640, 480)  # no zoom, same aspect: the whole image
