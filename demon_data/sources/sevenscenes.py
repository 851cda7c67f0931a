"""Microsoft 7-Scenes and 3DMatch RGB-D sequences: reader, and a writer of the layout for tests.

Layout (``{root}/{scene}/{seq}/``, e.g. ``chess/seq-01``; 3DMatch's ``7-scenes-chess/seq-01``)::

    frame-000000.color.png (or .jpg)   8-bit colour, 640 x 480
    frame-000000.depth.png             uint16 millimetres; 0 and 65535 = no measurement
    frame-000000.pose.txt              4 x 4 camera-to-world, metres
    camera-intrinsics.txt              3 x 3 K (3DMatch), in the sequence or the scene folder

Intrinsics: the file when present (OpenCV's integer pixel centres: +0.5 px to ours), else
7-Scenes' published depth-camera values, focal 585 px and principal point (320, 240), the
centre of a 640 x 480 image (taken as the image centre in our convention).

Frame times: the layout has none. 7-Scenes was recorded at 30 Hz, but 3DMatch and other
recordings in this layout (headsets, subsampled scans) were not, so no rate is taken for
granted: without ``frame_rate`` the frames have no times and the pose check's angular-speed
and shutter-skew rules are not applied; with it, frame ``frame-NNNNNN`` is at N / rate s.
What the reader assumed (depth unit, pose direction, K, times) is listed with the sequence.

Registration: 7-Scenes' colour and depth cameras are **not registered** (its authors publish
no calibration between them). The poses are the depth camera's (KinectFusion tracked the
depth maps), and the reader uses the depth camera for both images: K above, depth as
recorded, colour as recorded. On a Kinect v1 the colour camera sits about 2.5 cm beside
the depth camera with a slightly different field of view, so colour lies a few pixels off
its depth (about 10 px at 1.5 m), constant within a sequence: fine for pair filtering, an
error in the training targets. Two ways out: registered depth stored beside the frames
(e.g. re-rendered ``frame-000000.depth.rendered.png``), selected by ``depth_suffix``; or a
colour calibration of your own (``color_intrinsics``, ``color_offset``), with which each
depth map is reprojected into the colour camera and the frames take its K and poses.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

import cv2
import numpy as np

from demon_data.errors import InputError
from demon_data.sources.assumptions import (
    NO_FRAME_TIMES,
    assumed,
    depth_unit,
    pixel_centres,
    pose_direction,
)
from demon_data.sources.frames import (
    Frame,
    Sequence,
    SequenceError,
    check_depth,
    check_frame_rate,
    check_image,
    folders_two_levels_down,
    posed_frame,
    read_depth_png,
    read_pose_file,
    to_pixel_centres,
    world_to_camera,
)
from demon_data.sources.reader_options import reader_option

#: 7-Scenes' depth camera (its documentation): focal length and principal point, pixels.
DEFAULT_FOCAL = 585.0
DEFAULT_CENTRE = (320.0, 240.0)
INVALID_DEPTH = 65535
DEPTH_UNIT = 1000.0  # depth PNG values per metre: millimetres
INTRINSICS_FILE = "camera-intrinsics.txt"
FRAME = re.compile(r"^frame-(\d+)\.color\.(png|jpg)$")


def frame_number(stem: str) -> int:
    """``frame-000042`` -> 42."""
    return int(stem[len("frame-"):])


def frame_ids(seq_dir: str) -> list[tuple[str, str]]:
    """``(frame stem, colour file)`` of every frame, in frame order."""
    found = []
    for name in os.listdir(seq_dir):
        match = FRAME.match(name)
        if match:
            found.append((int(match.group(1)), f"frame-{match.group(1)}", name))
    return [(stem, name) for _, stem, name in sorted(found)]


def intrinsics_file(seq_dir: str) -> str | None:
    """The ``camera-intrinsics.txt`` of a sequence, in its folder or its scene's; None where neither has one."""
    for folder in (seq_dir, os.path.dirname(seq_dir.rstrip("/"))):
        path = os.path.join(folder, INTRINSICS_FILE)
        if os.path.isfile(path):
            return path
    return None


def read_intrinsics(seq_dir: str) -> np.ndarray:
    """K in this project's pixel-centre convention (see the module docstring)."""
    path = intrinsics_file(seq_dir)
    if path is None:
        return default_intrinsics()
    try:
        K = np.loadtxt(path, dtype=np.float64).reshape(3, 3)
    except (OSError, ValueError) as error:
        raise SequenceError("intrinsics unreadable", f"{path}: not a 3x3 matrix ({error})")
    return to_pixel_centres(K)


