"""Any posed RGB-D recording stored a file per frame (``filter-frames``): reader, and a writer of
each layout for tests.

The layout is told by options, not by file names (paths are inside the recording folder,
``{root}`` itself or each ``--sequences`` folder under it):

- ``color``, ``depth``: a folder or a glob pattern of colour frames (PNG, JPEG) and depth
  frames (16-bit PNG, EXR, NPY; :mod:`demon_data.sources.frame_files`);
- ``poses``: one text file with a row per colour frame, either 16 numbers (a 4 x 4 row-major;
  12: its upper 3 x 4) or TUM's ``timestamp tx ty tz qx qy qz qw``; or a folder / pattern of
  per-frame files holding a 4 x 4 each;
- ``pose_direction``: whether the matrices map camera to world or world to camera. Nothing in
  a matrix tells the two apart, so 4 x 4 poses need it; TUM lines are camera-to-world by
  TUM's definition unless it says otherwise. Camera axes are OpenCV's (x right, y down, z
  forward); nerfstudio's OpenGL axes are read by ``transforms`` (:mod:`.nerfstudio`);
- ``intrinsics``: a text file holding K (3 x 3) or ``fx,fy,cx,cy``, with pixel centres at
  integers (OpenCV's, the default) or at +0.5 (``pixel_centre half``, this project's);
- ``match``: colour, depth and per-frame poses pair up by name (the default) or by order;
  a pose file's rows follow the colour frames in order;
- frame times: a TUM pose file's timestamps; else ``frame_rate`` (frame k at k / rate s); else
  none, and the pose check's angular-speed and shutter-skew rules are not applied.

Every default taken is listed with the sequence (:mod:`demon_data.sources.assumptions`); a
layout that cannot be read is a :class:`SequenceError` naming the file and what was expected.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

import cv2
import numpy as np

from demon_data.sources import frame_files, nerfstudio
from demon_data.sources.assumptions import NO_FRAME_TIMES, depth_unit, pixel_centres, pose_direction
from demon_data.sources.frames import (
    Frame,
    Sequence,
    SequenceError,
    camera_to_world,
    check_frame_rate,
    posed_frame,
    read_pose_file,
    world_to_camera,
)
from demon_data.sources.licences import Licence
from demon_data.sources.reader_options import reader_option

DIRECTIONS = ("camera-to-world", "world-to-camera")
PIXEL_CENTRES = ("integer", "half")
#: Numbers per row of a pose file: a 4 x 4, its upper 3 x 4, TUM's timestamp, position, quaternion.
ROW_KINDS = {16: "4x4", 12: "3x4", 8: "tum"}

LICENCE = Licence(
    "your posed RGB-D recordings (demon-data filter-frames)", "the licence of the recordings you filter", "",
    "the recordings' authors, and the capture app or tracker that posed them where its terms ask for it")


@dataclass(frozen=True)
class FramesOptions:
    color: str = reader_option("color", "colour frames (PNG, JPEG): a folder, or a glob pattern such as "
                               "'frame-*.color.png' whose wildcard part names each frame", "DIR|GLOB")
    depth: str = reader_option("depth", "depth frames: a folder or a glob pattern (16-bit PNG, EXR or NPY)",
                               "DIR|GLOB")
    poses: str | None = reader_option(None, "a text file with a pose per colour frame (rows of 16 numbers, a 4x4 "
                                      "row-major, or TUM's 'timestamp tx ty tz qx qy qz qw'), or a folder or glob "
                                      "pattern of per-frame files each holding a 4x4 (no default: needed unless --transforms)",
                                      "FILE|DIR|GLOB")
    pose_direction: str | None = reader_option(None, "what the pose matrices map (no default for 4x4 poses, which "
                                               "do not tell; TUM lines and transforms.json: camera-to-world)",
                                               choices=DIRECTIONS)
    intrinsics: str | None = reader_option(None, "K: a text file holding a 3x3 matrix, or fx,fy,cx,cy (no "
                                           "default: needed unless --transforms)",
                                           "FILE|FX,FY,CX,CY")
    pixel_centre: str | None = reader_option(None, "where K puts pixel centres: integer (OpenCV's: pixel (0,0) "
                                             "centred at 0,0; the default for --intrinsics) or half (at 0.5,0.5: "
                                             "this project's and nerfstudio's; the default for --transforms)",
                                             choices=PIXEL_CENTRES)
    depth_scale: float | None = reader_option(None, "depth units per metre (default: 1000 for 16-bit PNG, "
                                              "1 for EXR and NPY, which hold metres; in transforms.json "
                                              "1 / depth_unit_scale_factor)", "UNITS")
    match: str = reader_option("name", "pair colour, depth and per-frame pose files by name (file name without "
                               "extension, or the part a pattern's wildcard matches) or by order (natural order "
                               "of the names)", choices=("name", "order"))
    frame_rate: float | None = reader_option(None, "frames per second, where the poses carry no timestamps: frame "
                                             "k at k/RATE s (default unknown: the angular-speed and shutter-skew "
                                             "rules are not applied)", "RATE")
    transforms: str | None = reader_option(None, "a nerfstudio transforms.json (what phone and tablet capture "
                                           "apps export: file_path, depth_file_path, transform_matrix, fl_x, fl_y, "
                                           "cx, cy): it replaces --color, --depth, --poses and --intrinsics "
                                           "(default: not used)",
                                           "FILE")


def list_sequences(root: str) -> list[str]:
    """The root is the recording (``.``); ``--sequences`` names folders under it in the same layout."""
    return ["."]


def scene_name(root: str, name: str) -> str:
    """The scene of a sequence in sample keys: its folder's name where the root is the recording."""
    return os.path.basename(os.path.abspath(root)) if name in (".", "") else name


