"""What a video reader hands to the pair filters: frames with poses, and a bounded decode cache.

A reader (``sun3d``, ``tum``) turns a sequence folder into a :class:`Sequence`: the camera
(``K`` in this project's pixel-centre convention, the image size), and one :class:`Frame` per
image with its world-to-camera pose. Frames whose metadata is wrong carry a ``problem``
string and are never paired. Pixels are decoded lazily through :class:`FrameCache`, so a
frame used by many candidate pairs is read from disk once.
"""

from __future__ import annotations

import collections
import os
from dataclasses import dataclass
from typing import Callable

import numpy as np

from demon_data.errors import Skip

#: How far a stored rotation may be from orthonormal (max |R R^T - I|) and still be used after
#: projection onto SO(3). Poses written with 7-8 significant digits (SUN3D-style exports,
#: 7-Scenes) are about 2e-4 off; a matrix 1e-2 off is no longer a rounded rotation.
ORTHONORMAL_TOLERANCE = 1e-2


class SequenceError(Skip):
    """A whole sequence cannot be used (no extrinsics, fewer poses than images, ...)."""


class FrameError(Skip):
    """One frame's data is wrong (unreadable depth PNG, bad pose, no association)."""


@dataclass
class Frame:
    """One image of a video with the files and pose that belong to it.

    ``R``, ``t``: world-to-camera (``X_cam = R X_world + t``), float64; None where unknown.
    ``problem``: None for a usable frame, else ``(reason, message naming the file)``.
    ``timestamp``: seconds (the pose check's angular speeds are per second); NaN where the
    recording gives no time (docs/conventions.md: no reader invents a frame rate).
    """

    name: str
    image_path: str
    depth_path: str | None
    timestamp: float
    R: np.ndarray | None = None
    t: np.ndarray | None = None
    problem: tuple[str, str] | None = None
    #: Largest entry of ``|R_stored - R|`` where the stored rotation was projected onto SO(3).
    rotation_correction: float = 0.0

    @property
    def usable(self) -> bool:
        return self.problem is None


@dataclass
class Sequence:
    """A video sequence ready for pairing.

    ``load(frame) -> (image HxWx3 uint8, depth HxW float32 metres, 0 = unknown)`` decodes one
    frame (undistorting where the source needs it); it raises :class:`FrameError`.
    ``assumptions``: what the reader took about this input where its layout does not say
    (:mod:`demon_data.sources.assumptions`), one line each.
    """

    source: str
    name: str
    K: np.ndarray
    size: tuple[int, int]
    frames: list[Frame]
    load: Callable[[Frame], tuple[np.ndarray, np.ndarray]]
    assumptions: tuple[str, ...] = ()

    @property
    def usable(self) -> list[int]:
        """Indices of the frames without a recorded problem."""
        return [i for i, f in enumerate(self.frames) if f.usable]


