"""NYU Depth v2: the labeled file, the raw scene folders, and the choice of a second frame.

Labeled file ``nyu_depth_v2_labeled.mat`` (MATLAB v7.3, i.e. HDF5). h5py sees MATLAB's axes
reversed: ``images`` is ``[N, 3, W, H]`` uint8 (MATLAB ``H x W x 3 x N``), ``depths`` (in-painted)
and ``rawDepths`` (measured, 0 where the Kinect gave nothing) are ``[N, W, H]`` float32 metres,
already projected onto the RGB camera. Cell arrays of strings (``rawRgbFilenames``, ``scenes``)
are datasets of object references, each pointing at a uint16 array of UTF-16 code units.
``rawRgbFilenames`` names each labeled frame's raw frame, ``{scene folder}/r-{time}-{n}.ppm``.
The labeled images are the raw ones undistorted with the RGB calibration (the toolbox's
``project_depth_map``), and keep that calibration's K.

Raw scene folders ``{raw}/{scene folder}/`` hold ``r-{time}-{n}.ppm`` (8-bit RGB),
``d-{time}-{n}.pgm`` (big-endian uint16 Kinect disparity units, not registered to the RGB
camera; not used here) and ``a-{time}-{n}.dump``; ``time`` is Unix seconds with
microseconds and orders the frames.

Second frame (the paper: "the next image that is sufficiently different from the first
image according to a threshold on the difference image"): walking forward from the labeled
frame's raw frame, the first raw frame whose :func:`frame_difference` to that raw frame
exceeds the threshold. Raw is compared with raw, because the labeled image is undistorted.

Calibration: RGBDemo's (OpenCV model and integer pixel centres), from the toolbox's
``camera_params.m``; converted here once to pixel centres at ``x + 0.5``.
"""

from __future__ import annotations

import functools
import os
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
from PIL import Image, UnidentifiedImageError

from demon_data.errors import InputError, Skip

if TYPE_CHECKING:
    import h5py

#: RGB camera of NYU's Kinect: fx, fy, cx, cy (OpenCV pixel centres) and k1, k2, p1, p2, k3.
RGB_INTRINSICS = (5.1885790117450188e02, 5.1946961112127485e02, 3.2558244941119034e02, 2.5373616633400465e02)
RGB_DISTORTION = (2.0796615318809061e-01, -5.8613825163911781e-01, 7.2231363135888329e-04,
                  1.0479627195765181e-03, 4.9856986684705107e-01)

#: Eigen et al.'s evaluation crop of the 640 x 480 frames (rows, columns; 0-based, end
#: exclusive): the area where the projected depth is defined.
EIGEN_CROP = (slice(44, 471), slice(40, 601))
NATIVE_SIZE = (640, 480)

#: Side of the square blocks that :func:`frame_difference` averages before comparing.
DIFFERENCE_BLOCK = 4

#: Default threshold on :func:`frame_difference`, in grey levels; see ``bench/nyu_threshold.py``.
DEFAULT_THRESHOLD = 10.0
#: Frames closer than this to the reference are re-captures of the same image.
DUPLICATE_DIFFERENCE = 0.5

DEPTH_KEYS = {"raw": "rawDepths", "inpainted": "depths"}
REQUIRED_KEYS = ("images", "rawRgbFilenames", "scenes")

_RAW_NAME = re.compile(r"^r-(\d+(?:\.\d+)?)-(\d+)\.ppm$")


def rgb_intrinsics() -> np.ndarray:
    """K of the labeled and undistorted raw images, pixel centres at ``x + 0.5``."""
    fx, fy, cx, cy = RGB_INTRINSICS
    return np.array([[fx, 0.0, cx + 0.5], [0.0, fy, cy + 0.5], [0.0, 0.0, 1.0]])


