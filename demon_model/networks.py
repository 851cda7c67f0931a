"""DeMoN's networks: bootstrap net, iterative net and refinement net (paper Sec. 3).

Layer sizes follow supplementary A (Figs. 15-17) at ``width=1.0``; a smaller width scales
every channel count. All encoder-decoders but the refinement net work at a quarter of the
input resolution (64 x 48 for 256 x 192 input). Flow is normalised (x / W, y / H), depth
is inverse depth, motion is angle-axis rotation plus translation of view 2 relative to
view 1. Inputs that come from earlier predictions are detached, so every encoder-decoder
learns only from the losses on its own outputs (no backpropagation through iterations).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from demon_model import proposals
from demon_model.layers import ConvReLU, Predict, SeparableConv, UpConv, initialize, leaky, scaled

MOTION_GRID = (6, 8)  # the depth-motion encoder's bottleneck at 256 x 192 input


class Encoder(nn.Module):
    """Contracting part: separable conv pairs, stride 2 down to 1/32 of the input.

    ``extra_channels`` > 0 adds the branch that merges inputs from earlier predictions at
    1/4 resolution (``conv2_extra_inputs``), where the second conv's own width halves.
    """

    def __init__(self, cin: int, width: float, extra_channels: int = 0, last_kernel: int = 5):
        super().__init__()
        c = lambda n: scaled(n, width)  # noqa: E731
        self.conv1 = SeparableConv(cin, c(32), 9, 2)
        conv2_out = c(32) if extra_channels else c(64)
        self.conv2 = SeparableConv(c(32), conv2_out, 7, 2)
        self.extra = SeparableConv(extra_channels, c(32), 3, 1) if extra_channels else None
        self.conv2_1 = SeparableConv(conv2_out + (c(32) if extra_channels else 0), c(64), 3)
        self.conv3 = SeparableConv(c(64), c(128), 5, 2)
        self.conv3_1 = SeparableConv(c(128), c(128), 3)
        self.conv4 = SeparableConv(c(128), c(256), 5, 2)
        self.conv4_1 = SeparableConv(c(256), c(256), 3)
        self.conv5 = SeparableConv(c(256), c(512), last_kernel, 2)
        self.conv5_1 = SeparableConv(c(512), c(512), 3)
        self.channels = {2: c(64), 3: c(128), 4: c(256), 5: c(512)}

    def forward(self, x: torch.Tensor, extra: torch.Tensor | None = None) -> dict[int, torch.Tensor]:
        x = self.conv2(self.conv1(x))
        if self.extra is not None:
            x = torch.cat([x, self.extra(extra)], 1)
        f2 = self.conv2_1(x)
        f3 = self.conv3_1(self.conv3(f2))
        f4 = self.conv4_1(self.conv4(f3))
        f5 = self.conv5_1(self.conv5(f4))
        return {2: f2, 3: f3, 4: f4, 5: f5}


class Decoder(nn.Module):
    """Expanding part: up-convolutions from 1/32 to 1/4 with direct encoder connections.

    ``coarse_channels`` is the size of a prediction at 1/32 that is upsampled and fed in
    at 1/16 (the flow net's 8 x 6 flow); 0 for none.
    """

    def __init__(self, enc: dict[int, int], width: float, coarse_channels: int = 0):
        super().__init__()
        c = lambda n: scaled(n, width)  # noqa: E731
        self.coarse_up = UpConv(coarse_channels, coarse_channels, activate=False) if coarse_channels else None
        self.up4 = UpConv(enc[5], c(256))
        self.up3 = UpConv(c(256) + enc[4] + coarse_channels, c(128))
        self.up2 = UpConv(c(128) + enc[3], c(64))
        self.channels = c(64) + enc[2]

    def forward(self, feats: dict[int, torch.Tensor], coarse: torch.Tensor | None = None) -> torch.Tensor:
        parts = [self.up4(feats[5]), feats[4]]
        if self.coarse_up is not None:
            parts.append(self.coarse_up(coarse))
        x = torch.cat([self.up3(torch.cat(parts, 1)), feats[3]], 1)
        return torch.cat([self.up2(x), feats[2]], 1)


class FlowNet(nn.Module):
    """First encoder-decoder of a pair: optical flow and its confidence (Fig. 15).

    Outputs at 1/32 (``flow5``, ``conf5``) and 1/4 (``flow``, ``conf``) resolution.
    The iterative variant also sees the previous depth and normals, the flow they imply
    with the previous motion, and image 2 warped by that flow.
    """

    EXTRA = 1 + 3 + 2 + 3  # inverse depth, normals, flow from depth & motion, warped image 2

    def __init__(self, width: float, iterative: bool):
        super().__init__()
        self.iterative = iterative
        self.encoder = Encoder(6, width, self.EXTRA if iterative else 0)
        self.predict5 = Predict(self.encoder.channels[5], 4)
        self.decoder = Decoder(self.encoder.channels, width, coarse_channels=4)
        self.predict2 = Predict(self.decoder.channels, 4)

    def forward(self, pair: torch.Tensor, extra: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        feats = self.encoder(pair, extra)
        out5 = self.predict5(feats[5])
        out2 = self.predict2(self.decoder(feats, out5))
        return {"flow5": out5[:, :2], "conf5": out5[:, 2:], "flow": out2[:, :2], "conf": out2[:, 2:]}


class DepthMotionNet(nn.Module):
    """Second encoder-decoder: inverse depth, normals, motion and depth scale (Fig. 16).

    Extra inputs: image 2 warped by the flow, the flow with its confidence, and for the
    iterative variant the inverse depth triangulated from the flow and previous motion.
    Motion comes from three fully connected layers; the predicted scale s multiplies the
    decoder's inverse depth (paper Sec. 4). As in the released v2 networks, the fully
    connected layers see a motion branch of their own (three stride-2 convolutions from
    the 1/4-resolution features, where the flow enters) beside the bottleneck: a short
    path from the flow to the motion whose parameters the depth losses do not share.
    """

    def __init__(self, width: float, iterative: bool):
        super().__init__()
        self.iterative = iterative
        extra = 3 + 4 + (1 if iterative else 0)
        self.encoder = Encoder(6, width, extra, last_kernel=3)
        c = lambda n: scaled(n, width)  # noqa: E731
        self.motion_branch = nn.Sequential(SeparableConv(self.encoder.channels[2], c(64), 5, 2),
                                           SeparableConv(c(64), c(64), 5, 2), SeparableConv(c(64), c(64), 3, 2))
        self.motion_conv = ConvReLU(self.encoder.channels[5], c(64))
        self.fc1 = nn.Linear(2 * c(64) * MOTION_GRID[0] * MOTION_GRID[1], c(1024))
        self.fc2 = nn.Linear(c(1024), c(128))
        self.fc3 = nn.Linear(c(128), 6)
        self.scale_fc = nn.Sequential(nn.Linear(self.fc1.in_features, c(128)), nn.LeakyReLU(0.1), nn.Linear(c(128), 1))
        self.decoder = Decoder(self.encoder.channels, width)
        self.predict2 = Predict(self.decoder.channels, 4)

    def forward(self, pair: torch.Tensor, extra: torch.Tensor) -> dict[str, torch.Tensor]:
        feats = self.encoder(pair, extra)
        m = torch.cat([self.motion_branch(feats[2]), self.motion_conv(feats[5])], 1)
        m = F.adaptive_avg_pool2d(m, MOTION_GRID).flatten(1)
        motion = self.fc3(leaky(self.fc2(leaky(self.fc1(m)))))
        scale = self.scale_fc(m)[:, 0]
        out = self.predict2(self.decoder(feats))
        return {
            "depth": out[:, 0] * scale[:, None, None],
            "normals": out[:, 1:],
            "rotation": motion[:, :3],
            "translation": motion[:, 3:6],
            "scale": scale,
        }


class RefineNet(nn.Module):
    """Refinement net (Fig. 17): full-resolution inverse depth from image 1 and the
    nearest-neighbour-upsampled depth and normals."""

    def __init__(self, width: float):
        super().__init__()
        c = lambda n: scaled(n, width)  # noqa: E731
        self.conv0 = ConvReLU(3 + 1 + 3, c(32))
        self.conv1 = nn.Sequential(ConvReLU(c(32), c(64), stride=2), ConvReLU(c(64), c(64)))
        self.conv2 = nn.Sequential(ConvReLU(c(64), c(128), stride=2), ConvReLU(c(128), c(128)))
        self.up1 = UpConv(c(128), c(64))
        self.up0 = UpConv(c(64) + c(64), c(32))
        self.predict = Predict(c(32) + c(32), 1, hidden=16)

    def forward(self, image1: torch.Tensor, depth: torch.Tensor, normals: torch.Tensor) -> torch.Tensor:
        size = image1.shape[-2:]
        low = torch.cat([depth[:, None], normals], 1)
        x0 = self.conv0(torch.cat([image1, F.interpolate(low, size=size, mode="nearest")], 1))
        x1 = self.conv1(x0)
        x = torch.cat([self.up1(self.conv2(x1)), x1], 1)
        return self.predict(torch.cat([self.up0(x), x0], 1))[:, 0]


@dataclass
class Inputs:
    """Network inputs of one batch: images in [0, 1] (B,3,H,W) and normalised K (B,3,3)."""

    image1: torch.Tensor
    image2: torch.Tensor
    K: torch.Tensor

    def pair(self) -> torch.Tensor:
        return torch.cat([self.image1, self.image2], 1) - 0.5

    def image2_low(self) -> torch.Tensor:
        """Image 2 at the encoder-decoders' resolution (1/4), area-averaged."""
        return F.avg_pool2d(self.image2, 4) - 0.5

    def index(self, idx) -> "Inputs":
        return Inputs(self.image1[idx], self.image2[idx], self.K[idx])

    @staticmethod
    def cat(items: list["Inputs"]) -> "Inputs":
        return Inputs(*(torch.cat([getattr(i, f) for i in items]) for f in ("image1", "image2", "K")))


class DeMoN(nn.Module):
    """The whole chain: bootstrap pair, iterative pair (shared over iterations), refinement."""

    def __init__(self, width: float = 0.25):
        super().__init__()
        self.width = width
        self.flow1 = FlowNet(width, iterative=False)
        self.dm1 = DepthMotionNet(width, iterative=False)
        self.flow2 = FlowNet(width, iterative=True)
        self.dm2 = DepthMotionNet(width, iterative=True)
        self.refine = RefineNet(width)
        initialize(self)

    def parts(self) -> dict[str, nn.Module]:
        return {"flow1": self.flow1, "dm1": self.dm1, "flow2": self.flow2, "dm2": self.dm2, "refine": self.refine}

    def bootstrap_flow(self, x: Inputs) -> dict[str, torch.Tensor]:
        return self.flow1(x.pair())

    def bootstrap_depth_motion(self, x: Inputs, flow: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return self.dm1(x.pair(), proposals.depth_motion_extra(x, flow))

    def iterative_flow(self, x: Inputs, prev: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return self.flow2(x.pair(), proposals.flow_extra(x, prev))

    def iterative_depth_motion(self, x: Inputs, flow: dict[str, torch.Tensor], prev: dict[str, torch.Tensor]):
        return self.dm2(x.pair(), proposals.depth_motion_extra(x, flow, prev))

    def refine_depth(self, x: Inputs, prev: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.refine(x.image1 - 0.5, prev["depth"].detach(), prev["normals"].detach())

    def forward(self, x: Inputs, iterations: int = 3) -> dict[str, torch.Tensor]:
        """Inference: bootstrap, ``iterations`` iterative steps, refinement.

        Returns the last flow (with confidence), depth, normals, motion and the refined
        full-resolution inverse depth ``depth_full``.
        """
        flow = self.bootstrap_flow(x)
        state = self.bootstrap_depth_motion(x, flow)
        for _ in range(iterations):
            flow = self.iterative_flow(x, state)
            state = self.iterative_depth_motion(x, flow, state)
        return {**flow, **state, "depth_full": self.refine_depth(x, state)}


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
