"""nerfstudio's ``transforms.json`` with depth (what phone and tablet capture apps export, and
``ns-process-data``): reader for ``filter-frames --transforms``, and a writer for tests.

What the file holds (paths relative to its folder)::

    {"fl_x": ..., "fl_y": ..., "cx": ..., "cy": ..., "w": ..., "h": ...,   # or per frame
     "camera_model": "OPENCV", "k1": ..., "k2": ..., "p1": ..., "p2": ...,  # optional
     "depth_unit_scale_factor": 0.001,                                        # optional: metres per unit
     "frames": [{"file_path": "images/frame_00001.png", "depth_file_path": "depth/frame_00001.png",
                 "transform_matrix": [[...4 x 4, camera-to-world...]]}, ...]}

Conversions: ``transform_matrix`` is camera-to-world with OpenGL / Blender camera axes (x right,
y up, z back); this project's camera looks down +z with y down, so the camera's y and z axes
are flipped (``c2w @ diag(1, -1, -1, 1)``) before it becomes world-to-camera. nerfstudio casts
a pixel's ray through its centre at ``+0.5``, so ``cx``, ``cy`` are read in this project's
convention unless ``pixel_centre integer`` says otherwise. Depth in a 16-bit PNG is
``1 / depth_unit_scale_factor`` units per metre (nerfstudio's default factor 0.001:
millimetres) unless ``depth_scale`` says otherwise. Frames are ordered by file name (the pair
filter pairs neighbours), named by the file name's stem. One camera per recording: per-frame
intrinsics must agree. Where the images are smaller than ``w`` x ``h`` (``images_2``), K is
scaled to them; OpenCV distortion (``k1, k2, p1, p2[, k3]``) is undistorted, fisheye and
equirectangular models are refused. There are no timestamps: frame times come from
``frame_rate`` or are unknown.
"""

from __future__ import annotations

import json
import os

import numpy as np

from demon_data.sources import frame_files
from demon_data.sources.assumptions import NO_FRAME_TIMES, depth_unit, pixel_centres, pose_direction
from demon_data.sources.frames import Frame, Sequence, SequenceError, camera_to_world, posed_frame, world_to_camera

#: OpenGL / Blender camera axes to OpenCV's, and back: flip y and z.
GL_TO_CV = np.diag([1.0, -1.0, -1.0, 1.0])
#: nerfstudio's default ``depth_unit_scale_factor`` (metres per unit: millimetres).
DEFAULT_UNIT_FACTOR = 1e-3
CAMERA_KEYS = ("fl_x", "fl_y", "cx", "cy")
DISTORTION_KEYS = ("k1", "k2", "p1", "p2", "k3")
PINHOLE_MODELS = (None, "OPENCV", "PINHOLE", "SIMPLE_PINHOLE")


def _load(path: str) -> dict:
    if not os.path.isfile(path):
        raise SequenceError("no transforms.json", f"{path}: no such file (--transforms takes nerfstudio's "
                                                  "transforms.json)")
    try:
        with open(path) as handle:
            data = json.load(handle)
    except (OSError, ValueError) as error:
        raise SequenceError("transforms.json unreadable", f"{path}: not JSON ({error})") from None
    if not isinstance(data, dict) or not isinstance(data.get("frames"), list) or not data["frames"]:
        raise SequenceError("transforms.json unreadable", f"{path}: expected an object with a non-empty 'frames' "
                                                          "list (nerfstudio's transforms.json)")
    return data