def undistort(image: np.ndarray) -> np.ndarray:
    """A raw RGB frame undistorted with the RGB calibration, keeping K (as the labeled images)."""
    fx, fy, cx, cy = RGB_INTRINSICS
    K_opencv = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return cv2.undistort(image, K_opencv, np.array(RGB_DISTORTION))


# ---------------------------------------------------------------- labeled file


def matlab_string(h5: h5py.File, reference) -> str:
    """A MATLAB char array behind an object reference (UTF-16 code units) as str."""
    codes = np.asarray(h5[reference][()]).astype("<u2").ravel()
    return codes.tobytes().decode("utf-16-le")


class LabeledFile:
    """Lazy access to ``nyu_depth_v2_labeled.mat``: one frame is read at a time."""

    def __init__(self, path: str, depth: str = "raw"):
        import h5py  # where used: every command's parser imports this module (select-nyu's defaults)

        self.path = path
        try:
            self.h5 = h5py.File(path, "r")
        except (OSError, ValueError) as error:
            raise InputError(f"{path}: not an HDF5 (MATLAB v7.3) file ({error})") from None
        self.depth_key = DEPTH_KEYS[depth]
        for key in (*REQUIRED_KEYS, self.depth_key):
            if key not in self.h5:
                raise InputError(f"{path}: no '{key}' in the labeled file")
        self.count = int(self.h5["images"].shape[0])
        for key in ("rawRgbFilenames", "scenes"):
            if self.h5[key].size != self.count:
                raise InputError(f"{path}: '{key}' has {self.h5[key].size} entries for {self.count} images")

    def close(self):
        self.h5.close()

    def image(self, index: int) -> np.ndarray:
        """RGB uint8 ``[H, W, 3]`` of labeled frame ``index`` (0-based)."""
        return np.ascontiguousarray(self.h5["images"][index].transpose(2, 1, 0))

    def depth(self, index: int) -> np.ndarray:
        """Depth ``[H, W]`` float32 metres, 0 = unknown."""
        depth = np.asarray(self.h5[self.depth_key][index], dtype=np.float32).T
        return np.ascontiguousarray(np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32))

    def _string(self, key: str, index: int) -> str:
        return matlab_string(self.h5, self.h5[key][()].ravel()[index])

    def raw_rgb_filename(self, index: int) -> str:
        return self._string("rawRgbFilenames", index)

    def scene(self, index: int) -> str:
        return self._string("scenes", index)


def read_split(path: str, key: str = "testNdxs") -> list[int]:
    """0-based frame indices from a split file such as Eigen's ``splits.mat`` (1-based
    ``testNdxs``), MATLAB v5 or v7.3; at least one."""
    import h5py
    import scipy.io
    from scipy.io.matlab import MatReadError

    try:
        if h5py.is_hdf5(path):
            with h5py.File(path, "r") as h5:
                values = h5[key][()] if key in h5 else None
        else:
            values = scipy.io.loadmat(path).get(key)
    except (OSError, ValueError, MatReadError) as error:
        raise InputError(f"{path}: cannot read split file ({error})") from None
    if values is None:
        raise InputError(f"{path}: no '{key}' in the split file")
    indices = [int(v) - 1 for v in np.asarray(values).ravel()]
    if not indices:
        raise InputError(f"{path}: '{key}' lists no frames")
    return indices


# ---------------------------------------------------------------- raw scene folders


@dataclass(frozen=True)
class RawFrame:
    """One ``r-*.ppm`` of a raw scene folder; ``time`` in seconds orders the frames."""

    name: str
    time: float
    path: str


def parse_raw_name(filename: str) -> float | None:
    """``r-1294886363.011060-3164794231.ppm`` -> 1294886363.01106; None for other files."""
    match = _RAW_NAME.match(filename)
    return float(match.group(1)) if match else None


