"""ScanNet scenes as exported by its SensReader: reader, and a writer of the layout for tests.

Layout (``{root}/{scene}/``, e.g. ``scene0000_00``)::

    color/{N}.jpg                    colour, 1296 x 968
    depth/{N}.png                    uint16 millimetres, 640 x 480, 0 = no measurement
    pose/{N}.txt                     4 x 4 camera-to-world, metres; -inf everywhere = tracking lost
    intrinsic/intrinsic_color.txt    4 x 4 (K in the upper left), colour camera
    intrinsic/intrinsic_depth.txt    4 x 4, depth camera

ScanNet's depth maps are registered to the colour camera (same centre and orientation,
another K and size), so each colour image is resampled into the depth camera (area
averaging, then the exact affine map between the two K): image and depth of a frame share
the depth camera's K and 640 x 480 pixels, as DeMoN's successors train on ScanNet.
Intrinsics files use OpenCV's integer pixel centres (+0.5 px to ours). Frames whose pose
is not finite (lost tracking) are skipped and counted as ``lost tracking``. Frame times are the
frame numbers at ScanNet's 30 Hz (``frame_rate`` for other recordings in this layout).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import cv2
import numpy as np

from demon_data.sources.assumptions import depth_unit, frame_rate, pixel_centres, pose_direction
from demon_data.sources.frames import (
    Frame,
    FrameError,
    Sequence,
    SequenceError,
    camera_to_world,
    check_depth,
    posed_frame,
    read_depth_png,
    read_pose_file,
    to_pixel_centres,
    world_to_camera,
)
from demon_data.sources.reader_options import reader_option

DEPTH_UNIT = 1000.0  # depth PNG values per metre
#: Frames per second of ScanNet's streams. SensReader names an exported frame by its number in the
#: recorded stream (every one, or every k-th with --frame_skip), so frame n is at n / FRAME_RATE s.
FRAME_RATE = 30.0


def read_intrinsics(path: str) -> np.ndarray:
    """A 4 x 4 (or 3 x 3) intrinsics file -> K in this project's pixel-centre convention."""
    try:
        values = np.loadtxt(path, dtype=np.float64)
        K = values[:3, :3].copy() if values.shape in ((4, 4), (3, 3)) else None
    except (OSError, ValueError):
        K = None
    if K is None:
        raise SequenceError("no intrinsics", f"{path}: missing or not a 4x4 matrix")
    return to_pixel_centres(K)


def frame_numbers(color_dir: str) -> list[int]:
    """The frame numbers of ``color/{N}.jpg``, in order."""
    numbers = []
    for name in os.listdir(color_dir):
        stem, ext = os.path.splitext(name)
        if ext.lower() == ".jpg" and stem.isdigit():
            numbers.append(int(stem))
    return sorted(numbers)


@dataclass(frozen=True)
class ScanNetOptions:
    frame_rate: float = reader_option(FRAME_RATE, "frames per second of the recorded stream: frame N is at N / RATE "
                                      "s (ScanNet's streams: 30)", "RATE", above=0)


#: What the reader takes about every exported scene (its layout's definitions).
LAYOUT_ASSUMPTIONS = (
    depth_unit(DEPTH_UNIT, "ScanNet's millimetres", None),
    pose_direction("camera-to-world", "ScanNet layout"),
    pixel_centres("integer (OpenCV)", "ScanNet's intrinsic_*.txt"),
)


