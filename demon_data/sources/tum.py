"""TUM RGB-D SLAM sequences: reader, and a writer of the same layout for synthetic test data.

Layout (``{root}/{sequence}/``, e.g. ``rgbd_dataset_freiburg1_desk``)::

    rgb.txt, depth.txt     "timestamp filename" per line, '#' comments
    groundtruth.txt        "timestamp tx ty tz qx qy qz qw", camera-to-world (motion capture)
    rgb/*.png, depth/*.png depth: uint16, 5000 per metre, 0 = no measurement

Association: each colour image takes the depth map with the nearest timestamp within
``max_depth_dt`` (0.02 s). Its pose is **interpolated** at the image time (positions linearly,
rotations along the geodesic, i.e. slerp) between the two ground-truth samples around it when
they are less than ``max_pose_gap`` (0.05 s) apart; otherwise it is the **nearest** sample
when one lies within ``max_pose_dt`` (0.01 s); otherwise the frame has no pose and is
skipped. TUM's motion capture runs at 100 Hz, so nearest-sample poses would be off by up to
5 ms of motion (several millimetres at the sequences' speeds); exports with one pose per
image (ICL-NUIM, ETH3D SLAM) interpolate across one frame interval, or take their own sample
where the time stamps are equal; images before the first sample or in a gap of the motion
capture are skipped and counted.

Cameras: fr1 and fr2 images are distorted; the calibrations (OpenCV model, integer pixel
centres) are those ORB-SLAM2 lists for the dataset. Image and registered depth are
undistorted with one map (image bilinear, depth nearest) keeping K, and the principal point
is shifted by +0.5 px to this project's pixel centres. fr3 images come undistorted.
Depth uses 5000 per metre for every camera (ORB-SLAM2 uses 5208 for fr2; ``depth_scale``
changes it).
"""

from __future__ import annotations

import os
import re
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
    nearest_index,
    posed_frame,
    read_depth_png,
    to_pixel_centres,
    world_to_camera,
)
from demon_data.sources.assumptions import assumed, depth_unit, pixel_centres, pose_direction
from demon_data.sources.reader_options import reader_option
from demon_data.sources.undistortion import undistort, undistortion_maps

DEPTH_SCALE = 5000.0
#: Largest gap between two ground-truth samples that an image time is interpolated across,
#: seconds: 100 Hz motion capture with a few dropped samples, or ground truth at frame rate.
MAX_POSE_GAP = 0.05

#: fx, fy, cx, cy (OpenCV pixel centres) and k1, k2, p1, p2, k3 per camera.
CALIBRATIONS = {
    "fr1": ((517.306408, 516.469215, 318.643040, 255.313989),
            (0.262383, -0.953104, -0.005358, 0.002628, 1.163314)),
    "fr2": ((520.908620, 521.007327, 325.141442, 249.701764),
            (0.231222, -0.784899, -0.003257, -0.000105, 0.917205)),
    "fr3": ((535.4, 539.2, 320.1, 247.6), (0.0, 0.0, 0.0, 0.0, 0.0)),
}

#: The RGB-D SLAM test sequences the paper's authors used.
TEST_SEQUENCES = ("fr2_flowerbouquet", "fr2_metallic_sphere", "fr3_teddy", "fr1_desk",
                  "fr2_360_hemisphere", "fr2_rpy")


def short_name(sequence: str) -> str:
    """``rgbd_dataset_freiburg2_rpy`` -> ``fr2_rpy`` (names in split files use the short form)."""
    base = os.path.basename(sequence.rstrip("/"))
    base = re.sub(r"^rgbd_dataset_", "", base)
    return re.sub(r"^freiburg(\d)_", r"fr\1_", base)


def camera_of(sequence: str) -> str:
    """Which calibration a sequence uses, from its (folder's) name."""
    match = re.match(r"fr(\d)_", short_name(sequence))
    if not match or f"fr{match.group(1)}" not in CALIBRATIONS:
        raise SequenceError("unknown camera", f"{sequence}: the folder name names none of fr1, fr2, fr3 "
                                              "(freiburg1_..., fr2_...)")
    return f"fr{match.group(1)}"


CALIBRATED_SIZE = (640, 480)


