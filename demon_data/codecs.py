"""Bytes <-> arrays for the members of a sample: 8-bit PNG or WebP, float32 or float16 EXR, JSON.

A *codec* (``--codec`` of every writer) chooses how images and depth are stored:

- ``png`` (default): PNG images, float32 EXR depth with ZIP. Exact.
- ``webp``: lossless WebP images, float32 EXR depth with DWAB. Exact: DWAB's lossy DCT only
  touches channels named as colours (R, G, B, Y and the chroma BY, RY); any other channel,
  such as depth's ``Z``, it compresses losslessly, in blocks of 256 scanlines. Normals keep
  ZIP (their ``Y`` channel would count as a colour); the round-trip tests check every bit.
- ``demon-h5-like``: lossy WebP (quality 90) images, float16 EXR depth with ZIP: about
  DeMoN's h5 files' precision (their WebP and LZ4 float16 depth), for users who want the size.

Images are members ``image1.<ext>``/``image2.<ext>`` with the extension of their format, so a
plain WebDataset reader (``.decode("rgb")``) decodes them; depth stays ``depth1.exr`` whatever
its compression. The reader decodes whichever codec a shard holds, member by member.

Encodings are deterministic: the same array always gives the same bytes, so reruns
write byte-identical shards.
"""

from __future__ import annotations

import atexit
import contextlib
import dataclasses
import io
import json
import os
import sys
import tempfile
import threading

import numpy as np
import OpenEXR
from PIL import Image

from .recent import RecentResults, fingerprint

PNG_COMPRESSION = 6
NORMAL_CHANNELS = ("X", "Y", "Z")


#: The bytes of the last arrays encoded (PNG or ZIP costs a hundred times the hash): enough for
#: a reference frame's image and depth to stay while its partners are written.
_RECENT = RecentResults(16)


@dataclasses.dataclass(frozen=True)
class Codec:
    """How a sample's images and float maps become bytes."""

    name: str
    image_format: str          # Pillow format, lower case: also the members' extension
    image_options: dict        # Pillow save options
    depth_compression: str     # OpenEXR compression of depth (normals: always ZIP)
    float_dtype: str           # "float32" (exact) or "float16"
    lossless: bool
    summary: str

    def encode_image(self, image: np.ndarray) -> bytes:
        """An ``[H, W, 3]`` (or ``[H, W]``) uint8 array as image bytes."""
        image = np.ascontiguousarray(image)
        return _RECENT.get((self.name, "image", fingerprint(image)), lambda: self._image_bytes(image))

    def _image_bytes(self, image: np.ndarray) -> bytes:
        buffer = io.BytesIO()
        Image.fromarray(image).save(buffer, format=self.image_format.upper(), **self.image_options)
        return buffer.getvalue()

    def encode_exr(self, channels: dict[str, np.ndarray], compression: str = "ZIP") -> bytes:
        """Named float ``[H, W]`` channels as a scanline EXR (``compression``: an OpenEXR name)."""
        arrays = {name: self._float_array(value) for name, value in channels.items()}
        key = (self.name, "exr", compression, tuple((name, fingerprint(value)) for name, value in arrays.items()))
        return _RECENT.get(key, lambda: self._exr_bytes(arrays, compression))

    @staticmethod
    def _exr_bytes(arrays: dict[str, np.ndarray], compression: str) -> bytes:
        header = {"compression": getattr(OpenEXR, f"{compression}_COMPRESSION"), "type": OpenEXR.scanlineimage}
        buffer = io.BytesIO()
        OpenEXR.File(header, arrays).write(buffer)
        return buffer.getvalue()

    def _float_array(self, value: np.ndarray) -> np.ndarray:
        """``value`` in the codec's float type; finite values beyond float16's range are clipped
        to its largest finite value, so a far depth never turns into ``inf`` (sky)."""
        if self.float_dtype == "float16":
            largest = float(np.finfo(np.float16).max)
            value = np.where(np.isfinite(value), np.clip(value, -largest, largest), value)
        return np.ascontiguousarray(value, dtype=self.float_dtype)


#: The ``--codec`` choices. Sizes and read speeds: docs/shards.md, "Storage and reading" (bench/read.py).
CODECS = {codec.name: codec for codec in (
    Codec("png", "png", {"compress_level": PNG_COMPRESSION}, "ZIP", "float32", True,
          "PNG images, float32 EXR depth (ZIP): exact (default)"),
    # Lossless WebP's effort (method 4, quality 50) costs about what PNG level 6 does to encode.
    Codec("webp", "webp", {"lossless": True, "method": 4, "quality": 50}, "DWAB", "float32", True,
          "lossless WebP images, float32 EXR depth (DWAB, lossless for depth): exact, smaller and faster "
          "to read"),
    Codec("demon-h5-like", "webp", {"quality": 90, "method": 4}, "ZIP", "float16", False,
          "WebP quality 90 images, float16 EXR depth: DeMoN's h5 precision and a fifth of the size; not exact"),
)}
DEFAULT_CODEC = "png"


def get_codec(name: str | None) -> Codec:
    """The codec called ``name`` (None: the default)."""
    return CODECS[DEFAULT_CODEC if name is None else name]


def encode_png(image: np.ndarray) -> bytes:
    """An ``[H, W, 3]`` (or ``[H, W]``) uint8 array as PNG bytes."""
    return CODECS["png"].encode_image(image)


