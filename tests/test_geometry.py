"""The shared camera math against analytic cases and against itself (round trips)."""

import math

import numpy as np
import pytest
import torch

from demon_data import geometry as g
from demon_data.geometry import np as gn


def _random_rotations(n, max_angle, generator):
    axis = torch.randn(n, 3, generator=generator, dtype=torch.float64)
    axis = axis / axis.norm(dim=-1, keepdim=True)
    angle = torch.rand(n, 1, generator=generator, dtype=torch.float64) * max_angle
    return axis * angle


def _bumpy_depth(batch, height, width, generator, dtype=torch.float64):
    y, x = torch.meshgrid(torch.linspace(0, 1, height), torch.linspace(0, 1, width), indexing="ij")
    phase = torch.rand(batch, 1, 1, generator=generator) * 6
    depth = 3 + torch.sin(4 * x + phase) + 0.5 * torch.cos(5 * y)
    return depth.to(dtype)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_angle_axis_round_trip_including_small_and_near_pi(dtype):
    gen = torch.Generator().manual_seed(0)
    aa = torch.cat([
        _random_rotations(64, math.pi * 0.999, gen),
        _random_rotations(8, 1e-6, gen),
        torch.tensor([[math.pi - 1e-7, 0, 0], [0, 0, 0], [0.0, math.pi / math.sqrt(2) - 1e-5, math.pi / math.sqrt(2)]]).double(),
    ]).to(dtype)
    r = g.angle_axis_to_matrix(aa)
    eye = torch.eye(3, dtype=dtype).expand_as(r)
    tol = 1e-5 if dtype == torch.float32 else 1e-10
    assert torch.allclose(r @ r.transpose(-1, -2), eye, atol=tol * 10)
    assert torch.allclose(torch.linalg.det(r), torch.ones(len(aa), dtype=dtype), atol=tol * 10)
    back = g.matrix_to_angle_axis(r)
    assert torch.allclose(g.angle_axis_to_matrix(back), r, atol=tol * 100)
    assert torch.allclose(g.rotation_angle(r), aa.norm(dim=-1), atol=tol * 1000)


def test_rotation_about_z_matches_hand_computation():
    r = g.angle_axis_to_matrix(torch.tensor([[0, 0, math.pi / 2]], dtype=torch.float64))[0]
    assert torch.allclose(r @ torch.tensor([1.0, 0, 0], dtype=torch.float64), torch.tensor([0.0, 1, 0], dtype=torch.float64))


def test_relative_motion_maps_camera1_points_to_camera2():
    gen = torch.Generator().manual_seed(1)
    r1, r2 = g.angle_axis_to_matrix(_random_rotations(2, 3.0, gen))
    t1, t2 = torch.randn(2, 3, generator=gen, dtype=torch.float64)
    world = torch.randn(10, 3, generator=gen, dtype=torch.float64)
    r12, t12 = g.relative_motion(r1, t1, r2, t2)
    cam1 = world @ r1.T + t1
    cam2 = world @ r2.T + t2
    assert torch.allclose(cam1 @ r12.T + t12, cam2)
    assert torch.allclose(g.baseline(t12[None]), (g.camera_center(r1, t1) - g.camera_center(r2, t2)).norm()[None])
    r21, t21 = g.inverse_motion(r12, t12)
    assert torch.allclose(cam2 @ r21.T + t21, cam1)


def test_look_at_points_the_optical_axis_with_image_up_towards_world_up():
    eye = torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64)
    target = torch.tensor([4.0, 2.0, 3.0], dtype=torch.float64)
    r, t = g.look_at(eye, target)
    target_cam = r @ target + t
    assert torch.allclose(target_cam[:2], torch.zeros(2, dtype=torch.float64), atol=1e-12) and target_cam[2] > 0
    above = r @ torch.tensor([4.0, 2.0, 4.0], dtype=torch.float64) + t
    assert above[1] < 0  # world up is image up (-y)


def test_blender_camera_conversion_looks_down_minus_z():
    # A Blender camera at the origin with identity rotation looks down world -Z.
    camera_to_world = torch.eye(4, dtype=torch.float64)
    r, t = g.pose_from_camera_to_world(g.blender_to_opencv_camera_to_world(camera_to_world))
    point = r @ torch.tensor([0.0, 0.0, -5.0], dtype=torch.float64) + t
    assert torch.allclose(point, torch.tensor([0.0, 0.0, 5.0], dtype=torch.float64))
    up = r @ torch.tensor([0.0, 1.0, -5.0], dtype=torch.float64) + t
    assert up[1] < 0


