"""synth's exact ray caster against independent computations, and its pairs' geometry."""

import numpy as np
import pytest
import torch
import trimesh

from demon_data import geometry as g
from demon_data.geometry import np as gn
from demon_data.shards.reader import iter_pair_samples
from demon_data.synth.raycast import render_depth, render_image
from demon_data.synth.scene import SynthSceneOptions, sample_scene


def _box_scene(seed):
    """A scene whose boxes and ground can be rebuilt as exact triangles (spheres removed)."""
    scene = sample_scene(np.random.default_rng(seed), SynthSceneOptions(min_objects=8, max_objects=8))
    scene.sphere_centres = scene.sphere_centres[:0]
    scene.sphere_radii = scene.sphere_radii[:0]
    return scene


def _triangles(scene):
    meshes = [trimesh.creation.box(extents=[200, 200, 1], transform=trimesh.transformations.translation_matrix([0, 0, -0.5]))]
    for centre, half, yaw in zip(scene.box_centres, scene.box_half_sizes, scene.box_yaws):
        transform = trimesh.transformations.rotation_matrix(yaw, [0, 0, 1])
        transform[:3, 3] = centre
        meshes.append(trimesh.creation.box(extents=2 * half, transform=transform))
    return trimesh.util.concatenate(meshes)


def test_depth_matches_a_trimesh_ray_cast_of_the_same_boxes():
    scene = _box_scene(11)
    size = (64, 48)
    k = gn.demon_intrinsics(*size)
    eye = scene.box_centres[0] + np.array([4.0, 3.0, 2.0])
    r, t = gn.look_at(eye, scene.box_centres[0])
    depth, _ = render_depth(scene, r, t, k, size)
    rays = g.pixel_rays(torch.from_numpy(k)[None], 48, 64)[0].reshape(-1, 3).numpy()
    directions = rays @ r  # camera ray z = 1, in world coordinates
    mesh = _triangles(scene)
    origins = np.repeat(gn.camera_center(r, t)[None], len(directions), 0)
    locations, index, _ = mesh.ray.intersects_location(origins, directions, multiple_hits=False)
    reference = np.full(len(directions), np.inf)
    reference[index] = ((locations - origins[index]) * directions[index]).sum(-1) / (directions[index] ** 2).sum(-1)
    reference = reference.reshape(48, 64)
    assert np.isfinite(depth).mean() > 0.5
    # The triangle ground is 100 units wide; beyond that both count as far.
    far = (depth > 90) & (np.isinf(reference) | (reference > 90))
    agree = np.isclose(depth, reference, rtol=1e-5) | far
    assert (depth < 90).mean() > 0.4
    assert agree.mean() > 0.995  # a few rays graze edges between triangles


def test_exact_normals_agree_with_normals_derived_from_depth():
    scene = sample_scene(np.random.default_rng(12))
    size = (96, 72)
    k = gn.demon_intrinsics(*size)
    r, t = gn.look_at(scene.object_centres[0] + np.array([5.0, -2.0, 2.5]), scene.object_centres[0])
    depth, normals = render_depth(scene, r, t, k, size)
    derived = gn.depth_to_normals(depth, k).transpose(1, 2, 0)
    smooth = (np.linalg.norm(derived, axis=-1) > 0.5) & np.isfinite(depth)
    cosine = (derived * normals).sum(-1)[smooth]
    assert smooth.mean() > 0.5
    assert np.median(cosine) > 0.9999 and (cosine > 0.99).mean() > 0.9


def test_rendered_image2_warped_into_view1_reproduces_image1(tiny_synth):
    for sample in iter_pair_samples(str(tiny_synth)):
        depth = torch.from_numpy(sample.views[0].depth.astype(np.float64))[None]
        k, r, t = (torch.from_numpy(np.asarray(v, np.float64))[None] for v in (sample.views[0].K, *sample.motion()))
        image1 = torch.from_numpy(sample.views[0].image / 255.0).permute(2, 0, 1)[None]
        image2 = torch.from_numpy(sample.views[1].image / 255.0).permute(2, 0, 1)[None]
        warped = g.warp(image2, g.depth_to_flow(depth, k, r, t))
        visible = g.visibility_mask(depth, k, r, t, (48, 64), margin=1.0)
        # Not at depth edges (occlusions, anti-aliased silhouettes): depth varies < 5 % around the pixel.
        padded = torch.nn.functional.pad(depth[:, None], (1, 1, 1, 1), mode="replicate")
        neighbourhood = torch.nn.functional.max_pool2d(padded, 3, 1) / -torch.nn.functional.max_pool2d(-padded, 3, 1)
        interior = visible & (neighbourhood[:, 0] < 1.05)
        if interior.sum() < 200:
            continue
        # Also only where depth 2 confirms the point is not occluded in view 2.
        error = (warped - image1).abs().mean(1)[interior]
        assert error.median() < 0.03, sample.key
        assert g.photo_consistency_error(image1, image2, depth, k, r, t).item() < 0.06