@functools.lru_cache(maxsize=8)
def list_raw_frames(folder: str) -> tuple[RawFrame, ...]:
    """The RGB frames of a raw scene folder in time order (ties by name); cached, since
    the labeled frames of one scene share a folder of thousands of files."""
    frames = []
    for name in os.listdir(folder):
        time = parse_raw_name(name)
        if time is not None:
            frames.append(RawFrame(name, time, os.path.join(folder, name)))
    return tuple(sorted(frames, key=lambda f: (f.time, f.name)))


def find_scene_folder(raw_root: str, relative_name: str, scene: str) -> str | None:
    """The raw folder holding ``relative_name`` (``{folder}/r-*.ppm``): ``{raw}/{folder}``,
    else ``{raw}/{scene}``, else ``{raw}/*/{folder}`` (the raw zips unpack one level deeper).
    Without the frame file, the first of the first two that exists (the frame is then missing)."""
    folder = os.path.dirname(relative_name) or scene
    named = [os.path.join(raw_root, folder), os.path.join(raw_root, scene)]
    candidates = named
    if os.path.isdir(raw_root):
        candidates = named + [os.path.join(raw_root, d, folder) for d in sorted(os.listdir(raw_root))]
    for candidate in candidates:
        if os.path.isfile(os.path.join(candidate, os.path.basename(relative_name))):
            return candidate
    return next((candidate for candidate in named if os.path.isdir(candidate)), None)


def read_raw_rgb(path: str) -> np.ndarray | None:
    """An 8-bit RGB PPM as ``[H, W, 3]`` uint8, or None when it cannot be read."""
    try:
        with Image.open(path) as image:
            image.load()
            if image.mode != "RGB":
                return None
            return np.asarray(image)
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError):
        return None


# ---------------------------------------------------------------- frame difference


def difference_image(image: np.ndarray) -> np.ndarray:
    """What :func:`frame_difference` compares: grey levels (ITU-R 601 luma) inside
    Eigen's crop, averaged over blocks of ``DIFFERENCE_BLOCK`` pixels (which keeps
    motion but divides the sensor noise by the block side)."""
    grey = cv2.cvtColor(image.astype(np.float32), cv2.COLOR_RGB2GRAY)
    height, width = grey.shape
    rows, cols = EIGEN_CROP
    if (width, height) != NATIVE_SIZE:
        sx, sy = width / NATIVE_SIZE[0], height / NATIVE_SIZE[1]
        rows = slice(int(rows.start * sy), int(rows.stop * sy))
        cols = slice(int(cols.start * sx), int(cols.stop * sx))
    crop = grey[rows, cols]
    b = DIFFERENCE_BLOCK
    h, w = crop.shape[0] // b * b, crop.shape[1] // b * b
    return crop[:h, :w].reshape(h // b, b, w // b, b).mean(axis=(1, 3))


def _mean_absolute(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).mean())


def frame_difference(reference: np.ndarray, other: np.ndarray) -> float:
    """Mean absolute difference, in grey levels (0-255), of two frames' difference images."""
    return _mean_absolute(difference_image(reference), difference_image(other))


class PairSkipped(Skip):
    """A labeled frame gives no pair: its raw input is missing or unreadable."""


class NoDifferentFrame(PairSkipped):
    """A labeled frame gives no pair because no raw frame within reach passes the threshold:
    the input is fine, the criterion rejected it."""


@dataclass
class Selection:
    """The chosen second frame and its pixels (``frame`` None when none qualified), and
    what was skipped on the way."""

    frame: RawFrame | None
    offset: int
    difference: float
    skipped: dict[str, int]
    image: np.ndarray | None = None