def test_demon_intrinsics_at_the_documented_sizes():
    k = g.demon_intrinsics(256, 192)
    assert k[0, 0].item() == pytest.approx(228.137, abs=1e-3) and k[1, 1].item() == pytest.approx(228.137, abs=1e-3)
    assert (k[0, 2].item(), k[1, 2].item()) == (128.0, 96.0)
    assert g.demon_intrinsics(640, 480)[0, 0].item() == pytest.approx(570.342, abs=1e-3)
    assert torch.allclose(g.denormalize_intrinsics(g.normalize_intrinsics(k, 256, 192), 256, 192), k)


def test_fronto_parallel_plane_projects_back_to_pixel_centres():
    k = g.demon_intrinsics(32, 24)[None]
    depth = torch.full((1, 24, 32), 2.5, dtype=torch.float64)
    points = g.backproject(depth, k)
    assert torch.allclose(points[..., 2], depth)
    pixels, z = g.project(points, k)
    assert torch.allclose(pixels[0], g.pixel_grid(24, 32))
    # The principal point is the image centre: the point on the optical axis lies between 4 pixels.
    assert torch.allclose(points[0, 11:13, 15:17, :2].mean((0, 1)), torch.zeros(2, dtype=torch.float64))


def test_pure_rotation_flow_is_independent_of_depth_and_triangulation_is_undefined():
    gen = torch.Generator().manual_seed(2)
    k = g.demon_intrinsics(40, 30)[None]
    r = g.angle_axis_to_matrix(torch.tensor([[0.01, -0.02, 0.005]], dtype=torch.float64))
    t = torch.zeros(1, 3, dtype=torch.float64)
    near = g.depth_to_flow(_bumpy_depth(1, 30, 40, gen), k, r, t)
    far = g.depth_to_flow(torch.full((1, 30, 40), float("inf"), dtype=torch.float64), k, r, t)
    assert torch.allclose(near, far)
    assert torch.isnan(g.flow_to_depth(near, k, r, t)).all()


def test_pure_translation_along_x_gives_disparity_f_b_over_z():
    k = g.demon_intrinsics(40, 30)[None]
    r = torch.eye(3, dtype=torch.float64)[None]
    t = torch.tensor([[-0.2, 0.0, 0.0]], dtype=torch.float64)  # camera 2 is 0.2 to the right
    depth = torch.full((1, 30, 40), 4.0, dtype=torch.float64)
    flow = g.depth_to_flow(depth, k, r, t)
    assert torch.allclose(flow[:, 0], torch.full_like(depth, -k[0, 0, 0].item() * 0.2 / 4.0))
    assert torch.allclose(flow[:, 1], torch.zeros_like(depth))
    # On the row through the principal point, the angle is atan(x / z) - atan((x - b) / z).
    k_odd = torch.tensor([[[30.0, 0, 20], [0, 30.0, 15.5], [0, 0, 1]]], dtype=torch.float64)
    angles = g.triangulation_angles(torch.full((1, 31, 40), 4.0, dtype=torch.float64), k_odd, r, t)[0, 15]
    x = (torch.arange(40, dtype=torch.float64) + 0.5 - 20) / 30.0 * 4.0
    assert torch.allclose(angles, torch.atan(x / 4.0) - torch.atan((x - 0.2) / 4.0))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_depth_flow_depth_round_trip(dtype):
    gen = torch.Generator().manual_seed(3)
    k = g.demon_intrinsics(64, 48, dtype=dtype)[None].repeat(3, 1, 1)
    r = g.angle_axis_to_matrix(_random_rotations(3, 0.1, gen)).to(dtype)
    t = (torch.randn(3, 3, generator=gen, dtype=torch.float64) * 0.3).to(dtype)
    depth = _bumpy_depth(3, 48, 64, gen, dtype)
    depth[0, :5] = float("inf")
    depth[1, :, :3] = 0
    flow = g.depth_to_flow(depth, k, r, t)
    assert torch.isnan(flow[1, :, :, :3]).all()
    back = g.flow_to_depth(flow, k, r, t)
    finite = g.valid_depth(depth)
    relative = ((back - depth).abs() / depth)[finite]
    assert relative.max() < (1e-4 if dtype == torch.float32 else 1e-9)
    assert (g.flow_to_inverse_depth(flow, k, r, t)[0, :5].abs() < 1e-4).all()  # sky: inverse depth 0