def world_to_camera(cam_to_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera-to-world (N,3,4 or N,4,4) -> world-to-camera (R (N,3,3), t (N,3)), float64."""
    import torch

    from demon_data.geometry.poses import pose_from_camera_to_world

    R, t = pose_from_camera_to_world(torch.from_numpy(np.asarray(cam_to_world, dtype=np.float64)))
    return R.numpy(), t.numpy()


def nearest_rotation(R: np.ndarray) -> tuple[np.ndarray, float]:
    """The rotation nearest to ``R`` in the Frobenius norm (polar decomposition by SVD), and the
    correction ``max |R - rotation|``. ``R`` must have a positive determinant."""
    u, _, vt = np.linalg.svd(R)
    rotation = u @ vt
    return rotation, float(np.abs(R - rotation).max())


def checked_pose(R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, str | None, float]:
    """``(R on SO(3), t, problem or None, correction)`` of a stored world-to-camera pose.

    Rotations within :data:`ORTHONORMAL_TOLERANCE` of orthonormal are projected onto SO(3)
    and ``t`` is recomputed so that the camera centre stays where it was stored; infinite
    poses (lost tracking), NaN poses, reflections and matrices further off are problems (the
    frame is skipped).
    """
    if np.isinf(R).any() or np.isinf(t).any():
        return R, t, "lost tracking", 0.0  # ScanNet and others write -inf poses where tracking failed
    if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
        return R, t, "pose not finite", 0.0
    if np.abs(R @ R.T - np.eye(3)).max() > ORTHONORMAL_TOLERANCE or np.linalg.det(R) < 0:
        return R, t, "pose rotation not orthonormal", 0.0
    rotation, correction = nearest_rotation(R)
    centre = -np.linalg.solve(R, t)
    return rotation, -rotation @ centre, None, correction


def to_pixel_centres(K_opencv: np.ndarray) -> np.ndarray:
    """OpenCV's integer pixel centres -> this project's ``(x + 0.5, y + 0.5)`` centres."""
    K = np.array(K_opencv, dtype=np.float64)
    K[0, 2] += 0.5
    K[1, 2] += 0.5
    return K


def posed_frame(frame: Frame, R: np.ndarray, t: np.ndarray, where: str) -> Frame:
    """``frame`` with the checked pose ``R, t`` set, or its problem recorded (``where`` names
    the file and entry the pose came from)."""
    frame.R, frame.t, problem, frame.rotation_correction = checked_pose(R, t)
    if problem:
        frame.problem = (problem, f"{where}: {problem}")
    return frame


def check_frame_rate(rate: float | None) -> None:
    """Raise :class:`SequenceError` unless a given ``--frame-rate`` is a positive number."""
    if rate is not None and not (np.isfinite(rate) and rate > 0):
        raise SequenceError("bad frame rate", f"--frame-rate {rate}: frames per second must be a number above 0")


def read_pose_file(path: str) -> np.ndarray:
    """A text file holding one 4 x 4 camera-to-world matrix (7-Scenes, ScanNet) -> the matrix;
    NaN where missing or unreadable, so that the frame is skipped as a bad pose."""
    try:
        return np.loadtxt(path, dtype=np.float64).reshape(4, 4)
    except (OSError, ValueError):
        return np.full((4, 4), np.nan)


def nearest_index(sorted_times: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Index of the nearest entry of ``sorted_times`` for each query time."""
    if len(sorted_times) == 1:
        return np.zeros(len(query), dtype=int)
    right = np.clip(np.searchsorted(sorted_times, query), 1, len(sorted_times) - 1)
    left = right - 1
    pick_right = np.abs(sorted_times[right] - query) < np.abs(query - sorted_times[left])
    return np.where(pick_right, right, left)


def check_depth(depth: np.ndarray, size: tuple[int, int], path: str) -> np.ndarray:
    """Raise :class:`FrameError` unless ``depth`` is an H x W map of the sequence's size."""
    width, height = size
    if depth is None or depth.ndim != 2 or depth.shape != (height, width):
        shape = None if depth is None else depth.shape
        raise FrameError("depth unreadable", f"{path}: depth is {shape}, expected {height}x{width}")
    return depth


def check_image(bgr: np.ndarray | None, size: tuple[int, int], path: str) -> np.ndarray:
    """Raise :class:`FrameError` unless ``bgr`` is a decoded image of the sequence's size."""
    if bgr is None or (bgr.shape[1], bgr.shape[0]) != size:
        raise FrameError("image unreadable", f"{path}: cannot decode a {size[0]}x{size[1]} image")
    return bgr


def read_depth_png(path: str) -> np.ndarray:
    """The raw uint16 values of a 16-bit depth PNG; raises :class:`FrameError`."""
    import cv2

    raw = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if raw is None or raw.dtype != np.uint16:
        raise FrameError("depth unreadable", f"{path}: not a 16-bit PNG")
    return raw


def folders_two_levels_down(root: str, keep: Callable[[str], bool]) -> list[str]:
    """``a/b`` for every folder ``root/a/b`` for which ``keep(path)`` holds, sorted by ``a`` then ``b``."""
    found = []
    for outer in sorted(os.listdir(root)):
        outer_dir = os.path.join(root, outer)
        if os.path.isdir(outer_dir):
            found += [f"{outer}/{inner}" for inner in sorted(os.listdir(outer_dir))
                      if os.path.isdir(os.path.join(outer_dir, inner)) and keep(os.path.join(outer_dir, inner))]
    return found


def camera_to_world(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """World-to-camera poses (N,3,3), (N,3) -> camera-to-world (N,3,4), float64."""
    import torch

    from demon_data.geometry.poses import camera_center

    R = torch.as_tensor(np.asarray(R, dtype=np.float64))
    centres = camera_center(R, torch.as_tensor(np.asarray(t, dtype=np.float64)))
    return torch.cat([R.transpose(-1, -2), centres[..., None]], -1).numpy()


class FrameCache:
    """Least-recently-used cache of decoded frames, bounded by a frame count.

    Candidates are visited reference by reference along the video, so a cache a little
    larger than the candidate window decodes every frame exactly once. ``decodes`` counts
    disk reads; failed frames are remembered so that they are not read again. ``convert``
    maps a decoded ``(image, depth)`` to what is cached (e.g. adds tensors).
    """

    def __init__(self, sequence: Sequence, capacity: int, convert: Callable | None = None):
        self.sequence = sequence
        self.capacity = max(2, capacity)
        self.convert = convert
        self._items: collections.OrderedDict[int, tuple] = collections.OrderedDict()
        self.failed: dict[int, FrameError] = {}
        self.decodes = 0

    def get(self, index: int):
        """Decoded (and converted) frame ``index``; raises the frame's FrameError."""
        if index in self.failed:
            raise self.failed[index]
        if index in self._items:
            self._items.move_to_end(index)
            return self._items[index]
        self.decodes += 1
        try:
            item = self.sequence.load(self.sequence.frames[index])
            if self.convert is not None:
                item = self.convert(*item)
        except FrameError as error:
            self.failed[index] = error
            raise
        self._items[index] = item
        if len(self._items) > self.capacity:
            self._items.popitem(last=False)
        return item