def layout_assumptions(seq_dir: str, options: "SevenScenesOptions") -> tuple[str, ...]:
    """What the reader takes about a sequence that its files do not say."""
    if intrinsics_file(seq_dir) is None:
        camera = assumed("K", f"7-Scenes' depth camera, focal {DEFAULT_FOCAL:g} px, centre {DEFAULT_CENTRE}",
                         f"no {INTRINSICS_FILE}; one in the sequence or scene folder says otherwise")
    else:
        camera = pixel_centres("integer (OpenCV)", f"{INTRINSICS_FILE}, as 3DMatch writes it")
    lines = [camera, pose_direction("camera-to-world", "7-Scenes layout; filter-frames reads other directions")]
    if options.depth_scale == DEPTH_UNIT:
        lines.append(depth_unit(DEPTH_UNIT, "7-Scenes' millimetres"))
    return tuple(lines + ([NO_FRAME_TIMES] if options.frame_rate is None else []))


def default_intrinsics() -> np.ndarray:
    """7-Scenes' depth camera, the K of a sequence without an intrinsics file."""
    return np.array([[DEFAULT_FOCAL, 0, DEFAULT_CENTRE[0]], [0, DEFAULT_FOCAL, DEFAULT_CENTRE[1]], [0, 0, 1]])


def parse_numbers(text: str, count: int, option: str) -> np.ndarray:
    """``"a,b,c"`` -> ``count`` floats; an :class:`InputError` naming the option otherwise."""
    try:
        values = np.array([float(v) for v in text.split(",")], dtype=np.float64)
    except ValueError:
        values = np.array([])
    if len(values) != count or not np.all(np.isfinite(values)):
        raise InputError(f"{option}: expected {count} comma-separated numbers, not {text!r}")
    return values


def colour_camera(color_intrinsics: str | None, color_offset: str | None):
    """``(K_colour in our convention, colour centre in the depth frame)`` or None (unregistered)."""
    if color_intrinsics is None and color_offset is None:
        return None
    if color_intrinsics is None:
        raise InputError("--color-offset needs --color-intrinsics")
    fx, fy, cx, cy = parse_numbers(color_intrinsics, 4, "--color-intrinsics")
    K = np.array([[fx, 0, cx + 0.5], [0, fy, cy + 0.5], [0, 0, 1]])
    centre = np.zeros(3) if color_offset is None else parse_numbers(color_offset, 3, "--color-offset")
    return K, centre


def register_depth(depth: np.ndarray, K_depth: np.ndarray, K_colour: np.ndarray, centre: np.ndarray,
                   size: tuple[int, int]) -> np.ndarray:
    """The depth camera's map seen from the colour camera (same orientation, centre at
    ``centre`` in the depth camera's frame): every measured point is projected into the
    colour image and the nearest one per pixel kept (0 where none lands)."""
    from demon_data.geometry import np as gnp

    valid = depth > 0
    points = gnp.backproject(depth.astype(np.float64), K_depth)[valid] - centre
    z = points[:, 2]
    front = z > 0
    points, z = points[front], z[front]
    u = np.floor(K_colour[0, 0] * points[:, 0] / z + K_colour[0, 2]).astype(np.int64)
    v = np.floor(K_colour[1, 1] * points[:, 1] / z + K_colour[1, 2]).astype(np.int64)
    width, height = size
    inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
    out = np.full(height * width, np.inf)
    np.minimum.at(out, v[inside] * width + u[inside], z[inside])
    out[np.isinf(out)] = 0.0
    return out.reshape(height, width).astype(np.float32)


@dataclass(frozen=True)
class SevenScenesOptions:
    depth_suffix: str = reader_option("depth", "read depth from frame-NNNNNN.<SUFFIX>.png, e.g. depth maps registered "
                                      "to the colour camera stored beside the frames (default: depth, as recorded)",
                                      "SUFFIX")
    color_intrinsics: str | None = reader_option(None, "fx,fy,cx,cy of the colour camera (OpenCV pixel centres): "
                                                 "register depth to it (default: unregistered, the depth "
                                                 "camera's K for both)", "FX,FY,CX,CY")
    color_offset: str | None = reader_option(None, "with --color-intrinsics: the colour camera's centre in the depth "
                                             "camera's frame, metres (cameras taken as parallel; default 0,0,0)",
                                             "X,Y,Z")
    depth_scale: float = reader_option(DEPTH_UNIT, "depth PNG units per metre", above=0)
    frame_rate: float | None = reader_option(None, "frames per second at which the sequence was recorded: frame "
                                             "frame-NNNNNN is at N / RATE s (default unknown: the layout has no "
                                             "times, so the angular-speed and shutter-skew rules are not applied)",
                                             "RATE")