def test_flow_off_the_epipolar_line_is_projected_before_triangulation():
    gen = torch.Generator().manual_seed(4)
    k = g.demon_intrinsics(32, 24)[None]
    r = g.angle_axis_to_matrix(_random_rotations(1, 0.05, gen))
    t = torch.tensor([[0.3, 0.05, 0.02]], dtype=torch.float64)
    depth = _bumpy_depth(1, 24, 32, gen)
    flow = g.depth_to_flow(depth, k, r, t)
    # Move every end point perpendicular to its epipolar line: depth must not change.
    a = torch.einsum("bij,bjk,bhwk->bhwi", k, r, g.pixel_rays(k, 24, 32))
    b = (k @ t[..., None])[..., 0][:, None, None].expand_as(a)
    line = torch.linalg.cross(a, b, dim=-1)[..., :2]
    normal = (line / line.norm(dim=-1, keepdim=True)).permute(0, 3, 1, 2)
    back = g.flow_to_depth(flow + 0.7 * normal, k, r, t)
    assert torch.allclose(back, depth, rtol=1e-8)


def test_warping_image2_with_true_flow_reproduces_image1_where_visible():
    # A textured plane seen from two cameras: image i samples the texture at the plane point.
    k = g.demon_intrinsics(64, 48)[None]
    r = g.angle_axis_to_matrix(torch.tensor([[0.0, 0.03, 0.0]], dtype=torch.float64))
    t = torch.tensor([[-0.2, 0.0, 0.05]], dtype=torch.float64)

    def render(r_cam, t_cam):
        rays = g.pixel_rays(k, 48, 64)
        # camera-to-world: X_w = R^T (X_c - t); plane z_world = 3 in view 1's frame
        centre = g.camera_center(r_cam, t_cam)
        dirs = torch.einsum("bji,bhwj->bhwi", r_cam, rays)
        s = (3 - centre[:, None, None, 2]) / dirs[..., 2]
        hit = centre[:, None, None, :] + s[..., None] * dirs
        texture = 0.5 + 0.25 * torch.sin(6 * hit[..., 0]) + 0.25 * torch.cos(7 * hit[..., 1])
        return texture[:, None], s * 1.0  # z_cam = s because ray z = 1 ... in camera frame
    identity = torch.eye(3, dtype=torch.float64)[None]
    image1, _ = render(identity, torch.zeros(1, 3, dtype=torch.float64))
    image2, _ = render(r, t)
    depth1 = torch.full((1, 48, 64), 3.0, dtype=torch.float64)
    warped = g.warp(image2, g.depth_to_flow(depth1, k, r, t))
    visible = g.visibility_mask(depth1, k, r, t, (48, 64), margin=1.0)
    assert visible.float().mean() > 0.6
    assert (warped - image1)[:, 0][visible].abs().mean() < 2e-3
    error = g.photo_consistency_error(image1, image2, depth1, k, r, t)
    assert error.item() < 3e-3
    wrong = g.photo_consistency_error(image1, image2, depth1 * 0.7, k, r, t)
    assert wrong.item() > 10 * error.item()
    dimmer = g.photo_consistency_error(image1, image2 * 0.8, depth1, k, r, t, gain_correction=True)
    assert dimmer.item() < 3e-3


def test_normals_of_a_tilted_plane_point_to_the_camera():
    k = g.demon_intrinsics(48, 36)[None]
    rays = g.pixel_rays(k, 36, 48)
    n = torch.tensor([0.3, -0.2, -1.0], dtype=torch.float64)
    n = n / n.norm()
    # Plane n . X = -2 (in front of the camera): depth z = -2 / (n . ray)
    depth = -2.0 / (rays @ n)
    normals = g.depth_to_normals(depth, k)
    inner = normals[0, :, 1:-1, 1:-1].reshape(3, -1)
    assert torch.allclose(inner, n[:, None].expand_as(inner), atol=1e-9)
    assert (normals[0, :, 0] == 0).all()


