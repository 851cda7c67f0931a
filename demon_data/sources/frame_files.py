"""The files of a recording stored a file per frame, however a capture tool names them: finding
them (a folder or a glob pattern), naming and ordering them, reading K, reading depth in any
of the usual encodings, and decoding a frame. Shared by ``filter-frames``' layouts
(:mod:`demon_data.sources.posed_frames`, :mod:`demon_data.sources.nerfstudio`).

- **Names**: a frame's name is its file name without the extension where a folder is given,
  and the part a pattern's wildcards match where a pattern is given (``frame-*.color.png``
  names ``frame-000042.color.png`` ``000042``), so colour, depth and pose files stored side by
  side pair up by name. Order is natural (``2`` before ``10``).
- **Depth**: a 16-bit PNG holds units (``depth_scale`` per metre, 1000 where not given: a
  millimetre PNG); an EXR (its ``Z``, ``Y``, ``R`` or only channel) or an NPY array holds
  metres unless ``depth_scale`` says otherwise. Zero, negative and non-finite values are
  unknown (0).
- **Camera**: depth and colour are taken as one camera (registered depth). Where the depth
  maps are smaller than the colour frames (a phone's LiDAR), the colour frame is resampled
  into the depth map's pixels (area averaging), K scaled with it; the fields of view must
  agree.
"""

from __future__ import annotations

import glob
import os
import re

import cv2
import numpy as np

from demon_data.sources.assumptions import assumed
from demon_data.sources.frames import (
    Frame,
    FrameError,
    SequenceError,
    check_depth,
    check_image,
    read_depth_png,
    to_pixel_centres,
)

COLOUR_EXTENSIONS = (".png", ".jpg", ".jpeg")
DEPTH_EXTENSIONS = (".png", ".exr", ".npy")
#: Units per metre of a 16-bit depth PNG where ``depth_scale`` is not given: millimetres.
PNG_DEPTH_SCALE = 1000.0
#: EXR channel names that hold depth, in the order they are looked for.
EXR_DEPTH_CHANNELS = ("Z", "Y", "R", "depth", "D")
WILDCARDS = re.compile(r"[*?\[]")
#: What an EXR or NPY depth frame read without ``depth_scale`` is taken to hold.
METRE_DEPTH = assumed("depth", "metres", "the default for EXR and NPY", "--depth-scale")


