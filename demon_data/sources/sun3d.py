"""SUN3D sequences: reader, and a writer of the same layout for synthetic test data.

Layout (``{root}/{location}/{sequence}/``)::

    image/{frameid:07d}-{timestamp:012d}.jpg
    depthTSDF/{frameid:07d}-{timestamp:012d}.png     (or depth/; DeMoN used depthTSDF)
    extrinsics/{version}.txt     one camera-to-world 3x4 per image, stacked; newest file wins
    intrinsics.txt               3x3, MATLAB 1-based pixel coordinates

Conversions, done once here: depth PNGs hold millimetres rotated by 3 bits
(``mm = (v >> 3) | (v << 13)`` in uint16); the principal point moves by -0.5 px from the
toolbox's 1-based pixel centres (pixel ``x`` at ``x``) to ours (pixel ``x`` at ``x + 0.5``,
0-based); camera-to-world becomes world-to-camera. Each image takes the depth map with the
nearest timestamp (timestamps are microseconds), within ``max_depth_dt`` seconds.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import cv2
import numpy as np

from demon_data.sources.frames import (
    Frame,
    Sequence,
    SequenceError,
    camera_to_world,
    check_depth,
    check_image,
    folders_two_levels_down,
    nearest_index,
    posed_frame,
    read_depth_png,
    world_to_camera,
)
from demon_data.sources.assumptions import depth_unit, pixel_centres, pose_direction
from demon_data.sources.reader_options import reader_option

DEPTH_DIRS = ("depthTSDF", "depth")
#: What the reader takes about every sequence (its layout's definitions; frame times are the file names').
LAYOUT_ASSUMPTIONS = (
    depth_unit(1000, "SUN3D's millimetres, rotated by 3 bits", None),
    pose_direction("camera-to-world", "SUN3D's extrinsics"),
    pixel_centres("one-based (MATLAB)", "SUN3D's intrinsics.txt"),
)
TIMESTAMP_UNIT = 1e-6  # seconds per timestamp tick in SUN3D file names
#: Quality 100 without chroma subsampling, so that synthetic videos stay photo-consistent.
JPEG_OPTIONS = [cv2.IMWRITE_JPEG_QUALITY, 100, cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
                cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444]


def decode_depth(raw: np.ndarray) -> np.ndarray:
    """SUN3D depth PNG values (uint16, bit-rotated millimetres) -> metres, float32."""
    v = raw.astype(np.uint16)
    mm = (v >> np.uint16(3)) | (v << np.uint16(13))
    return mm.astype(np.float32) / np.float32(1000.0)


def encode_depth(depth_m: np.ndarray) -> np.ndarray:
    """Inverse of :func:`decode_depth` (millimetres rounded; unknown and > 8.19 m -> 0)."""
    mm = np.round(np.nan_to_num(depth_m, nan=0.0, posinf=0.0) * 1000.0)
    mm = np.where((mm > 0) & (mm < 8192), mm, 0).astype(np.uint16)
    return (mm << np.uint16(3)) | (mm >> np.uint16(13))


def parse_name(filename: str) -> tuple[int, int]:
    """``0000123-000004115000.jpg`` -> (frame id, timestamp ticks)."""
    frame_id, stamp = os.path.splitext(filename)[0].split("-")[:2]
    return int(frame_id), int(stamp)


def _listing(folder: str, ext: str) -> list[str]:
    return sorted(f for f in os.listdir(folder) if f.lower().endswith(ext))


def _sequence_error(reason: str, path: str, what: str) -> SequenceError:
    return SequenceError(reason, f"{path}: {what}")


def read_intrinsics(path: str) -> np.ndarray:
    """SUN3D ``intrinsics.txt`` -> K in this project's pixel-centre convention."""
    try:
        K = np.loadtxt(path, dtype=np.float64).reshape(3, 3)
    except (OSError, ValueError) as error:
        raise _sequence_error("no intrinsics", path, f"cannot read 3x3 intrinsics ({error})")
    K = K.copy()
    K[0, 2] -= 0.5
    K[1, 2] -= 0.5
    return K


def newest_extrinsics(seq_dir: str) -> str:
    """Path of the newest extrinsics file (names are dates; the last in order wins)."""
    folder = os.path.join(seq_dir, "extrinsics")
    files = _listing(folder, ".txt") if os.path.isdir(folder) else []
    if not files:
        raise _sequence_error("no extrinsics", folder, "no extrinsics/*.txt")
    return os.path.join(folder, files[-1])


def read_extrinsics(path: str) -> np.ndarray:
    """Stacked camera-to-world 3x4 matrices -> (N, 3, 4) float64."""
    try:
        values = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except ValueError as error:
        raise _sequence_error("extrinsics unreadable", path, str(error))
    if values.shape[1] != 4 or values.shape[0] % 3:
        raise _sequence_error("extrinsics unreadable", path, f"shape {values.shape} is not 3N x 4")
    return values.reshape(-1, 3, 4)


def _depth_dir(seq_dir: str, depth_dir: str | None) -> str:
    for name in (depth_dir,) if depth_dir else DEPTH_DIRS:
        path = os.path.join(seq_dir, name)
        if os.path.isdir(path):
            return path
    raise _sequence_error("no depth folder", seq_dir, f"none of {depth_dir or DEPTH_DIRS}")


@dataclass(frozen=True)
class SUN3DOptions:
    depth_dir: str | None = reader_option(None, "depth folder name (default: depthTSDF, else depth)", "NAME")
    max_depth_dt: float = reader_option(0.05, "largest image-to-depth timestamp gap in seconds", "S")


