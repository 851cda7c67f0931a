"""Bytes <-> arrays for the members of a sample: 8-bit PNG, float32 EXR (ZIP), JSON.

Encodings are deterministic: the same array always gives the same bytes, so reruns
write byte-identical shards.
"""

from __future__ import annotations

import io
import json

import numpy as np
import OpenEXR
from PIL import Image

PNG_COMPRESSION = 6
NORMAL_CHANNELS = ("X", "Y", "Z")


def encode_png(image: np.ndarray) -> bytes:
    """An ``[H, W, 3]`` (or ``[H, W]``) uint8 array as PNG bytes."""
    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buffer, format="PNG", compress_level=PNG_COMPRESSION)
    return buffer.getvalue()


def decode_png(data: bytes) -> np.ndarray:
    """PNG (or any Pillow-readable image) bytes as an ``[H, W, 3]`` uint8 RGB array."""
    with Image.open(io.BytesIO(data)) as image:
        return np.asarray(image.convert("RGB"))


def encode_exr(channels: dict[str, np.ndarray]) -> bytes:
    """Named float32 ``[H, W]`` channels as a ZIP-compressed scanline EXR."""
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    arrays = {name: np.ascontiguousarray(value, dtype=np.float32) for name, value in channels.items()}
    buffer = io.BytesIO()
    OpenEXR.File(header, arrays).write(buffer)
    return buffer.getvalue()


def decode_exr(data: bytes) -> dict[str, np.ndarray]:
    """The channels of an EXR as float32 arrays, by name."""
    exr = OpenEXR.File(io.BytesIO(data), separate_channels=True)
    return {name: np.asarray(channel.pixels, dtype=np.float32) for name, channel in exr.channels().items()}


def encode_depth(depth: np.ndarray) -> bytes:
    """A depth map as an EXR with the single channel ``Z``."""
    return encode_exr({"Z": depth})


def decode_depth(data: bytes) -> np.ndarray:
    """The ``Z`` channel of a depth EXR."""
    return decode_exr(data)["Z"]


def encode_normals(normals: np.ndarray) -> bytes:
    """``[H, W, 3]`` normals as an EXR with channels X, Y, Z."""
    return encode_exr({name: normals[..., i] for i, name in enumerate(NORMAL_CHANNELS)})


def decode_normals(data: bytes) -> np.ndarray:
    """``[H, W, 3]`` normals from an EXR with channels X, Y, Z."""
    channels = decode_exr(data)
    return np.stack([channels[name] for name in NORMAL_CHANNELS], -1)


def encode_json(value) -> bytes:
    """Canonical JSON: sorted keys, no NaN, so equal values give equal bytes."""
    return json.dumps(value, sort_keys=True, allow_nan=False, separators=(",", ":")).encode()


def decode_json(data: bytes):
    return json.loads(data)