def read_sequence(root: str, name: str, **options) -> Sequence:
    """Read the recording ``{root}/{name}`` in the layout ``options`` (fields of
    :class:`FramesOptions`) describe; raises :class:`SequenceError` naming the file."""
    options = FramesOptions(**options)
    check_frame_rate(options.frame_rate)
    if options.depth_scale is not None and not (np.isfinite(options.depth_scale) and options.depth_scale > 0):
        raise SequenceError("bad depth scale", f"--depth-scale {options.depth_scale}: units per metre must be "
                                               "a number above 0")
    folder = os.path.normpath(os.path.join(root, name))
    if not os.path.isdir(folder):
        raise SequenceError("no sequence folder", f"{folder}: missing")
    if options.transforms is not None:
        return nerfstudio.read_transforms(folder, scene_name(root, name), options)
    return _read_layout(folder, scene_name(root, name), options)


def _read_layout(folder: str, scene: str, options: FramesOptions) -> Sequence:
    if options.poses is None:
        raise SequenceError("no poses", f"{folder}: filter-frames needs --poses (a pose file, a folder or pattern of "
                                        "per-frame pose files) or --transforms")
    if options.intrinsics is None:
        raise SequenceError("no intrinsics", f"{folder}: filter-frames needs --intrinsics (a 3x3 K file or "
                                             "fx,fy,cx,cy) or --transforms")
    colours = frame_files.list_frame_files(folder, options.color, frame_files.COLOUR_EXTENSIONS, "colour")
    depths = frame_files.list_frame_files(folder, options.depth, frame_files.DEPTH_EXTENSIONS, "depth")
    depth_of = _matched(colours, depths, options.match, frame_files.resolve(folder, options.depth), "depth")
    stated = []
    poses, times = _poses(folder, colours, options, stated)
    K_file, where = frame_files.parse_intrinsics(folder, options.intrinsics)
    K_colour = frame_files.to_our_pixel_centres(K_file, options.pixel_centre or "integer")
    if options.pixel_centre is None:
        stated.append(pixel_centres("integer (OpenCV)", "the default for --intrinsics", "--pixel-centre half"))
    colour_size = frame_files.image_size(colours[0][1], "colour")
    first_depth = next(path for path in depth_of if path)
    size = frame_files.depth_size(first_depth, options.depth_scale)
    K = frame_files.camera_at_depth_size(K_colour, colour_size, size, first_depth)
    stated += frame_assumptions(first_depth, options, times is None, colour_size, size)
    frames = []
    for k, ((name, image), depth, (R, t, pose_where)) in enumerate(zip(colours, depth_of, poses)):
        time = times[k] if times is not None else np.nan if options.frame_rate is None else k / options.frame_rate
        frame = Frame(name, image, depth, float(time))
        if R is None:
            frame.problem = ("no pose", pose_where)
        else:
            posed_frame(frame, R, t, pose_where)
        if depth is None:
            frame.problem = ("no depth", f"{image}: no depth frame named {name!r} in "
                                         f"{frame_files.resolve(folder, options.depth)}")
        frames.append(frame)
    return Sequence("frames", scene, K, size, frames, assumptions=tuple(stated),
                    load=frame_files.FrameLoader(size, colour_size, K, K_colour, options.depth_scale))