def intrinsics(camera: str, size: tuple[int, int] = CALIBRATED_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """``(K in OpenCV pixel centres, distortion)`` of a TUM camera at image ``size``.

    The calibrations are for 640 x 480; other sizes (synthetic test videos) scale them.
    """
    (fx, fy, cx, cy), distortion = CALIBRATIONS[camera]
    K_cv = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], dtype=np.float64)
    scale = np.diag([size[0] / CALIBRATED_SIZE[0], size[1] / CALIBRATED_SIZE[1], 1.0])
    K = scale @ to_pixel_centres(K_cv)
    K[0, 2] -= 0.5
    K[1, 2] -= 0.5
    return K, np.array(distortion)


def camera_matrix(camera: str, size: tuple[int, int] = CALIBRATED_SIZE) -> np.ndarray:
    """K of a TUM camera at ``size`` in this project's pixel-centre convention (undistorted)."""
    return to_pixel_centres(intrinsics(camera, size)[0])


def read_list(path: str, columns: int) -> tuple[np.ndarray, list[list[str]]]:
    """A TUM text list -> (timestamps float64, remaining columns per line), sorted by time."""
    if not os.path.isfile(path):
        raise SequenceError(f"no {os.path.basename(path)}", f"{path}: missing")
    stamps, rows = [], []
    with open(path) as handle:
        for number, line in enumerate(handle, 1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            parts = line.replace(",", " ").split()
            try:
                if len(parts) != columns + 1:
                    raise ValueError(f"{len(parts)} columns, expected {columns + 1}")
                stamps.append(float(parts[0]))
            except ValueError as error:
                raise SequenceError(f"{os.path.basename(path)} unreadable",
                                    f"{path}:{number}: {error}")
            rows.append(parts[1:])
    if not stamps:
        raise SequenceError(f"{os.path.basename(path)} empty", f"{path}: no entries")
    order = np.argsort(stamps, kind="stable")
    return np.asarray(stamps)[order], [rows[i] for i in order]


def associate_poses(gt_times: np.ndarray, gt_values: np.ndarray, times: np.ndarray,
                    max_dt: float, max_gap: float) -> tuple[np.ndarray, np.ndarray]:
    """Camera-to-world 3x4 at ``times`` (N,3,4), and how each was found (N, str).

    ``gt_values`` rows are ``tx ty tz qx qy qz qw``. An image that falls between two
    ground-truth samples less than ``max_gap`` apart takes their **interpolation** at its time
    (positions linearly, rotations along the geodesic, i.e. slerp: ``R_a exp(alpha log(R_a^T
    R_b))``); otherwise the **nearest** sample when one lies within ``max_dt``; otherwise it
    has no pose (``"none"``). An image at a sample's own time takes that sample either way.
    Non-finite samples give NaN poses.
    """
    import torch

    from demon_data import geometry

    right = np.clip(np.searchsorted(gt_times, times), 1, max(1, len(gt_times) - 1))
    right = np.minimum(right, len(gt_times) - 1)
    left = np.maximum(right - 1, 0)
    between = (gt_times[left] <= times) & (times <= gt_times[right])
    interpolate = between & (gt_times[right] - gt_times[left] <= max_gap)
    nearest = np.where(np.abs(gt_times[right] - times) < np.abs(times - gt_times[left]), right, left)
    use_nearest = ~interpolate & (np.abs(gt_times[nearest] - times) <= max_dt)
    left = np.where(use_nearest, nearest, left)
    right = np.where(use_nearest, nearest, right)
    span = np.maximum(gt_times[right] - gt_times[left], 1e-12)
    alpha = torch.as_tensor(np.clip((times - gt_times[left]) / span, 0.0, 1.0))[:, None]
    alpha = torch.where(torch.as_tensor(interpolate)[:, None], alpha, torch.zeros_like(alpha))
    values = torch.as_tensor(gt_values, dtype=torch.float64)
    rotations = geometry.quaternion_to_matrix(values[:, [6, 3, 4, 5]])  # to (w, x, y, z)
    left_t, right_t = torch.as_tensor(left), torch.as_tensor(right)
    r_left = rotations[left_t]
    delta = geometry.matrix_to_angle_axis(r_left.transpose(-1, -2) @ rotations[right_t])
    rotation = r_left @ geometry.angle_axis_to_matrix(alpha * delta)
    position = (1 - alpha) * values[left_t, :3] + alpha * values[right_t, :3]
    how = np.where(interpolate, "interpolated", np.where(use_nearest, "nearest", "none"))
    return torch.cat([rotation, position[:, :, None]], 2).numpy(), how


@dataclass(frozen=True)
class TUMOptions:
    max_depth_dt: float = reader_option(0.02, "largest image-to-depth timestamp gap in seconds", "S")
    max_pose_gap: float = reader_option(MAX_POSE_GAP, "interpolate the pose at an image time between two "
                                        "ground-truth samples at most S seconds apart", "S")
    max_pose_dt: float = reader_option(0.01, "otherwise take the nearest ground-truth sample if it lies within S "
                                       "seconds of the image (default 0.01); else the frame has no pose", "S")
    depth_scale: float = reader_option(DEPTH_SCALE, "depth PNG units per metre", above=0)
    undistort: bool = reader_option(True, "undistort fr1/fr2 images and depth with their calibrations")


def read_sequence(root: str, name: str, camera: str | None = None, **options) -> Sequence:
    """Read one TUM RGB-D sequence ``{root}/{name}``; raises :class:`SequenceError`.

    ``options``: fields of :class:`TUMOptions` (its defaults for the others); poses: see
    :func:`associate_poses` (``max_pose_dt``, ``max_pose_gap``, seconds). ``camera``
    (``fr1``, ...) defaults to the one the folder name gives.
    """
    options = TUMOptions(**options)
    max_depth_dt, max_pose_dt, max_pose_gap = options.max_depth_dt, options.max_pose_dt, options.max_pose_gap
    seq_dir = os.path.join(root, name)
    rgb_times, rgb_rows = read_list(os.path.join(seq_dir, "rgb.txt"), 1)
    depth_times, depth_rows = read_list(os.path.join(seq_dir, "depth.txt"), 1)
    gt_path = os.path.join(seq_dir, "groundtruth.txt")
    gt_times, gt_rows = read_list(gt_path, 7)
    gt_values = np.array(gt_rows, dtype=np.float64)
    camera = camera or camera_of(seq_dir)
    first = cv2.imread(os.path.join(seq_dir, rgb_rows[0][0]), cv2.IMREAD_COLOR)
    size = CALIBRATED_SIZE if first is None else (first.shape[1], first.shape[0])
    K_cv, distortion = intrinsics(camera, size)
    maps = undistortion_maps(K_cv, distortion, size) if options.undistort else None
    nearest_depth = nearest_index(depth_times, rgb_times)
    cam_to_world, how = associate_poses(gt_times, gt_values, rgb_times, max_pose_dt, max_pose_gap)
    Rs, ts = world_to_camera(cam_to_world)
    frames = []
    for i, (stamp, row) in enumerate(zip(rgb_times, rgb_rows)):
        j = int(nearest_depth[i])
        frame = posed_frame(Frame(os.path.splitext(os.path.basename(row[0]))[0],
                                  os.path.join(seq_dir, row[0]), os.path.join(seq_dir, depth_rows[j][0]),
                                  float(stamp)), Rs[i], ts[i], f"{gt_path}: pose at {stamp:.6f}")
        if abs(depth_times[j] - stamp) > max_depth_dt:
            frame.problem = ("no depth within dt", f"{frame.image_path}: nearest depth is "
                             f"{abs(depth_times[j] - stamp):.3f} s away")
        elif how[i] == "none":
            frame.problem = ("no pose within dt", f"{gt_path}: no ground truth within {max_pose_dt} s "
                             f"of {row[0]}, nor around it less than {max_pose_gap} s apart")
        frames.append(frame)
    if not any(f.usable for f in frames):
        raise SequenceError("timestamps do not associate", f"{seq_dir}: no image has both a "
                            f"depth map within {max_depth_dt} s and a pose (ground truth within "
                            f"{max_pose_dt} s, or around it less than {max_pose_gap} s apart)")
    return Sequence("tum", short_name(name), to_pixel_centres(K_cv), size, frames,
                    load=_Loader(size, maps, options.depth_scale), assumptions=assumptions(camera, options))


def assumptions(camera: str, options: TUMOptions) -> tuple[str, ...]:
    """What the reader takes about a sequence that its files do not say."""
    lines = [assumed("K", f"the {camera} calibration", "the folder's name"),
             pixel_centres("integer (OpenCV)", "the calibrations ORB-SLAM2 lists"),
             pose_direction("camera-to-world", "TUM's groundtruth.txt")]
    return tuple(lines + ([depth_unit(DEPTH_SCALE, "TUM's depth PNGs")] if options.depth_scale == DEPTH_SCALE else []))


class _Loader:
    """Picklable frame decoder: PNG to RGB and metres, then one undistortion map for both."""

    def __init__(self, size, maps, depth_scale):
        self.size, self.maps, self.depth_scale = size, maps, depth_scale

    def __call__(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        bgr = check_image(cv2.imread(frame.image_path, cv2.IMREAD_COLOR), self.size, frame.image_path)
        raw = read_depth_png(frame.depth_path)
        check_depth(raw, self.size, frame.depth_path)
        bgr, raw = undistort(bgr, raw, self.maps)
        depth = raw.astype(np.float32) / np.float32(self.depth_scale)
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth


def list_sequences(root: str) -> list[str]:
    """All folders directly under ``root`` that hold an ``rgb.txt``."""
    return sorted(d for d in os.listdir(root) if os.path.isfile(os.path.join(root, d, "rgb.txt")))


def write_sequence(root: str, name: str, images: list[np.ndarray], depths: list[np.ndarray],
                   R: np.ndarray, t: np.ndarray, fps: float = 30.0, start: float = 1305031102.0,
                   depth_offset: float = 0.005, gt_rate: float = 100.0) -> str:
    """Write frames in TUM's layout (the reader's inverse); returns the sequence folder.

    Images are written undistorted and must have been rendered with the K the reader will
    use, :func:`camera_matrix` (name the sequence after fr3, or read it with
    ``undistort=False``). Depth maps are stamped ``depth_offset`` s after their image, and
    ground truth is sampled at ``gt_rate`` Hz by holding each frame's pose over its interval,
    so that interpolation at the image time returns the frame's own pose exactly.
    """
    from scipy.spatial.transform import Rotation

    seq_dir = os.path.join(root, name)
    os.makedirs(os.path.join(seq_dir, "rgb"), exist_ok=True)
    os.makedirs(os.path.join(seq_dir, "depth"), exist_ok=True)
    cam_to_world = camera_to_world(R, t)
    quats = Rotation.from_matrix(cam_to_world[:, :, :3]).as_quat()
    rgb_lines, depth_lines, gt_lines = [], [], []
    for i, (image, depth) in enumerate(zip(images, depths)):
        stamp = start + i / fps
        rgb_name, depth_name = f"rgb/{stamp:.6f}.png", f"depth/{stamp + depth_offset:.6f}.png"
        cv2.imwrite(os.path.join(seq_dir, rgb_name), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        raw = np.round(np.nan_to_num(depth, nan=0.0, posinf=0.0) * DEPTH_SCALE)
        cv2.imwrite(os.path.join(seq_dir, depth_name), np.clip(raw, 0, 65535).astype(np.uint16))
        rgb_lines.append(f"{stamp:.6f} {rgb_name}")
        depth_lines.append(f"{stamp + depth_offset:.6f} {depth_name}")
        # Samples at -1/gt_rate/2 and +1/gt_rate/2 around each image carry its pose.
        for offset in (-0.5 / gt_rate, 0.5 / gt_rate):
            values = " ".join(f"{v:.9f}" for v in (*cam_to_world[i, :, 3], *quats[i]))
            gt_lines.append(f"{stamp + offset:.6f} {values}")
    for filename, lines in (("rgb.txt", rgb_lines), ("depth.txt", depth_lines),
                            ("groundtruth.txt", gt_lines)):
        with open(os.path.join(seq_dir, filename), "w") as handle:
            handle.write(f"# {filename}\n# timestamp data\n" + "\n".join(lines) + "\n")
    return seq_dir