def natural_key(text: str) -> list:
    """Sort key that orders the numbers inside names by value (``frame2`` before ``frame10``)."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", text)]


def resolve(folder: str, path: str) -> str:
    """``path`` inside the recording folder (an absolute path stays as it is)."""
    return path if os.path.isabs(path) else os.path.join(folder, path)


def list_frame_files(folder: str, spec: str, extensions: tuple[str, ...], what: str) -> list[tuple[str, str]]:
    """``(name, path)`` of every file ``spec`` selects, in natural order of the names.

    ``spec``: a folder (its files with one of ``extensions``) or a glob pattern, inside the
    recording ``folder``. Raises :class:`SequenceError` naming the place when it holds none.
    """
    where = resolve(folder, spec)
    match = WILDCARDS.search(spec)
    if match:
        fixed_start = len(where) - len(spec) + match.start()
        last = max(spec.rfind(c) for c in "*?]")
        fixed_end = len(spec) - last - 1
        paths = [p for p in glob.glob(where) if os.path.isfile(p)]
        found = [(p[fixed_start:len(p) - fixed_end], p) for p in paths]
    elif os.path.isdir(where):
        found = [(os.path.splitext(name)[0], os.path.join(where, name)) for name in os.listdir(where)
                 if name.lower().endswith(extensions) and os.path.isfile(os.path.join(where, name))]
    else:
        raise SequenceError(f"no {what} frames", f"{where}: no such folder (expected a folder or a glob pattern of "
                                                 f"{what} frames)")
    if not found:
        kinds = "/".join(ext.lstrip(".") for ext in extensions)
        raise SequenceError(f"no {what} frames", f"{where}: no {what} frames ({kinds} files expected)")
    names = [name for name, _ in found]
    if len(set(names)) < len(names):
        twice = next(name for name in names if names.count(name) > 1)
        raise SequenceError(f"{what} names repeat", f"{where}: two {what} frames are named {twice!r}")
    return sorted(found, key=lambda item: natural_key(item[0]))


def parse_intrinsics(folder: str, text: str) -> tuple[np.ndarray, str]:
    """``(K as written, where it came from)`` of ``--intrinsics``: ``fx,fy,cx,cy`` or a text file
    (inside the recording folder) holding a 3 x 3 matrix; raises :class:`SequenceError`."""
    parts = text.split(",")
    if len(parts) == 4:
        try:
            fx, fy, cx, cy = (float(part) for part in parts)
            return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], np.float64), "--intrinsics"
        except ValueError:
            pass
    path = resolve(folder, text)
    if not os.path.isfile(path):
        raise SequenceError("no intrinsics", f"{path}: no such file (--intrinsics takes a file holding a 3x3 K, "
                                             "or fx,fy,cx,cy)")
    with open(path) as handle:
        lines = [line.split("#")[0] for line in handle]
    try:
        values = np.array([float(v) for v in re.split(r"[\s,]+", " ".join(lines).strip()) if v], np.float64)
    except ValueError as error:
        raise SequenceError("intrinsics unreadable", f"{path}: expected a 3x3 K of numbers ({error})")
    if values.size != 9 or not np.all(np.isfinite(values)):
        raise SequenceError("intrinsics unreadable", f"{path}: expected a 3x3 K (9 numbers), found {values.size}")
    K = values.reshape(3, 3)
    if K[0, 0] <= 0 or K[1, 1] <= 0 or np.any(K[2] != (0, 0, 1)):
        raise SequenceError("intrinsics unreadable", f"{path}: not a camera matrix (positive focal lengths, "
                                                     "last row 0 0 1)")
    return K, path


def to_our_pixel_centres(K: np.ndarray, convention: str) -> np.ndarray:
    """K with pixel centres at ``(x + 0.5, y + 0.5)`` from K in ``convention``: ``integer``
    (OpenCV's: pixel (0, 0) centred at (0, 0)) or ``half`` (ours already)."""
    return to_pixel_centres(K) if convention == "integer" else np.array(K, np.float64)


def read_depth(path: str, depth_scale: float | None) -> np.ndarray:
    """A depth frame in metres, float32, 0 where unknown (see the module docstring); raises
    :class:`FrameError` naming the file."""
    extension = os.path.splitext(path)[1].lower()
    if extension == ".png":
        values = read_depth_png(path).astype(np.float32)
        scale = PNG_DEPTH_SCALE if depth_scale is None else depth_scale
    elif extension in (".exr", ".npy"):
        values = _read_exr(path) if extension == ".exr" else _read_npy(path)
        scale = 1.0 if depth_scale is None else depth_scale
    else:
        raise FrameError("depth unreadable", f"{path}: not a 16-bit PNG, EXR or NPY depth frame")
    with np.errstate(invalid="ignore"):
        depth = values / np.float32(scale)
        return np.where(np.isfinite(depth) & (depth > 0), depth, 0).astype(np.float32)


def _read_exr(path: str) -> np.ndarray:
    from demon_data.codecs import open_exr

    try:
        channels = open_exr(path).channels()
    except ValueError as error:
        raise FrameError("depth unreadable", f"{path}: {error}") from None
    name = next((c for c in EXR_DEPTH_CHANNELS if c in channels), None)
    if name is None and len(channels) == 1:
        name = next(iter(channels))
    if name is None:
        raise FrameError("depth unreadable", f"{path}: no depth channel (one of {', '.join(EXR_DEPTH_CHANNELS)}, "
                                             f"or a single channel) among {', '.join(sorted(channels))}")
    values = np.asarray(channels[name].pixels, np.float32)
    return values[..., 0] if values.ndim == 3 else values


def _read_npy(path: str) -> np.ndarray:
    try:
        values = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as error:
        raise FrameError("depth unreadable", f"{path}: not a NumPy array ({error})") from None
    values = values[..., 0] if values.ndim == 3 and values.shape[2] == 1 else values
    if values.ndim != 2 or not np.issubdtype(values.dtype, np.number):
        raise FrameError("depth unreadable", f"{path}: a {values.shape} {values.dtype} array, expected H x W numbers")
    return values.astype(np.float32)


def image_size(path: str, what: str) -> tuple[int, int]:
    """``(W, H)`` of the first colour frame; raises :class:`SequenceError` naming it."""
    image = cv2.imread(path, cv2.IMREAD_COLOR)
    if image is None:
        raise SequenceError(f"{what} unreadable", f"{path}: cannot decode the image")
    return image.shape[1], image.shape[0]


def depth_size(path: str, depth_scale: float | None) -> tuple[int, int]:
    """``(W, H)`` of the first depth frame; raises :class:`SequenceError` naming it."""
    try:
        depth = read_depth(path, depth_scale)
    except FrameError as error:
        raise SequenceError(error.reason, str(error)) from None
    return depth.shape[1], depth.shape[0]


def resampled_colour(colour: tuple[int, int], depth: tuple[int, int]) -> list[str]:
    """The assumption of colour frames resampled into smaller depth maps' pixels
    (:func:`camera_at_depth_size`); none where the sizes agree."""
    if colour == depth:
        return []
    return [assumed("colour", f"resampled from {colour[0]}x{colour[1]} to the depth maps' {depth[0]}x{depth[1]}",
                    "depth taken as registered to the colour camera")]


def camera_at_depth_size(K: np.ndarray, colour: tuple[int, int], depth: tuple[int, int], where: str) -> np.ndarray:
    """K (our convention) of the colour camera at the depth maps' size (:class:`FrameLoader`
    resamples colour to it); raises :class:`SequenceError` where the two see different fields."""
    sx, sy = depth[0] / colour[0], depth[1] / colour[1]
    if abs(sx - sy) > 0.01 * max(sx, sy):
        raise SequenceError("depth and colour differ", f"{where}: depth is {depth[0]}x{depth[1]}, colour "
                                                       f"{colour[0]}x{colour[1]}: not the same field of view")
    return np.diag([sx, sy, 1.0]) @ K


class FrameLoader:
    """Picklable frame decoder: colour to RGB, resampled into the depth map's pixels where the
    sizes differ (``K_colour`` to ``K``); depth to metres (:func:`read_depth`); both through
    one undistortion map where ``maps`` is given (colour and depth of one size)."""

    def __init__(self, size, colour_size, K, K_colour, depth_scale, maps=None):
        self.size, self.colour_size, self.K, self.K_colour = size, colour_size, K, K_colour
        self.depth_scale, self.maps = depth_scale, maps

    def __call__(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        from demon_data import geometry
        from demon_data.sources.undistortion import undistort

        bgr = check_image(cv2.imread(frame.image_path, cv2.IMREAD_COLOR), self.colour_size, frame.image_path)
        depth = check_depth(read_depth(frame.depth_path, self.depth_scale), self.size, frame.depth_path)
        bgr, depth = undistort(bgr, depth, self.maps)
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        if self.colour_size != self.size:
            rgb, _, _ = geometry.resample_to_intrinsics(rgb, None, self.K_colour, self.size, target_k=self.K)
        return rgb, depth


def write_depth(path: str, depth: np.ndarray, depth_scale: float) -> None:
    """Write a depth frame as its extension says (the inverse of :func:`read_depth`): a 16-bit
    PNG of ``depth * depth_scale`` rounded, else float32 ``depth * depth_scale``; unknown as 0."""
    values = np.nan_to_num(np.asarray(depth, np.float64), nan=0.0, posinf=0.0) * depth_scale
    extension = os.path.splitext(path)[1].lower()
    if extension == ".png":
        cv2.imwrite(path, np.clip(np.round(values), 0, 65535).astype(np.uint16))
    elif extension == ".exr":
        from demon_data.codecs import encode_exr

        with open(path, "wb") as handle:
            handle.write(encode_exr({"Z": values.astype(np.float32)}))
    else:
        np.save(path, values.astype(np.float32))