def test_visibility_of_a_sideways_move():
    k = g.demon_intrinsics(40, 30)[None]
    r = torch.eye(3, dtype=torch.float64)[None]
    depth = torch.full((1, 30, 40), 2.0, dtype=torch.float64)
    depth[:, :, :4] = 0  # no measurement: not counted
    shift = 10 * 2.0 / k[0, 0, 0].item()  # moves the image by 10 pixels
    t = torch.tensor([[-shift, 0.0, 0.0]], dtype=torch.float64)
    assert g.visible_fraction(depth, k, r, t, (30, 40)).item() == pytest.approx(30 / 36)  # columns 4-9 leave the image
    behind = torch.tensor([[0.0, 0.0, -5.0]], dtype=torch.float64)
    assert g.visible_fraction(depth, k, r, behind, (30, 40)).item() == 0


def test_depth_consistency_detects_a_wrong_depth_map():
    gen = torch.Generator().manual_seed(5)
    k = g.demon_intrinsics(40, 30)[None]
    r = torch.eye(3, dtype=torch.float64)[None]
    t = torch.tensor([[0.0, 0.0, 0.5]], dtype=torch.float64)  # camera 2 steps back by 0.5
    depth1 = torch.full((1, 30, 40), 3.0, dtype=torch.float64)
    depth2 = torch.full((1, 30, 40), 3.5, dtype=torch.float64)
    consistent, finite = g.depth_consistency(depth1, depth2, k, r, t)
    assert consistent.item() == 1.0 and finite.item() > 0.7
    consistent, _ = g.depth_consistency(depth1, depth2 * 1.3, k, r, t)
    assert consistent.item() == 0.0


def test_optical_axis_angle():
    r = g.angle_axis_to_matrix(torch.tensor([[0.0, 0.3, 0.0], [0.0, 0.0, 0.3]], dtype=torch.float64))
    assert torch.allclose(g.optical_axis_angle(r), torch.tensor([0.3, 0.0], dtype=torch.float64), atol=1e-7)


def test_resampling_to_demon_intrinsics_keeps_the_3d_points():
    # A 640x480 TUM-like camera with an off-centre, fractional principal point.
    k = np.array([[525.0, 0, 319.5 + 0.5], [0, 525.0, 239.5 + 0.5], [0, 0, 1]])
    k[0, 2] += 0.6
    height, width = 480, 640
    yy, xx = np.mgrid[0:height, 0:width]
    depth = (2 + 0.5 * np.sin(xx / 50.0) + 0.3 * np.cos(yy / 40.0)).astype(np.float32)
    image = (np.stack([xx % 256, yy % 256, (xx + yy) % 256], -1)).astype(np.uint8)
    out_image, out_depth, out_k = g.resample_to_intrinsics(image, depth, k, (256, 192))
    assert out_image.shape == (192, 256, 3) and out_depth.shape == (192, 256)
    assert np.allclose(out_k, g.demon_intrinsics(256, 192).numpy())
    # Each output pixel's 3-D point must be the source's 3-D point at the same ray.
    points = gn.backproject(out_depth.astype(np.float64), out_k)
    valid = out_depth > 0
    pixels = points[..., :2] / points[..., 2:] * np.array([k[0, 0], k[1, 1]]) + k[:2, 2]
    source_depth = depth[np.floor(pixels[..., 1]).astype(int).clip(0, height - 1), np.floor(pixels[..., 0]).astype(int).clip(0, width - 1)]
    assert valid.mean() > 0.9
    assert np.abs(source_depth[valid] - out_depth[valid]).max() < 1e-6
    # The centre ray of the output (principal point) lands on the source principal point.
    assert np.allclose(pixels[95:97, 127:129].mean((0, 1)), k[:2, 2], atol=1e-6)


def test_resampling_pads_with_grey_and_unknown_depth_when_the_source_is_too_narrow():
    k = np.array([[100.0, 0, 50], [0, 100.0, 50], [0, 0, 1]])
    image = np.full((100, 100, 3), 200, np.uint8)
    depth = np.ones((100, 100), np.float32)
    out_image, out_depth, _ = g.resample_to_intrinsics(image, depth, k, (256, 192))
    assert out_depth[0, 0] == 0 and out_image[0, 0, 0] == 128
    assert out_depth[96, 128] == 1 and out_image[96, 128, 0] == 200


