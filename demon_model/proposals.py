"""Inputs the encoder-decoders build from earlier predictions (supplementary A).

Adapters between the network's parametrisation (inverse depth, normalised flow,
angle-axis rotation, normalised intrinsics) and the shared camera math in
``demon_data.geometry``, which does the actual warping, flow-from-depth and triangulation.
Everything returned here is detached: no gradient flows back into earlier predictions,
and computed in float32 even inside a mixed-precision region (pixel coordinates need it).
"""

from __future__ import annotations

import functools

import torch

from demon_data import geometry

MAX_PROPOSAL_FLOW = 1.0  # normalised; larger flows (bad early motion) are zeroed, as in the released code


def intrinsics_at(K_normalized: torch.Tensor, height: int, width: int) -> torch.Tensor:
    return geometry.denormalize_intrinsics(K_normalized, width, height)


def flow_from_inverse_depth(inv_depth, K_normalized, rotation, translation) -> torch.Tensor:
    """Normalised flow (B,2,h,w) implied by inverse depth (B,h,w) and motion.

    Inverse depth <= 0 is treated as a point at infinity (flow of the rotation alone).
    Undefined or implausibly large flow becomes 0.
    """
    h, w = inv_depth.shape[-2:]
    depth = 1.0 / inv_depth.clamp_min(0)
    R = geometry.angle_axis_to_matrix(rotation)
    flow = geometry.normalize_flow(geometry.depth_to_flow(depth, intrinsics_at(K_normalized, h, w), R, translation))
    ok = torch.isfinite(flow).all(1, keepdim=True) & (flow.norm(dim=1, keepdim=True) < MAX_PROPOSAL_FLOW)
    return torch.where(ok, flow, torch.zeros_like(flow))


def inverse_depth_from_flow(flow, K_normalized, rotation, translation) -> torch.Tensor:
    """Inverse depth (B,h,w) triangulated from normalised flow and motion; 0 where undefined."""
    h, w = flow.shape[-2:]
    R = geometry.angle_axis_to_matrix(rotation)
    xi = geometry.flow_to_inverse_depth(geometry.denormalize_flow(flow), intrinsics_at(K_normalized, h, w), R, translation)
    return torch.nan_to_num(xi, nan=0.0, posinf=0.0, neginf=0.0)


def warp_normalized(image, flow) -> torch.Tensor:
    """``image`` (B,C,h,w) sampled at p + flow for normalised flow at the same size."""
    return geometry.warp(image, geometry.denormalize_flow(flow))


def _exact(fn):
    """Run without gradients and without autocast."""

    @functools.wraps(fn)
    def wrapper(x, *args):
        with torch.no_grad(), torch.autocast(x.image1.device.type, enabled=False):
            return fn(x, *args)

    return wrapper


@_exact
def flow_extra(x, prev: dict) -> torch.Tensor:
    """Iterative flow net inputs: image 2 warped by the flow from the previous depth and
    motion, that flow, the previous inverse depth and normals (B,9,h,w)."""
    inv_depth = prev["depth"].float()
    flow = flow_from_inverse_depth(inv_depth, x.K.float(), prev["rotation"].float(), prev["translation"].float())
    image2 = x.image2_low()
    return torch.cat([warp_normalized(image2, flow.to(image2.dtype)), flow, inv_depth[:, None], prev["normals"].float()], 1)


@_exact
def depth_motion_extra(x, flow_out: dict, prev: dict | None = None) -> torch.Tensor:
    """Depth-motion net inputs: image 2 warped by the flow, flow and confidence, and for
    the iterative net the inverse depth from that flow and the previous motion."""
    flow = flow_out["flow"].float()
    image2 = x.image2_low()
    parts = [warp_normalized(image2, flow.to(image2.dtype)), flow, flow_out["conf"].float()]
    if prev is not None:
        rotation, translation = prev["rotation"].float(), prev["translation"].float()
        parts.append(inverse_depth_from_flow(flow, x.K.float(), rotation, translation)[:, None])
    return torch.cat(parts, 1)