def decode_image(data: bytes) -> np.ndarray:
    """PNG or WebP bytes as an ``[H, W, 3]`` uint8 RGB array.

    OpenCV's decoder: it costs about 20 % less CPU than Pillow's for 256 x 192 images, which
    is most of what reading a sample costs (docs/shards.md, "Storage and reading")."""
    import cv2  # here, so that importing the sample format needs no OpenCV

    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR_RGB)
    if image is None:
        raise ValueError("not a PNG or WebP image OpenCV can decode")
    return image


def encode_exr(channels: dict[str, np.ndarray]) -> bytes:
    """Named float32 ``[H, W]`` channels as a ZIP-compressed scanline EXR."""
    return CODECS["png"].encode_exr(channels)


def decode_exr(data: bytes) -> dict[str, np.ndarray]:
    """The channels of an EXR (float32 or float16) as float32 arrays, by name; a ValueError
    with OpenEXR's reason where the bytes are not a readable EXR."""
    if not data.startswith(EXR_MAGIC):
        raise ValueError(f"not an EXR file (it starts with {bytes(data[:4])!r})")
    exr = open_exr(io.BytesIO(data))
    return {name: np.asarray(channel.pixels, dtype=np.float32) for name, channel in exr.channels().items()}


#: The first four bytes of every OpenEXR file.
EXR_MAGIC = b"\x76\x2f\x31\x01"
_STDERR_SWAP = threading.Lock()
_capture_files: dict[int, object] = {}  # per process: a forked child must not share the parent's file


def open_exr(source) -> OpenEXR.File:
    """``OpenEXR.File(source, separate_channels=True)`` (a path or a binary stream), with what
    the library prints kept off the terminal; a ValueError with its reason where it fails.

    On a corrupt chunk OpenEXR's C core prints a line to the process's standard error (file
    descriptor 2, beneath Python's ``sys.stderr``), its Python binding prints a warning to
    ``sys.stdout`` and hands back a file without parts, whose first use fails vaguely ("file
    has 0 parts"): a user would see two stray lines around the command's one-line error.
    Checking the bytes first would mean re-reading EXR headers and chunk tables for every
    compression and part type, and would still miss whatever else the library reports;
    instead, during the call, file descriptor 2 points at a scratch file and ``sys.stdout``
    at a buffer (about 14 us of CPU per call, under 1 % of reading a 256x192 sample), and the
    C core's line becomes the reason in our error. What a call that succeeds prints is passed
    on. The swap is process-wide, so a lock keeps two threads from interleaving it.
    """
    printed_out = io.StringIO()
    with _STDERR_SWAP, _c_stderr_captured() as captured, contextlib.redirect_stdout(printed_out):
        try:
            exr, failure = OpenEXR.File(source, separate_channels=True), None
        except Exception as error:  # the binding raises RuntimeError or ValueError
            exr, failure = None, str(error)
    if exr is not None and not exr.parts:  # unreadable pixel data: the binding warns and drops the part
        failure = printed_out.getvalue().strip() or "no readable part"
    if failure is None:
        if captured.text:
            os.write(2, captured.text.encode())
        sys.stdout.write(printed_out.getvalue())
        return exr
    printed = captured.text.strip().splitlines()
    reason = (printed[0].split(": ", 1)[-1] if printed else failure).replace("'<python_buffer>'", "the data")
    raise ValueError(f"corrupt EXR: {reason}") from None


class _Captured:
    """What C code wrote to file descriptor 2 inside :func:`_c_stderr_captured`."""

    text = ""


@contextlib.contextmanager
def _c_stderr_captured():
    """Send file descriptor 2 to a scratch file inside the block; ``.text`` holds what was written."""
    scratch = _capture_files.get(os.getpid())
    if scratch is None:
        for inherited in _capture_files.values():  # a forked child closes its copy of the parent's
            inherited.close()
        _capture_files.clear()
        scratch = _capture_files[os.getpid()] = tempfile.TemporaryFile()
        atexit.register(scratch.close)
    captured = _Captured()
    sys.stderr.flush()  # what Python already wrote goes to the terminal, not into the capture
    saved = os.dup(2)
    os.dup2(scratch.fileno(), 2)
    try:
        yield captured
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        if os.fstat(scratch.fileno()).st_size:
            captured.text = os.pread(scratch.fileno(), 65536, 0).decode(errors="replace")
            os.ftruncate(scratch.fileno(), 0)
            os.lseek(scratch.fileno(), 0, os.SEEK_SET)


def encode_depth(depth: np.ndarray, codec: Codec = CODECS[DEFAULT_CODEC]) -> bytes:
    """A depth map as an EXR with the single channel ``Z``."""
    return codec.encode_exr({"Z": depth}, codec.depth_compression)


def decode_depth(data: bytes) -> np.ndarray:
    """The ``Z`` channel of a depth EXR."""
    return decode_exr(data)["Z"]


def encode_normals(normals: np.ndarray, codec: Codec = CODECS[DEFAULT_CODEC]) -> bytes:
    """``[H, W, 3]`` normals as an EXR with channels X, Y, Z."""
    return codec.encode_exr({name: normals[..., i] for i, name in enumerate(NORMAL_CHANNELS)})


def decode_normals(data: bytes) -> np.ndarray:
    """``[H, W, 3]`` normals from an EXR with channels X, Y, Z."""
    channels = decode_exr(data)
    return np.stack([channels[name] for name in NORMAL_CHANNELS], -1)


def encode_json(value) -> bytes:
    """Canonical JSON: sorted keys, no NaN, so equal values give equal bytes."""
    return json.dumps(value, sort_keys=True, allow_nan=False, separators=(",", ":")).encode()


def decode_json(data: bytes):
    return json.loads(data)