def test_pairs_have_valid_motion_and_camera_frames(tiny_synth):
    samples = list(iter_pair_samples(str(tiny_synth)))
    assert len(samples) == 8
    for sample in samples:
        r1, t1 = sample.views[0].pose[:, :3], sample.views[0].pose[:, 3]
        r2, t2 = sample.views[1].pose[:, :3], sample.views[1].pose[:, 3]
        r12, t12 = gn.relative_motion(r1, t1, r2, t2)
        assert np.allclose(r12, sample.motion().R) and np.allclose(t12, sample.motion().t)
        assert sample.views[1].depth is not None and sample.views[0].normals is not None
        assert np.allclose(sample.views[0].K, gn.demon_intrinsics(64, 48))
        key_depth = sample.views[0].depth.astype(np.float64)
        assert gn.visible_fraction(key_depth, sample.views[0].K, *sample.motion(), (48, 64)) >= 0.5


def test_depth2_is_consistent_with_depth1_and_the_motion(tiny_synth):
    for sample in iter_pair_samples(str(tiny_synth)):
        depth1, depth2 = (view.depth.astype(np.float64) for view in sample.views)
        consistent, finite = gn.depth_consistency(depth1, depth2, sample.views[0].K, *sample.motion())
        assert consistent > 0.8 and finite > 0.2, sample.key


@pytest.mark.slow
def test_default_camera_motion_is_scenes11_like(tmp_path):
    from demon_data.cli import main
    from demon_data.inspection.stats import sample_statistics, summarise

    assert main(["synth", "--n", "48", "--out", str(tmp_path), "--size", "64x48", "--seed", "3", "--quiet",
                 "--workers", "0"]) == 0
    summary = summarise([sample_statistics(s) for s in iter_pair_samples(str(tmp_path))])
    # Table 1 (Scenes11): rotation 3.3 +- 2.1 deg, triangulation angle 5.3 +- 4.4 deg; 48 pairs give
    # a standard error of the mean of about 0.3 and 0.6 degrees.
    assert abs(summary["rotation_deg"]["mean"] - 3.3) < 1.2
    assert abs(summary["triangulation_deg"]["mean"] - 5.3) < 2.0


def test_warp_error_of_a_pair_with_occlusion_is_small_once_occluded_pixels_are_masked():
    """A textured wall seen by camera 1, and by camera 2 from behind a box camera 1 cannot see."""
    rng = np.random.default_rng(4)
    scene = sample_scene(rng, SynthSceneOptions(min_objects=2, max_objects=2))
    scene.box_centres = np.array([[0.0, 6.0, 3.0], [0.35, -1.0, 1.6]])  # the wall, the blocker
    scene.box_half_sizes = np.array([[20.0, 0.5, 3.0], [0.15, 0.1, 0.15]])
    scene.box_yaws = np.zeros(2)
    scene.sphere_centres, scene.sphere_radii = np.zeros((0, 3)), np.zeros(0)
    scene.sun = np.array([0.0, -0.6, 0.8])
    scene.texture.waves *= 0.3  # smooth enough not to alias at 64 x 48
    size, k = (64, 48), gn.demon_intrinsics(64, 48)
    r1, t1 = gn.look_at(np.array([0.0, 0.0, 1.6]), np.array([0.0, 12.0, 1.6]))
    r2, t2 = gn.look_at(np.array([0.3, -1.8, 1.6]), np.array([0.0, 12.0, 1.6]))
    depth1, depth2 = render_depth(scene, r1, t1, k, size)[0], render_depth(scene, r2, t2, k, size)[0]
    image1, image2 = (torch.from_numpy(render_image(scene, r, t, k, size) / 255.0).permute(2, 0, 1)[None]
                      for r, t in ((r1, t1), (r2, t2)))
    r12, t12 = gn.relative_motion(r1, t1, r2, t2)
    d1, d2, kt, rt, tt = (torch.from_numpy(np.asarray(a, np.float64))[None] for a in (depth1, depth2, k, r12, t12))
    inside = g.visibility_mask(d1, kt, rt, tt, (48, 64), margin=1.0)
    seen = g.visibility_mask(d1, kt, rt, tt, (48, 64), margin=1.0, depth2=d2)
    assert inside.float().mean() > 0.9 and 0.2 < (inside & ~seen).float().mean() < 0.7
    error = (g.warp(image2, g.depth_to_flow(d1, kt, rt, tt)) - image1).abs().mean(1)
    assert error[seen].mean() < 0.015
    assert error[inside].mean() > 3 * error[seen].mean()  # occluded pixels counted as errors
    assert g.photo_consistency_error(image1, image2, d1, kt, rt, tt, depth2=d2).item() < 0.015


