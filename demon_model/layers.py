"""Building blocks of DeMoN's encoder-decoders (supplementary A, Figs. 15-17)."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

LEAKY_SLOPE = 0.1


def scaled(channels: int, width: float) -> int:
    """Channel count under the width multiplier (at least 4 so no layer vanishes)."""
    return max(4, int(round(channels * width)))


def leaky(x: torch.Tensor) -> torch.Tensor:
    return F.leaky_relu(x, LEAKY_SLOPE)


class SeparableConv(nn.Module):
    """A k x 1 convolution followed by a 1 x k one, each with a leaky ReLU.

    The stride is split the same way (s x 1, then 1 x s), so a pair covers a k x k window
    with 2k instead of k^2 weights per channel pair, as in the paper's encoders.
    """

    def __init__(self, cin: int, cout: int, k: int, stride: int = 1):
        super().__init__()
        pad = k // 2
        self.conv_y = nn.Conv2d(cin, cout, (k, 1), stride=(stride, 1), padding=(pad, 0))
        self.conv_x = nn.Conv2d(cout, cout, (1, k), stride=(1, stride), padding=(0, pad))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return leaky(self.conv_x(leaky(self.conv_y(x))))


class ConvReLU(nn.Sequential):
    """A plain k x k convolution with a leaky ReLU (refinement net, prediction heads)."""

    def __init__(self, cin: int, cout: int, k: int = 3, stride: int = 1):
        super().__init__(nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2), nn.LeakyReLU(LEAKY_SLOPE))


class UpConv(nn.Module):
    """Stride-2 transposed convolution (4 x 4) that exactly doubles the size."""

    def __init__(self, cin: int, cout: int, activate: bool = True):
        super().__init__()
        self.conv = nn.ConvTranspose2d(cin, cout, 4, stride=2, padding=1)
        self.activate = activate

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.conv(x)
        return leaky(y) if self.activate else y


class Predict(nn.Sequential):
    """Prediction head: a 3 x 3 conv with leaky ReLU, then a linear 3 x 3 conv."""

    def __init__(self, cin: int, cout: int, hidden: int = 24):
        super().__init__(ConvReLU(cin, hidden), nn.Conv2d(hidden, cout, 3, padding=1))


def initialize(module: nn.Module) -> None:
    """The released code's initialisation (``v2/helpers.py``): convolutions and
    up-convolutions from a truncated normal with variance 2 / fan-in (He et al.), fully
    connected layers Glorot-uniform, all biases zero.

    PyTorch's default (variance 1 / (3 fan-in), random biases) shrinks the part of the
    activations that depends on the input about 2.5x per layer; after the ~20 layers of
    an encoder the motion head saw a constant and could not learn motion at all.
    """
    for m in module.modules():
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
            fan_in = nn.init._calculate_fan_in_and_fan_out(m.weight)[0]
            std = (2.0 / fan_in) ** 0.5
            nn.init.trunc_normal_(m.weight, std=std, a=-2 * std, b=2 * std)
        elif isinstance(m, nn.Linear):
            nn.init.xavier_uniform_(m.weight)
        else:
            continue
        if m.bias is not None:
            nn.init.zeros_(m.bias)