def frame_assumptions(depth_path: str, options: FramesOptions, no_times: bool, colour_size, size) -> list[str]:
    """The defaults taken for depth units, frame times and the camera shared by colour and depth."""
    stated = []
    if options.depth_scale is None:
        if depth_path.lower().endswith(".png"):
            stated.append(depth_unit(frame_files.PNG_DEPTH_SCALE, "the default for 16-bit PNG"))
        else:
            stated.append(frame_files.METRE_DEPTH)
    if no_times and options.frame_rate is None:
        stated.append(NO_FRAME_TIMES)
    stated += frame_files.resampled_colour(colour_size, size)
    return stated


def _matched(colours, others, match: str, where: str, what: str) -> list[str | None]:
    """The path of the ``what`` file of each colour frame (None where it has none)."""
    if match == "order":
        if len(others) != len(colours):
            raise SequenceError(f"{what} frames do not match", f"{where}: {len(others)} {what} files for "
                                f"{len(colours)} colour frames (--match order pairs them one to one)")
        return [path for _, path in others]
    by_name = dict(others)
    paths = [by_name.get(name) for name, _ in colours]
    if not any(paths):
        raise SequenceError(f"{what} frames do not match", f"{where}: no {what} file shares a name with a colour "
                            f"frame ({others[0][0]!r} against {colours[0][0]!r}; --match order pairs them by order)")
    return paths


def _poses(folder: str, colours, options: FramesOptions, stated: list[str]):
    """``([(R, t, where) or (None, None, why) per colour frame], times or None)``: world-to-camera."""
    path = frame_files.resolve(folder, options.poses)
    if os.path.isfile(path):
        matrices, times, kind = read_pose_rows(path)
        if len(matrices) != len(colours):
            raise SequenceError("poses do not match", f"{path}: {len(matrices)} poses for {len(colours)} colour "
                                "frames (a pose file holds one row per colour frame, in order)")
        direction = _direction(options, kind, path, stated)
        return [(*_world_to_camera(m, direction), f"{path}: row {k + 1}") for k, m in enumerate(matrices)], times
    files = frame_files.list_frame_files(folder, options.poses, (".txt",), "pose")
    direction = _direction(options, "4x4", path, stated)
    out = []
    for (name, image), pose_file in zip(colours, _matched(colours, files, options.match, path, "pose")):
        if pose_file is None:
            out.append((None, None, f"{image}: no pose file named {name!r} in {path}"))
        else:
            out.append((*_world_to_camera(read_pose_file(pose_file), direction), pose_file))
    return out, None