def _camera(data: dict, entry: dict, path: str, number: int) -> tuple[np.ndarray, np.ndarray, tuple | None]:
    """``(K as written, distortion, (w, h) or None)`` of one frame (its own keys, else the file's)."""
    value = {key: entry.get(key, data.get(key)) for key in (*CAMERA_KEYS, *DISTORTION_KEYS, "w", "h", "camera_model")}
    if value["camera_model"] not in PINHOLE_MODELS:
        raise SequenceError("camera model unsupported", f"{path}: camera_model {value['camera_model']!r}; "
                                                        "filter-frames reads OPENCV and PINHOLE cameras")
    missing = [key for key in CAMERA_KEYS if not isinstance(value[key], (int, float))]
    if missing:
        raise SequenceError("transforms.json unreadable", f"{path}: frame {number} has no {', '.join(missing)} "
                                                          "(at the top level or in the frame)")
    K = np.array([[value["fl_x"], 0, value["cx"]], [0, value["fl_y"], value["cy"]], [0, 0, 1]], np.float64)
    distortion = np.array([float(value[key] or 0.0) for key in DISTORTION_KEYS])
    size = (int(value["w"]), int(value["h"])) if value["w"] and value["h"] else None
    return K, distortion, size


def _frames(data: dict, path: str) -> list[dict]:
    """The frame entries in file-name order, each checked for the keys the filter needs."""
    entries = []
    for number, entry in enumerate(data["frames"]):
        missing = [key for key in ("file_path", "depth_file_path", "transform_matrix")
                   if not isinstance(entry, dict) or key not in entry]
        if missing:
            raise SequenceError("transforms.json unreadable", f"{path}: frame {number} has no "
                                f"{', '.join(missing)} (filter-frames needs a depth frame and a pose per frame)")
        matrix = np.asarray(entry["transform_matrix"], dtype=np.float64) if _numeric(entry["transform_matrix"]) else None
        if matrix is None or matrix.shape not in ((4, 4), (3, 4)):
            raise SequenceError("transforms.json unreadable", f"{path}: frame {number}'s transform_matrix is not "
                                                              "a 4x4 matrix of numbers")
        entries.append((number, entry, matrix))
    return sorted(entries, key=lambda item: frame_files.natural_key(item[1]["file_path"]))


def _numeric(value) -> bool:
    try:
        np.asarray(value, dtype=np.float64)
        return True
    except (TypeError, ValueError):
        return False


def read_transforms(folder: str, scene: str, options) -> Sequence:
    """Read a recording described by ``options.transforms`` (inside ``folder``); ``options``:
    :class:`~demon_data.sources.posed_frames.FramesOptions`. Raises :class:`SequenceError`."""
    from demon_data.sources.undistortion import undistortion_maps

    path = frame_files.resolve(folder, options.transforms)
    data = _load(path)
    base = os.path.dirname(path)
    entries = _frames(data, path)
    cameras = [_camera(data, entry, path, number) for number, entry, _ in entries]
    K_file, distortion, declared = cameras[0]
    if any(not np.allclose(K, K_file, rtol=1e-6, atol=1e-6) or not np.allclose(d, distortion)
           for K, d, _ in cameras):
        raise SequenceError("intrinsics differ", f"{path}: the frames' intrinsics differ; filter-frames reads one "
                                                 "camera per recording")
    stated = [pose_direction("camera-to-world, OpenGL camera axes (x right, y up, z back), converted",
                             "nerfstudio's transform_matrix")]
    convention = options.pixel_centre or "half"
    if options.pixel_centre is None:
        stated.append(pixel_centres("half-integer (nerfstudio's)", "nerfstudio casts rays through pixel + 0.5",
                                    "--pixel-centre integer"))
    first_image = os.path.join(base, entries[0][1]["file_path"])
    colour_size = frame_files.image_size(first_image, "colour")
    K_colour = frame_files.to_our_pixel_centres(K_file, convention)
    if declared and declared != colour_size:  # downscaled images (images_2, ...): K follows them
        K_colour = np.diag([colour_size[0] / declared[0], colour_size[1] / declared[1], 1.0]) @ K_colour
    scale = options.depth_scale
    if scale is None:
        factor = data.get("depth_unit_scale_factor")
        first_depth = entries[0][1]["depth_file_path"]
        if isinstance(factor, (int, float)) and factor > 0:
            scale = 1.0 / factor
        elif first_depth.lower().endswith(".png"):
            scale = 1.0 / DEFAULT_UNIT_FACTOR
            stated.append(depth_unit(scale, "nerfstudio's default depth_unit_scale_factor 0.001, the file has none"))
        else:
            stated.append(frame_files.METRE_DEPTH)
    first_depth = os.path.join(base, entries[0][1]["depth_file_path"])
    size = frame_files.depth_size(first_depth, scale)
    K = frame_files.camera_at_depth_size(K_colour, colour_size, size, first_depth)
    maps = None
    if np.any(distortion != 0):
        if size != colour_size:
            raise SequenceError("distortion unsupported", f"{path}: distortion coefficients with depth frames of "
                                                          "another size than the images")
        K_cv = K.copy()
        K_cv[:2, 2] -= 0.5
        maps = undistortion_maps(K_cv, distortion, size)
    if options.frame_rate is None:
        stated.append(NO_FRAME_TIMES)
    stated += frame_files.resampled_colour(colour_size, size)
    frames = []
    for k, (number, entry, matrix) in enumerate(entries):
        pose = np.vstack([matrix[:3], [0, 0, 0, 1]])
        if options.pose_direction == "world-to-camera":
            w2c = GL_TO_CV @ pose
            R, t = w2c[:3, :3], w2c[:3, 3]
        else:
            R, t = (a[0] for a in world_to_camera((pose @ GL_TO_CV)[None]))
        time = np.nan if options.frame_rate is None else k / options.frame_rate
        frame = Frame(os.path.splitext(os.path.basename(entry["file_path"]))[0], os.path.join(base, entry["file_path"]),
                      os.path.join(base, entry["depth_file_path"]), float(time))
        frames.append(posed_frame(frame, R, t, f"{path}: frame {number}"))
    return Sequence("frames", scene, K, size, frames, assumptions=tuple(stated),
                    load=frame_files.FrameLoader(size, colour_size, K, K_colour, scale, maps))