def test_numpy_wrappers_match_the_torch_functions():
    gen = torch.Generator().manual_seed(6)
    k = g.demon_intrinsics(16, 12)
    r = g.angle_axis_to_matrix(_random_rotations(1, 0.1, gen))[0]
    t = torch.tensor([0.1, 0.0, 0.02], dtype=torch.float64)
    depth = _bumpy_depth(1, 12, 16, gen)[0]
    expected = g.depth_to_flow(depth[None], k[None], r[None], t[None])[0].numpy()
    assert np.array_equal(gn.depth_to_flow(depth.numpy(), k.numpy(), r.numpy(), t.numpy()), expected)


def test_quaternion_of_a_quarter_turn_about_z_matches_angle_axis():
    half = math.pi / 4
    q = torch.tensor([[math.cos(half), 0, 0, math.sin(half)], [2.0, 0, 0, 0]], dtype=torch.float64)
    expected = g.angle_axis_to_matrix(torch.tensor([[0, 0, math.pi / 2], [0, 0, 0]], dtype=torch.float64))
    assert torch.allclose(g.quaternion_to_matrix(q), expected, atol=1e-12)


def test_an_object_only_camera_2_sees_hides_what_it_covers():
    k = g.demon_intrinsics(40, 30)[None]
    r = torch.eye(3, dtype=torch.float64)[None]
    depth1 = torch.full((1, 30, 40), 2.0, dtype=torch.float64)
    depth1[:, :, :4] = 0  # no measurement: not counted
    shift = 10.25 * 2.0 / k[0, 0, 0].item()  # view-1 pixel centre c + 0.5 lands at x = c - 9.75
    t = torch.tensor([[-shift, 0.0, 0.0]], dtype=torch.float64)
    depth2 = torch.full((1, 30, 40), 2.0, dtype=torch.float64)
    depth2[:, :, 20:] = 0.5  # a slab right in front of camera 2, outside view 1
    assert g.visible_fraction(depth1, k, r, t, (30, 40)).item() == pytest.approx(30 / 36)
    # Visible: columns 10..30, whose projections have a plane pixel among the two view-2 columns
    # around them (c - 11 and c - 10): an occluding edge is resolved to one pixel.
    assert g.visible_fraction(depth1, k, r, t, (30, 40), depth2=depth2).item() == pytest.approx(21 / 36)
    depth2[:, :, 20:] = 0  # unknown depth 2 never occludes
    assert g.visible_fraction(depth1, k, r, t, (30, 40), depth2=depth2).item() == pytest.approx(30 / 36)
    depth2[:, :, 20:] = 2.0 * (1 - g.OCCLUSION_TOLERANCE / 2)  # nearer by less than the tolerance
    assert g.visible_fraction(depth1, k, r, t, (30, 40), depth2=depth2).item() == pytest.approx(30 / 36)


def test_a_surface_at_grazing_angles_does_not_occlude_itself():
    # A ground plane 1.5 below both cameras, seen almost edge-on towards the horizon.
    k = g.demon_intrinsics(64, 48)[None]
    r = g.angle_axis_to_matrix(torch.tensor([[0.04, -0.03, 0.02]], dtype=torch.float64))
    t = torch.tensor([[0.4, -0.1, -0.3]], dtype=torch.float64)
    normal, offset = torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64), 1.5  # y down: n . X = 1.5

    def plane_depth(normal_cam, offset_cam):
        along = g.pixel_rays(k, 48, 64) @ normal_cam
        return torch.where(along > 0, offset_cam / along.clamp_min(1e-12), torch.full_like(along, math.inf))

    depth1 = plane_depth(normal, offset)
    normal2 = r[0] @ normal
    depth2 = plane_depth(normal2, offset + float(normal2 @ t[0]))
    inside = g.visibility_mask(depth1, k, r, t, (48, 64))
    assert inside.sum() > 1000 and (depth1[inside] > 20).any()  # far, grazing ground is included
    exact = g.visibility_mask(depth1, k, r, t, (48, 64), depth2=depth2, tolerance=1e-9)
    assert torch.equal(exact, inside)