def read_sequence(root: str, name: str, **options) -> Sequence:
    """Read one SUN3D sequence ``{root}/{name}``; raises :class:`SequenceError`.

    ``options``: fields of :class:`SUN3DOptions` (its defaults for the others). Frame-level
    problems (depth too far away in time, bad pose) are recorded on the frame.
    """
    options = SUN3DOptions(**options)
    seq_dir = os.path.join(root, name)
    image_dir = os.path.join(seq_dir, "image")
    if not os.path.isdir(image_dir):
        raise _sequence_error("no images", image_dir, "missing image folder")
    images = _listing(image_dir, ".jpg")
    if not images:
        raise _sequence_error("no images", image_dir, "no *.jpg")
    depth_folder = _depth_dir(seq_dir, options.depth_dir)
    depths = _listing(depth_folder, ".png")
    if not depths:
        raise _sequence_error("no depth", depth_folder, "no *.png")
    K = read_intrinsics(os.path.join(seq_dir, "intrinsics.txt"))
    extrinsics_path = newest_extrinsics(seq_dir)
    cam_to_world = read_extrinsics(extrinsics_path)
    if len(cam_to_world) < len(images):
        raise _sequence_error("fewer poses than images", extrinsics_path,
                              f"{len(cam_to_world)} poses for {len(images)} images")
    image_times = np.array([parse_name(f)[1] for f in images], dtype=np.float64) * TIMESTAMP_UNIT
    depth_times = np.array([parse_name(f)[1] for f in depths], dtype=np.float64) * TIMESTAMP_UNIT
    order = np.argsort(depth_times, kind="stable")
    nearest = order[nearest_index(depth_times[order], image_times)]
    first = read_jpeg(os.path.join(image_dir, images[0]))
    if first is None:
        raise _sequence_error("image unreadable", os.path.join(image_dir, images[0]), "cannot decode")
    size = (first.shape[1], first.shape[0])
    return Sequence("sun3d", name, K, size,
                    _frames(image_dir, depth_folder, images, depths, image_times, depth_times,
                            nearest, cam_to_world, extrinsics_path, options.max_depth_dt),
                    load=_Loader(size), assumptions=LAYOUT_ASSUMPTIONS)


def _frames(image_dir, depth_folder, images, depths, image_times, depth_times, nearest,
            cam_to_world, extrinsics_path, max_depth_dt) -> list[Frame]:
    Rs, ts = world_to_camera(cam_to_world[: len(images)])
    frames = []
    for i, image in enumerate(images):
        j = int(nearest[i])
        frame = posed_frame(Frame(os.path.splitext(image)[0], os.path.join(image_dir, image),
                                  os.path.join(depth_folder, depths[j]), float(image_times[i])),
                            Rs[i], ts[i], f"{extrinsics_path}: pose {i} of {image}")
        if abs(depth_times[j] - image_times[i]) > max_depth_dt:
            frame.problem = ("no depth within dt", f"{frame.image_path}: nearest depth "
                             f"{depths[j]} is {abs(depth_times[j] - image_times[i]):.3f} s away")
        frames.append(frame)
    return frames


def read_jpeg(path: str) -> np.ndarray | None:
    """BGR pixels of a complete JPEG, None if unreadable or truncated.

    OpenCV decodes a truncated JPEG partially (grey below the cut) without an error, so the
    end-of-image marker is checked first.
    """
    try:
        with open(path, "rb") as handle:
            data = handle.read()
    except OSError:
        return None
    if data.rstrip(b"\x00")[-2:] != b"\xff\xd9":
        return None
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)


class _Loader:
    """Picklable frame decoder: JPEG to RGB, depth PNG to metres."""

    def __init__(self, size: tuple[int, int]):
        self.size = size

    def __call__(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        bgr = check_image(read_jpeg(frame.image_path), self.size, frame.image_path)
        raw = read_depth_png(frame.depth_path)
        depth = check_depth(decode_depth(raw), self.size, frame.depth_path)
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth


def list_sequences(root: str) -> list[str]:
    """All ``location/sequence`` folders under ``root`` that have an ``image/`` folder."""
    return folders_two_levels_down(root, lambda folder: os.path.isdir(os.path.join(folder, "image")))


def write_sequence(root: str, name: str, images: list[np.ndarray], depths: list[np.ndarray],
                   K: np.ndarray, R: np.ndarray, t: np.ndarray, fps: float = 30.0,
                   depth_dir: str = "depthTSDF") -> str:
    """Write frames in SUN3D's layout (the reader's inverse); returns the sequence folder.

    ``K`` in this project's convention; ``R``, ``t`` world-to-camera, (N,3,3) and (N,3).
    """
    seq_dir = os.path.join(root, name)
    for sub in ("image", depth_dir, "extrinsics"):
        os.makedirs(os.path.join(seq_dir, sub), exist_ok=True)
    K_file = np.array(K, dtype=np.float64)
    K_file[0, 2] += 0.5
    K_file[1, 2] += 0.5
    np.savetxt(os.path.join(seq_dir, "intrinsics.txt"), K_file, fmt="%.10g")
    cam_to_world = camera_to_world(R, t)
    np.savetxt(os.path.join(seq_dir, "extrinsics", "20140101000000.txt"),
               cam_to_world.reshape(-1, 4), fmt="%.12g")
    for i, (image, depth) in enumerate(zip(images, depths)):
        stem = f"{i + 1:07d}-{int(round(i / fps / TIMESTAMP_UNIT)):012d}"
        cv2.imwrite(os.path.join(seq_dir, "image", stem + ".jpg"),
                    cv2.cvtColor(image, cv2.COLOR_RGB2BGR), JPEG_OPTIONS)
        cv2.imwrite(os.path.join(seq_dir, depth_dir, stem + ".png"), encode_depth(depth))
    return seq_dir