def write_transforms(root: str, name: str, images, depths, R, t, K, *, unit_factor: float | None = None,
                     per_frame: bool = False, depth_format: str = "png") -> str:
    """Write frames (``K`` in this project's convention for the images, ``R``, ``t``
    world-to-camera; ``depths`` at the images' size or a smaller one of the same aspect) as
    nerfstudio's ``transforms.json`` with ``images/`` and ``depth/``; returns the folder.
    ``unit_factor``: the file's ``depth_unit_scale_factor`` (None: left out, nerfstudio's
    default); ``per_frame``: intrinsics in every frame instead of the top level."""
    import cv2

    folder = os.path.join(root, name)
    for sub in ("images", "depth"):
        os.makedirs(os.path.join(folder, sub), exist_ok=True)
    height, width = images[0].shape[:2]
    camera = {"fl_x": float(K[0, 0]), "fl_y": float(K[1, 1]), "cx": float(K[0, 2]), "cy": float(K[1, 2]),
              "w": width, "h": height}
    scale = 1.0 if depth_format != "png" else 1.0 / (unit_factor or DEFAULT_UNIT_FACTOR)
    cam_to_world = camera_to_world(R, t)
    frames = []
    for k, (image, depth) in enumerate(zip(images, depths)):
        image_path, depth_path = f"images/frame_{k + 1:05d}.png", f"depth/frame_{k + 1:05d}.{depth_format}"
        cv2.imwrite(os.path.join(folder, image_path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        frame_files.write_depth(os.path.join(folder, depth_path), depth, scale)
        matrix = np.vstack([cam_to_world[k], [0, 0, 0, 1]]) @ GL_TO_CV
        frames.append({"file_path": image_path, "depth_file_path": depth_path, "transform_matrix": matrix.tolist(),
                       **(camera if per_frame else {})})
    data = {**({} if per_frame else camera), "camera_model": "OPENCV", "frames": frames[::-1],  # listed out of order
            **({"depth_unit_scale_factor": unit_factor} if unit_factor is not None else {})}
    with open(os.path.join(folder, "transforms.json"), "w") as handle:
        json.dump(data, handle, indent=1)
    return folder
