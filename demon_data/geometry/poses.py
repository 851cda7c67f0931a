"""Pose algebra in the OpenCV camera convention (docs/conventions.md, Cameras).

A pose is world-to-camera, ``X_cam = R @ X_world + t``. All functions accept any
leading batch dimensions and work in float32 or float64 on any device.
"""

from __future__ import annotations

import torch

_SMALL_ANGLE = 1e-4


def skew(v: torch.Tensor) -> torch.Tensor:
    """The cross-product matrix ``[v]_x`` of vectors ``v[..., 3]``."""
    zero = torch.zeros_like(v[..., 0])
    x, y, z = v.unbind(-1)
    rows = [
        torch.stack([zero, -z, y], -1),
        torch.stack([z, zero, -x], -1),
        torch.stack([-y, x, zero], -1),
    ]
    return torch.stack(rows, -2)


def angle_axis_to_matrix(angle_axis: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula: angle-axis ``[..., 3]`` (angle = norm, radians) to ``[..., 3, 3]``."""
    theta2 = (angle_axis * angle_axis).sum(-1, keepdim=True)[..., None]
    theta = theta2.sqrt()
    small = theta < _SMALL_ANGLE
    safe_theta = torch.where(small, torch.ones_like(theta), theta)
    a = torch.where(small, 1 - theta2 / 6, torch.sin(safe_theta) / safe_theta)
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(safe_theta)) / (safe_theta * safe_theta))
    k = skew(angle_axis)
    eye = torch.eye(3, dtype=angle_axis.dtype, device=angle_axis.device).expand_as(k)
    return eye + a * k + b * (k @ k)


def matrix_to_angle_axis(rotation: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`angle_axis_to_matrix`, stable near 0 and near pi."""
    r = rotation
    v = torch.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1)
    sin2 = v.norm(dim=-1)  # 2 sin(theta)
    cos = (r.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2
    theta = torch.atan2(sin2 / 2, cos)
    small = sin2 < 2 * _SMALL_ANGLE
    # Away from pi: axis = v / (2 sin theta).
    factor = torch.where(small, 0.5 + theta * theta / 12, theta / torch.where(small, torch.ones_like(sin2), sin2))
    generic = v * factor[..., None]
    # Near pi, sin theta vanishes; read the axis off n n^T = (sym(R) - cos I) / (1 - cos).
    eye = torch.eye(3, dtype=r.dtype, device=r.device)
    symmetric = (r + r.transpose(-1, -2)) / 2
    outer = (symmetric - cos[..., None, None] * eye) / (1 - cos).clamp_min(1e-12)[..., None, None]
    column = outer.diagonal(dim1=-2, dim2=-1).argmax(-1)
    axis = torch.take_along_dim(outer, column[..., None, None].expand(*column.shape, 3, 1), dim=-1)[..., 0]
    axis = axis / axis.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    sign = torch.where((axis * v).sum(-1, keepdim=True) < 0, -1.0, 1.0).to(r.dtype)
    near_pi = small & (cos < 0)
    return torch.where(near_pi[..., None], axis * sign * theta[..., None], generic)


def rotation_angle(rotation: torch.Tensor) -> torch.Tensor:
    """Rotation angle in radians of ``[..., 3, 3]`` rotation matrices."""
    return matrix_to_angle_axis(rotation).norm(dim=-1)


def relative_motion(r1, t1, r2, t2):
    """Motion from view 1 to view 2: ``X_cam2 = R12 @ X_cam1 + t12``."""
    r12 = r2 @ r1.transpose(-1, -2)
    t12 = t2 - (r12 @ t1[..., None])[..., 0]
    return r12, t12


def inverse_motion(r12, t12):
    """The motion from view 2 back to view 1."""
    r21 = r12.transpose(-1, -2)
    return r21, -(r21 @ t12[..., None])[..., 0]


def compose_pose(r, t, r_delta, t_delta):
    """The pose ``(R_delta R, R_delta t + t_delta)``: first ``(R, t)``, then the delta motion."""
    return r_delta @ r, (r_delta @ t[..., None])[..., 0] + t_delta


def camera_center(r, t):
    """Camera centre in world coordinates, ``C = -R^T t``."""
    return -(r.transpose(-1, -2) @ t[..., None])[..., 0]


def look_at(eye, target, up=None):
    """World-to-camera pose of an OpenCV camera at ``eye`` whose optical axis points at ``target``.

    ``up`` (default world +z) fixes the roll: image "up" (-y) points as near to it as possible.
    """
    eye = torch.as_tensor(eye)
    target = torch.as_tensor(target, dtype=eye.dtype, device=eye.device)
    if up is None:
        up = torch.tensor([0.0, 0.0, 1.0], dtype=eye.dtype, device=eye.device).expand_as(eye)
    up = torch.as_tensor(up, dtype=eye.dtype, device=eye.device)
    forward = target - eye
    forward = forward / forward.norm(dim=-1, keepdim=True)
    right = torch.linalg.cross(forward, up.expand_as(forward), dim=-1)
    right = right / right.norm(dim=-1, keepdim=True)
    down = torch.linalg.cross(forward, right, dim=-1)
    r = torch.stack([right, down, forward], -2)
    return r, -(r @ eye[..., None])[..., 0]


def pose_from_camera_to_world(camera_to_world):
    """World-to-camera ``(R, t)`` from a camera-to-world ``[..., 3 or 4, 4]`` matrix."""
    rotation = camera_to_world[..., :3, :3].transpose(-1, -2)
    return rotation, -(rotation @ camera_to_world[..., :3, 3:4])[..., 0]


def blender_to_opencv_camera_to_world(camera_to_world):
    """Blender cameras look down local -Z with +Y up; OpenCV's look down +Z with +Y down."""
    flip = torch.tensor([1.0, -1.0, -1.0], dtype=camera_to_world.dtype, device=camera_to_world.device)
    out = camera_to_world.clone()
    out[..., :3, :3] = camera_to_world[..., :3, :3] * flip
    return out


def quaternion_to_matrix(quaternion: torch.Tensor) -> torch.Tensor:
    """Rotation ``[..., 3, 3]`` of Hamilton quaternions ``[..., 4]`` ordered (w, x, y, z).

    The quaternion is normalised first. (TUM lists qx qy qz qw: reorder before calling.)
    """
    q = quaternion / quaternion.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    rows = [
        torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        torch.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        torch.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ]
    return torch.stack(rows, -2)