def _previous_caster():
    """bench/synth.py's previous ray caster (every ray against every object, torch float64)."""
    from conftest import load_bench

    return load_bench("synth")


def _views(seed):
    """Both views of a proposed pair, and a camera among the objects (some reach behind it)."""
    from demon_data.synth.cameras import SynthCameraOptions, propose_pair

    rng = np.random.default_rng(seed)
    scene = sample_scene(rng)
    r1, t1, r2, t2 = propose_pair(rng, scene, SynthCameraOptions())
    eye = scene.object_centres[0] + np.array([0.9, 0.4, 0.5])
    return scene, [(r1, t1), (r2, t2), gn.look_at(eye, scene.object_centres[1])]


def test_culled_caster_gives_the_previous_casters_depth_normals_and_images(one_torch_thread):
    previous = _previous_caster()
    size = (64, 48)
    k = gn.demon_intrinsics(*size)
    for seed in range(4):
        scene, views = _views(seed)
        for r, t in views:
            depth, normals = render_depth(scene, r, t, k, size)
            old_depth, old_normals = previous.previous_render_depth(scene, r, t, k, size)
            np.testing.assert_array_equal(np.isinf(depth), np.isinf(old_depth))
            np.testing.assert_allclose(depth, old_depth, rtol=1e-6)
            np.testing.assert_allclose(normals, old_normals, atol=1e-6)
            image, old_image = render_image(scene, r, t, k, size), previous.previous_render_image(scene, r, t, k, size)
            assert np.abs(image.astype(int) - old_image).max() <= 1


def test_cast_of_arbitrary_rays_agrees_with_the_previous_caster(one_torch_thread):
    from demon_data.synth.raycast import cast

    previous = _previous_caster()
    scene = sample_scene(np.random.default_rng(5))
    rng = np.random.default_rng(6)
    origins = torch.from_numpy(rng.uniform([-5, -5, 0.1], [5, 5, 3], (2000, 3)))
    targets = scene.object_centres[rng.integers(len(scene.object_centres), size=2000)] + rng.normal(0, 0.3, (2000, 3))
    directions = torch.from_numpy((targets - origins.numpy()) * rng.uniform(0.2, 3, (2000, 1)))
    hits = cast(scene, origins, directions)
    distance, normal, surface = previous.previous_cast(scene, origins, directions)
    assert (hits.surface >= 1).float().mean() > 0.3  # rays aimed at objects, some starting inside
    assert torch.equal(hits.surface, surface)
    finite = torch.isfinite(distance)
    torch.testing.assert_close(hits.distance[finite], distance[finite], rtol=1e-9, atol=0)
    torch.testing.assert_close(hits.normal[finite], normal[finite], rtol=0, atol=1e-9)


def test_the_benchmark_swaps_in_the_previous_caster_for_every_ray_the_command_casts():
    """bench/synth.py's 'previous' rows time the previous caster: camera previews and pairs alike."""
    from demon_data.jobs import raycasters, synth

    previous = _previous_caster()
    with previous.previous_caster():
        assert synth.render_depth is raycasters.render_depth is previous.previous_render_depth
        assert raycasters.render_image is previous.previous_render_image
    assert synth.render_depth is raycasters.render_depth is render_depth and raycasters.render_image is render_image