def read_sequence(root: str, name: str, **options) -> Sequence:
    """Read one 7-Scenes / 3DMatch sequence ``{root}/{name}``; raises :class:`SequenceError`.

    ``options``: fields of :class:`SevenScenesOptions` (its defaults for the others). With
    ``color_intrinsics`` (``"fx,fy,cx,cy"``, OpenCV pixel centres) and ``color_offset``
    (``"x,y,z"``: the colour camera's centre in the depth camera's frame, metres, the cameras
    taken as parallel), depth is registered to the colour camera (:func:`register_depth`) and
    frames carry the colour camera's K and poses.
    """
    options = SevenScenesOptions(**options)
    check_frame_rate(options.frame_rate)
    registration = colour_camera(options.color_intrinsics, options.color_offset)
    seq_dir = os.path.join(root, name)
    if not os.path.isdir(seq_dir):
        raise SequenceError("no sequence folder", f"{seq_dir}: missing")
    ids = frame_ids(seq_dir)
    if not ids:
        raise SequenceError("no images", f"{seq_dir}: no frame-*.color.png or .jpg")
    K = read_intrinsics(seq_dir)
    first = cv2.imread(os.path.join(seq_dir, ids[0][1]), cv2.IMREAD_COLOR)
    if first is None:
        raise SequenceError("image unreadable", f"{os.path.join(seq_dir, ids[0][1])}: cannot decode")
    size = (first.shape[1], first.shape[0])
    frames = []
    for index, (stem, colour) in enumerate(ids):
        pose_path = os.path.join(seq_dir, f"{stem}.pose.txt")
        R, t = world_to_camera(read_pose_file(pose_path)[None])
        time = np.nan if options.frame_rate is None else frame_number(stem) / options.frame_rate
        frame = posed_frame(Frame(stem, os.path.join(seq_dir, colour),
                                  os.path.join(seq_dir, f"{stem}.{options.depth_suffix}.png"), time),
                            R[0], t[0], pose_path)
        if not os.path.isfile(pose_path):
            frame.problem = ("no pose", f"{pose_path}: missing")
        elif registration is not None and frame.usable:
            frame.t = frame.t - registration[1]  # X_colour = X_depth - centre
        frames.append(frame)
    stated = layout_assumptions(seq_dir, options)
    if registration is None:
        return Sequence("7scenes", name, K, size, frames, load=_Loader(size, options.depth_scale), assumptions=stated)
    return Sequence("7scenes", name, registration[0], size, frames,
                    load=_Loader(size, options.depth_scale, (K, *registration)), assumptions=stated)


class _Loader:
    """Picklable frame decoder: colour to RGB, depth PNG (``depth_scale`` per metre) to metres
    (registered to the colour camera when ``registration = (K_depth, K_colour, colour centre)``
    is given)."""

    def __init__(self, size, depth_scale=DEPTH_UNIT, registration=None):
        self.size, self.depth_scale, self.registration = size, depth_scale, registration

    def __call__(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        bgr = check_image(cv2.imread(frame.image_path, cv2.IMREAD_COLOR), self.size, frame.image_path)
        raw = check_depth(read_depth_png(frame.depth_path), self.size, frame.depth_path)
        depth = np.where(raw == INVALID_DEPTH, 0, raw).astype(np.float32) / np.float32(self.depth_scale)
        if self.registration is not None:
            depth = register_depth(depth, *self.registration, self.size)
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth


def list_sequences(root: str) -> list[str]:
    """Every folder up to two levels under ``root`` that holds frame-*.color.* files."""
    return folders_two_levels_down(root, lambda folder: bool(frame_ids(folder)))


def write_sequence(root: str, name: str, images: list[np.ndarray], depths: list[np.ndarray],
                   R: np.ndarray, t: np.ndarray, K: np.ndarray | None = None, colour_ext: str = "png") -> str:
    """Write frames in the 7-Scenes layout (the reader's inverse); returns the sequence folder.

    ``K`` (this project's convention) is written as 3DMatch's ``camera-intrinsics.txt``;
    without it the frames must have been rendered with the 7-Scenes default K. Unknown depth
    is written as 65535, as 7-Scenes does.
    """
    from demon_data.sources.frames import camera_to_world

    seq_dir = os.path.join(root, name)
    os.makedirs(seq_dir, exist_ok=True)
    if K is not None:
        K_file = np.array(K, dtype=np.float64)
        K_file[0, 2] -= 0.5
        K_file[1, 2] -= 0.5
        np.savetxt(os.path.join(seq_dir, INTRINSICS_FILE), K_file, fmt="%.10g")
    poses = camera_to_world(R, t)
    for i, (image, depth) in enumerate(zip(images, depths)):
        stem = os.path.join(seq_dir, f"frame-{i:06d}")
        cv2.imwrite(f"{stem}.color.{colour_ext}", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        mm = np.round(np.nan_to_num(depth, nan=0.0, posinf=0.0) * DEPTH_UNIT)
        mm = np.where((mm > 0) & (mm < INVALID_DEPTH), mm, INVALID_DEPTH).astype(np.uint16)
        cv2.imwrite(f"{stem}.depth.png", mm)
        np.savetxt(f"{stem}.pose.txt", np.vstack([poses[i], [0, 0, 0, 1]]), fmt="%.8e")
    return seq_dir