def read_sequence(root: str, name: str, **options) -> Sequence:
    """Read one exported ScanNet scene ``{root}/{name}``; raises :class:`SequenceError`.
    ``options``: fields of :class:`ScanNetOptions`."""
    options = ScanNetOptions(**options)
    scene_dir = os.path.join(root, name)
    color_dir = os.path.join(scene_dir, "color")
    if not os.path.isdir(color_dir):
        raise SequenceError("no images", f"{color_dir}: missing")
    numbers = frame_numbers(color_dir)
    if not numbers:
        raise SequenceError("no images", f"{color_dir}: no {{N}}.jpg")
    K_color = read_intrinsics(os.path.join(scene_dir, "intrinsic", "intrinsic_color.txt"))
    K_depth = read_intrinsics(os.path.join(scene_dir, "intrinsic", "intrinsic_depth.txt"))
    first_depth = os.path.join(scene_dir, "depth", f"{numbers[0]}.png")
    raw = cv2.imread(first_depth, cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise SequenceError("depth unreadable", f"{first_depth}: cannot decode")
    size = (raw.shape[1], raw.shape[0])
    frames = []
    for n in numbers:
        pose_path = os.path.join(scene_dir, "pose", f"{n}.txt")
        R, t = world_to_camera(read_pose_file(pose_path)[None])
        frame = posed_frame(Frame(str(n), os.path.join(color_dir, f"{n}.jpg"),
                                  os.path.join(scene_dir, "depth", f"{n}.png"), n / options.frame_rate), R[0], t[0],
                            pose_path)
        if not os.path.isfile(pose_path):
            frame.problem = ("no pose", f"{pose_path}: missing")
        frames.append(frame)
    times = [frame_rate(options.frame_rate, "ScanNet's 30 Hz streams")] if options.frame_rate == FRAME_RATE else []
    return Sequence("scannet", name, K_depth, size, frames, load=_Loader(size, K_color, K_depth),
                    assumptions=LAYOUT_ASSUMPTIONS + tuple(times))


class _Loader:
    """Picklable frame decoder: colour resampled into the depth camera, depth to metres."""

    def __init__(self, size, K_color, K_depth):
        self.size, self.K_color, self.K_depth = size, K_color, K_depth

    def __call__(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        from demon_data import geometry

        bgr = cv2.imread(frame.image_path, cv2.IMREAD_COLOR)
        if bgr is None:
            raise FrameError("image unreadable", f"{frame.image_path}: cannot decode the colour image")
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        rgb, _, _ = geometry.resample_to_intrinsics(rgb, None, self.K_color, self.size, target_k=self.K_depth)
        raw = check_depth(read_depth_png(frame.depth_path), self.size, frame.depth_path)
        return rgb, raw.astype(np.float32) / np.float32(DEPTH_UNIT)


def list_sequences(root: str) -> list[str]:
    """Every folder directly under ``root`` with ``color/`` and ``pose/`` folders."""
    return sorted(d for d in os.listdir(root)
                  if os.path.isdir(os.path.join(root, d, "color")) and os.path.isdir(os.path.join(root, d, "pose")))


def write_sequence(root: str, name: str, images: list[np.ndarray], depths: list[np.ndarray],
                   R: np.ndarray, t: np.ndarray, K_depth: np.ndarray, K_color: np.ndarray,
                   color_size: tuple[int, int], lost: tuple[int, ...] = ()) -> str:
    """Write frames in ScanNet's exported layout (the reader's inverse); returns the scene folder.

    ``images`` are rendered with ``K_color`` at ``color_size``, ``depths`` with ``K_depth``
    (this project's convention); frames listed in ``lost`` get ScanNet's -inf pose.
    """
    scene_dir = os.path.join(root, name)
    for sub in ("color", "depth", "pose", "intrinsic"):
        os.makedirs(os.path.join(scene_dir, sub), exist_ok=True)
    for file, K in (("intrinsic_color.txt", K_color), ("intrinsic_depth.txt", K_depth)):
        matrix = np.eye(4)
        matrix[:3, :3] = K
        matrix[0, 2] -= 0.5
        matrix[1, 2] -= 0.5
        np.savetxt(os.path.join(scene_dir, "intrinsic", file), matrix, fmt="%.6f")
    poses = camera_to_world(R, t)
    for i, (image, depth) in enumerate(zip(images, depths)):
        if (image.shape[1], image.shape[0]) != tuple(color_size):
            raise ValueError(f"image {i} is not {color_size}")
        cv2.imwrite(os.path.join(scene_dir, "color", f"{i}.jpg"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR),
                    [cv2.IMWRITE_JPEG_QUALITY, 100])
        mm = np.round(np.nan_to_num(depth, nan=0.0, posinf=0.0) * DEPTH_UNIT)
        cv2.imwrite(os.path.join(scene_dir, "depth", f"{i}.png"), np.clip(mm, 0, 65535).astype(np.uint16))
        pose = np.full((4, 4), -np.inf) if i in lost else np.vstack([poses[i], [0, 0, 0, 1]])
        np.savetxt(os.path.join(scene_dir, "pose", f"{i}.txt"), pose, fmt="%.8f")
    return scene_dir