def select_next_frame(frames, start: int, threshold: float, max_offset: int) -> Selection:
    """Walk forward from ``frames[start]`` to the first frame whose difference to it exceeds
    ``threshold``, at most ``max_offset`` frames on. Unreadable frames and near-duplicates
    (difference under ``DUPLICATE_DIFFERENCE``) are skipped and counted, as are frames that
    are readable but not different enough ("similar")."""
    skipped = {"unreadable": 0, "near_duplicate": 0, "similar": 0}
    reference = read_raw_rgb(frames[start].path)
    if reference is None:
        raise PairSkipped("raw frame unreadable", f"{frames[start].path}: cannot read the labeled frame's raw frame")
    reference_image = difference_image(reference)
    best = 0.0
    for offset in range(1, max_offset + 1):
        if start + offset >= len(frames):
            break
        candidate = read_raw_rgb(frames[start + offset].path)
        if candidate is None or candidate.shape != reference.shape:
            skipped["unreadable"] += 1
            continue
        difference = _mean_absolute(reference_image, difference_image(candidate))
        if difference > threshold:
            return Selection(frames[start + offset], offset, difference, skipped, candidate)
        best = max(best, difference)
        skipped["near_duplicate" if difference < DUPLICATE_DIFFERENCE else "similar"] += 1
    return Selection(None, 0, best, skipped)


# ---------------------------------------------------------------- test pairs


def _raw_frames_for(labeled: LabeledFile, index: int, raw_root: str):
    """The raw frames of a labeled frame's scene and the position of its own raw frame."""
    relative, scene = labeled.raw_rgb_filename(index), labeled.scene(index)
    folder = find_scene_folder(raw_root, relative, scene)
    if folder is None:
        expected = os.path.join(raw_root, os.path.dirname(relative) or scene)
        raise PairSkipped("raw scene folder missing", f"{expected}: raw scene folder missing "
                                                      f"(labeled frame {index + 1})")
    frames = list_raw_frames(folder)
    names = [f.name for f in frames]
    if os.path.basename(relative) not in names:
        raise PairSkipped("raw frame missing", f"{os.path.join(folder, os.path.basename(relative))}: raw frame "
                                               f"of labeled frame {index + 1} missing")
    return folder, scene, frames, names.index(os.path.basename(relative))


def select_pair(labeled: LabeledFile, index: int, raw_root: str, threshold: float, max_offset: int, size,
                generator: dict | None = None):
    """The test pair of labeled frame ``index`` (0-based) and its :class:`Selection`.

    Image 1 and depth 1 come from the labeled file; image 2 is the selected raw frame,
    undistorted like the labeled images, so both share NYU's RGB K. Both are resampled to
    DeMoN's intrinsics at ``size`` (None keeps 640 x 480 and NYU's K). Raises
    :class:`PairSkipped` when there is no pair (:class:`NoDifferentFrame` when only the threshold
    stands in the way). ``generator``: the options that made it, for its meta.
    """
    from demon_data.sample import Sample, View

    folder, scene, frames, start = _raw_frames_for(labeled, index, raw_root)
    selection = select_next_frame(frames, start, threshold, max_offset)
    if selection.frame is None:
        raise NoDifferentFrame(f"no frame over the threshold within {max_offset}",
                               f"{frames[start].path}: no frame within {max_offset} differs by more than {threshold}")
    image1, depth1, K = labeled.image(index), labeled.depth(index), rgb_intrinsics()
    image2 = undistort(selection.image)
    if size is not None:
        from demon_data.geometry import resample_to_intrinsics

        image1, depth1, _ = resample_to_intrinsics(image1, depth1, K, size)
        image2, _, K = resample_to_intrinsics(image2, None, K, size)
    folder = os.path.relpath(folder, raw_root).replace(os.sep, "/")
    names = [os.path.splitext(frame.name)[0] for frame in (frames[start], selection.frame)]
    views = [View(image1, K, names[0], depth=depth1),
             View(image2, K, names[1], scores={"difference": round(selection.difference, 6),
                                               "offset": selection.offset})]
    sample = Sample(
        views=views, source="nyu", scene=scene, metric_scale=True, motion_known=False, generator=generator or {},
        extra={"labeled_index": index + 1, "depth": labeled.depth_key,
               "raw_files": [f"{folder}/{frames[start].name}", f"{folder}/{selection.frame.name}"]},
    )
    return sample, selection