def _direction(options: FramesOptions, kind: str, path: str, stated: list[str]) -> str:
    if options.pose_direction is not None:
        return options.pose_direction
    if kind == "tum":
        stated.append(pose_direction("camera-to-world", "TUM's pose lines", "--pose-direction"))
        return "camera-to-world"
    raise SequenceError("pose direction unknown", f"{path}: {kind} poses may map camera to world or world to "
                        "camera and nothing in them tells which: give --pose-direction camera-to-world or "
                        "world-to-camera")


def _world_to_camera(matrix: np.ndarray, direction: str) -> tuple[np.ndarray, np.ndarray]:
    if direction == "world-to-camera":
        return matrix[:3, :3].copy(), matrix[:3, 3].copy()
    R, t = world_to_camera(matrix[None])
    return R[0], t[0]


def read_pose_rows(path: str) -> tuple[np.ndarray, np.ndarray | None, str]:
    """A pose file with a row per frame -> ``(4 x 4 matrices [N], timestamps or None, kind)``;
    rows of 16 or 12 numbers (a 4 x 4 row-major or its 3 x 4) or TUM's 8 (``timestamp tx ty tz
    qx qy qz qw``, camera-to-world). Raises :class:`SequenceError` naming the line."""
    from scipy.spatial.transform import Rotation

    rows, count = [], None
    with open(path) as handle:
        for number, line in enumerate(handle, 1):
            line = line.split("#")[0].strip()
            if not line:
                continue
            try:
                values = [float(v) for v in re.split(r"[\s,]+", line)]
            except ValueError as error:
                raise SequenceError("poses unreadable", f"{path}:{number}: {error}")
            if len(values) not in ROW_KINDS or (count is not None and len(values) != count):
                raise SequenceError("poses unreadable", f"{path}:{number}: {len(values)} numbers; expected a pose "
                                    "per row, all of 16 (a 4x4 row-major), 12 (3x4) or 8 (TUM: timestamp tx ty tz "
                                    "qx qy qz qw)")
            count = len(values)
            rows.append(values)
    if not rows:
        raise SequenceError("poses unreadable", f"{path}: no poses")
    values = np.array(rows, np.float64)
    kind = ROW_KINDS[count]
    matrices = np.tile(np.eye(4), (len(values), 1, 1))
    if kind == "tum":
        quaternions = values[:, 4:8]
        good = np.linalg.norm(quaternions, axis=1) > 0.5  # a unit quaternion, a little off where rounded
        matrices[good, :3, :3] = Rotation.from_quat(quaternions[good]).as_matrix()
        matrices[~good] = np.nan
        matrices[:, :3, 3] = values[:, 1:4]
        return matrices, values[:, 0], kind
    matrices[:, : count // 4] = values.reshape(len(values), count // 4, 4)
    return matrices, None, kind


# -- writing each layout (for tests) ----------------------------------------------------------

def write_sequence(root: str, name: str, images, depths, R, t, K, *, names: str = "folders", poses: str = "rows",
                   direction: str = "camera-to-world", intrinsics: str = "file", pixel_centre: str = "integer",
                   depth_format: str = "png", depth_scale: float | None = None, times=None) -> dict:
    """Write frames (``K`` in this project's convention, ``R``, ``t`` world-to-camera) in one of
    the layouts the reader reads; returns the reader options that read them back.

    ``names``: ``folders`` (``color/000000.png``, ``depth/000000.png``), ``patterns`` (one folder:
    ``frame-000000.color.png``, ``frame-000000.depth.png``, ``frame-000000.pose.txt``) or
    ``unmatched`` (colour and depth named by different numbers: read with ``match order``).
    ``poses``: ``rows`` (``poses.txt``, a 4 x 4 row-major per line), ``tum`` (``poses.txt``,
    TUM's lines at ``times``, default k / 30 s) or ``files`` (a 4 x 4 file per frame).
    ``depth_format``: ``png``, ``exr`` or ``npy``, stored as ``depth * depth_scale`` (default
    1000 for PNG, 1 otherwise: the reader's defaults, left out of the options returned).
    """
    from scipy.spatial.transform import Rotation

    folder = os.path.join(root, name)
    default_scale = frame_files.PNG_DEPTH_SCALE if depth_format == "png" else 1.0
    scale = default_scale if depth_scale is None else depth_scale
    count = len(images)
    colour_names, depth_names, pose_names, options = _layout_names(names, count, depth_format)
    for path in colour_names + depth_names + (pose_names if poses == "files" else []):
        os.makedirs(os.path.dirname(os.path.join(folder, path)), exist_ok=True)
    for k in range(count):
        cv2.imwrite(os.path.join(folder, colour_names[k]), cv2.cvtColor(images[k], cv2.COLOR_RGB2BGR))
        frame_files.write_depth(os.path.join(folder, depth_names[k]), depths[k], scale)
    cam_to_world = np.concatenate([camera_to_world(R, t), np.tile([[[0, 0, 0, 1.0]]], (count, 1, 1))], 1)
    matrices = cam_to_world if direction == "camera-to-world" else np.linalg.inv(cam_to_world)
    if poses == "files":
        for k in range(count):
            np.savetxt(os.path.join(folder, pose_names[k]), matrices[k], fmt="%.10g")
        options["poses"] = options.pop("pose_pattern")
    else:
        options.pop("pose_pattern")
        if poses == "tum":
            stamps = np.arange(count) / 30.0 if times is None else np.asarray(times, np.float64)
            quaternions = Rotation.from_matrix(matrices[:, :3, :3]).as_quat()
            lines = [" ".join([f"{stamps[k]:.6f}", *(f"{v:.10g}" for v in (*matrices[k, :3, 3], *quaternions[k]))])
                     for k in range(count)]
        else:
            lines = [" ".join(f"{v:.10g}" for v in matrices[k].ravel()) for k in range(count)]
        with open(os.path.join(folder, "poses.txt"), "w") as handle:
            handle.write("# one pose per frame\n" + "\n".join(lines) + "\n")
        options["poses"] = "poses.txt"
    if not (poses == "tum" and direction == "camera-to-world"):
        options["pose_direction"] = direction
    K_written = np.array(K, np.float64)
    if pixel_centre == "integer":
        K_written[:2, 2] -= 0.5
    else:
        options["pixel_centre"] = "half"
    if intrinsics == "file":
        np.savetxt(os.path.join(folder, "K.txt"), K_written, fmt="%.10g")
        options["intrinsics"] = "K.txt"
    else:
        options["intrinsics"] = ",".join(f"{v:.10g}" for v in (K_written[0, 0], K_written[1, 1], K_written[0, 2],
                                                               K_written[1, 2]))
    return {**options, **({"depth_scale": scale} if scale != default_scale else {})}


def _layout_names(names: str, count: int, depth_format: str):
    """``(colour files, depth files, pose files, reader options)`` of a naming scheme."""
    ext = depth_format
    if names == "folders":
        return ([f"color/{k:06d}.png" for k in range(count)], [f"depth/{k:06d}.{ext}" for k in range(count)],
                [f"pose/{k:06d}.txt" for k in range(count)], {"pose_pattern": "pose"})
    if names == "patterns":
        return ([f"frames/frame-{k:06d}.color.png" for k in range(count)],
                [f"frames/frame-{k:06d}.depth.{ext}" for k in range(count)],
                [f"frames/frame-{k:06d}.pose.txt" for k in range(count)],
                {"color": "frames/frame-*.color.png", "depth": f"frames/frame-*.depth.{ext}",
                 "pose_pattern": "frames/frame-*.pose.txt"})
    return ([f"rgb/{1000 + 33 * k}.png" for k in range(count)], [f"depth/{2005 + 33 * k}.{ext}" for k in range(count)],
            [f"pose/{3000 + k}.txt" for k in range(count)],
            {"color": "rgb", "match": "order", "pose_pattern": "pose"})
