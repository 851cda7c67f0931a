"""DeMoN's released h5 files (``sun3d_train_*.h5``, ``rgbd_*``, ``mvs_*``, ``scenes11_train.h5``,
``{sun3d,rgbd,mvs,scenes11,nyu2}_test.h5``): reader and writer of that layout.

Layout (docs/conventions.md)::

    /{group}/frames/t0                  attribute viewpoint_pairs: int32 [a0, b0, a1, b1, ...]
    /{group}/frames/t0/v{k}/image       int8 bytes of a WebP file          (format "webp")
    /{group}/frames/t0/v{k}/depth       int8 bytes of a raw LZ4 block       (format "lz4half")
                                        of float16 [H, W]; attributes extents = (H, W),
                                        depth_metric = camera_z | ray_length
    /{group}/frames/t0/v{k}/camera      17 float64: fx, fy, skew, cx, cy, R column-major, t
                                        (format "pinhole"; world-to-camera, K in pixels of
                                        the stored image, pixel centres at x + 0.5)

Group names contain dots (``mit_32_d463.d463_1-0000123``); root groups whose name starts
with a dot are not samples. DeMoN's own reader visits groups in sorted order and, in its
test phase, uses only the first viewpoint pair of a group (``(0, 1)`` when the attribute is
missing); ``pairs="first"`` does the same.

Everything is read group by group through h5py, so a 10 GB file never sits in memory.
Malformed data raises :class:`GroupError`, whose message names the file and the dataset.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
from dataclasses import dataclass

import h5py
import lz4.block
import numpy as np
from PIL import Image, UnidentifiedImageError

from demon_data.errors import InputError, Skip

CAMERA_Z = "camera_z"
RAY_LENGTH = "ray_length"
DEPTH_METRICS = (CAMERA_Z, RAY_LENGTH)

#: Root-group attribute in files written by :func:`write_group`: the sample's own metadata
#: as JSON, so that an exported file imports back to the same keys and meta.
META_ATTRIBUTE = "demon_data_meta"


class GroupError(Skip):
    """One group of an h5 file is malformed."""


@dataclass
class View:
    """One decoded view: RGB image, camera-z depth (float32, 0 unknown; None: none stored),
    K, world-to-camera R, t."""

    name: str
    image: np.ndarray
    depth: np.ndarray | None
    K: np.ndarray
    R: np.ndarray
    t: np.ndarray


def _attr_str(value) -> str:
    if isinstance(value, np.ndarray):
        value = value.tobytes()
    if isinstance(value, (bytes, np.bytes_)):
        return bytes(value).decode("ascii", "replace").rstrip("\x00")
    return str(value)


def _bytes(dataset: h5py.Dataset) -> bytes:
    return np.asarray(dataset[()]).tobytes()


# ---------------------------------------------------------------- members: decode / encode


def decode_image(data: bytes, where: str) -> np.ndarray:
    """WebP (or any image PIL reads) bytes -> RGB uint8 ``[H, W, 3]``."""
    try:
        with Image.open(io.BytesIO(data)) as image:
            return np.asarray(image.convert("RGB"))
    except (UnidentifiedImageError, OSError, ValueError) as error:
        raise GroupError("bad image", f"{where}: cannot decode image ({error})") from None


def encode_image(image: np.ndarray, quality: int | None = None) -> np.ndarray:
    """RGB uint8 -> WebP bytes as an int8 array; lossless when ``quality`` is None."""
    buffer = io.BytesIO()
    options = {"lossless": True, "quality": 100, "method": 4} if quality is None else {"quality": quality}
    Image.fromarray(np.ascontiguousarray(image, np.uint8), "RGB").save(buffer, "WEBP", **options)
    return np.frombuffer(buffer.getvalue(), dtype=np.int8)


def decode_depth_block(data: bytes, extents, where: str) -> np.ndarray:
    """A raw LZ4 block (no frame, no size header) of float16 ``[H, W]`` -> float32."""
    height, width = (int(v) for v in np.asarray(extents).ravel()[:2])
    expected = 2 * height * width
    try:
        raw = lz4.block.decompress(data, uncompressed_size=expected)
    except lz4.block.LZ4BlockError as error:
        raise GroupError("corrupt lz4", f"{where}: corrupt LZ4 block ({error})") from None
    if len(raw) != expected:
        raise GroupError("corrupt lz4", f"{where}: LZ4 block holds {len(raw)} bytes, extents need {expected}")
    return np.frombuffer(raw, dtype=np.float16).reshape(height, width).astype(np.float32)


def encode_depth_block(depth: np.ndarray) -> np.ndarray:
    """float32 ``[H, W]`` -> raw LZ4 block (high compression) of float16, as int8.

    float16 keeps about 3 significant digits; depths above 65504 become +inf.
    """
    half = np.ascontiguousarray(depth, dtype=np.float32).astype(np.float16)
    block = lz4.block.compress(half.tobytes(), mode="high_compression", store_size=False)
    return np.frombuffer(block, dtype=np.int8)


def decode_camera(values, where: str):
    """The 17 camera numbers -> ``(K, R, t)`` float64 (R stored column by column)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size != 17:
        raise GroupError("bad camera", f"{where}: camera has {v.size} numbers, expected 17")
    fx, fy, skew, cx, cy = v[:5]
    K = np.array([[fx, skew, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    R = v[5:14].reshape(3, 3).T.copy()
    return K, R, v[14:17].copy()


def encode_camera(K, R, t) -> np.ndarray:
    """Inverse of :func:`decode_camera`."""
    K, R, t = (np.asarray(a, dtype=np.float64) for a in (K, R, t))
    head = [K[0, 0], K[1, 1], K[0, 1], K[0, 2], K[1, 2]]
    return np.concatenate([head, R.T.ravel(), t.ravel()])


def ray_length_to_camera_z(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Distance along each pixel's ray -> camera z, through the pixel-centre rays of ``K``."""
    from demon_data.geometry import np as gnp

    rays = gnp.backproject(np.ones(depth.shape), K)
    return (depth / np.linalg.norm(rays, axis=-1)).astype(np.float32)


# ---------------------------------------------------------------- files and groups


def open_file(path: str) -> h5py.File:
    """Open an h5 file for reading, or raise InputError naming it."""
    try:
        return h5py.File(path, "r")
    except (OSError, ValueError) as error:
        raise InputError(f"{path}: not a readable HDF5 file ({error})") from None


def list_groups(h5: h5py.File) -> list[str]:
    """Sample groups in DeMoN's order: sorted root group names, without dot-names."""
    return sorted(name for name, item in h5.items() if isinstance(item, h5py.Group) and not name.startswith("."))


def _t0(h5: h5py.File, group: str, where: str) -> h5py.Group:
    t0 = h5.get(f"{group}/frames/t0")
    if not isinstance(t0, h5py.Group):
        raise GroupError("no frames", f"{where}: no frames/t0 group")
    return t0


def view_names(h5: h5py.File, group: str, where: str) -> list[str]:
    """The view groups ``v{k}`` of a sample group, by k."""
    t0 = _t0(h5, group, where)
    names = [n for n in t0 if n.startswith("v") and n[1:].isdigit()]
    return sorted(names, key=lambda n: int(n[1:]))


def viewpoint_pairs(h5: h5py.File, group: str, where: str, mode: str = "all") -> list[tuple[int, int]]:
    """Ordered view-index pairs of a group: its ``viewpoint_pairs`` attribute (all, or the
    first); without the attribute, every ordered pair (all) or ``(0, 1)`` (first)."""
    t0 = _t0(h5, group, where)
    count = len(view_names(h5, group, where))
    if "viewpoint_pairs" in t0.attrs:
        flat = np.asarray(t0.attrs["viewpoint_pairs"]).astype(np.int64).ravel()
        if flat.size % 2:
            raise GroupError("bad pairs", f"{where}/frames/t0: viewpoint_pairs has an odd length {flat.size}")
        pairs = [(int(a), int(b)) for a, b in flat.reshape(-1, 2)]
    else:
        pairs = [(a, b) for a in range(count) for b in range(count) if a != b]
    bad = [p for p in pairs if not (0 <= min(p) and max(p) < count) or p[0] == p[1]]
    if bad:
        raise GroupError("bad pairs", f"{where}/frames/t0: viewpoint pair {bad[0]} with {count} views")
    if mode == "first":
        return pairs[:1]
    return pairs


def _member(view: h5py.Group, name: str, fmt: str, where: str) -> h5py.Dataset:
    dataset = view.get(name)
    if not isinstance(dataset, h5py.Dataset):
        raise GroupError(f"no {name}", f"{where}: no {name} dataset")
    found = _attr_str(dataset.attrs.get("format", fmt))
    if found != fmt:
        raise GroupError(f"bad {name} format", f"{where}/{name}: format '{found}', expected '{fmt}'")
    return dataset


def read_view(h5: h5py.File, group: str, index: int, where: str, need_depth: bool = True) -> View:
    """Decode view ``v{index}`` of a group; depth comes back as camera z, or None where the
    view has no depth dataset and ``need_depth`` is false (a pair's second view)."""
    where = f"{where}/frames/t0/v{index}"
    view = h5.get(f"{group}/frames/t0/v{index}")
    if not isinstance(view, h5py.Group):
        raise GroupError("no view", f"{where}: missing view group")
    if int(view.attrs.get("sub_views", 1)) != 1:
        raise GroupError("sub views", f"{where}: views with sub_views > 1 are not supported")
    image = decode_image(_bytes(_member(view, "image", "webp", where)), f"{where}/image")
    K, R, t = decode_camera(_member(view, "camera", "pinhole", where)[()], f"{where}/camera")
    if "depth" not in view and not need_depth:
        return View(f"v{index}", image, None, K, R, t)
    depth_ds = _member(view, "depth", "lz4half", where)
    if "extents" not in depth_ds.attrs:
        raise GroupError("bad depth", f"{where}/depth: no extents attribute")
    depth = decode_depth_block(_bytes(depth_ds), depth_ds.attrs["extents"], f"{where}/depth")
    metric = _attr_str(depth_ds.attrs.get("depth_metric", CAMERA_Z))
    if metric not in DEPTH_METRICS:
        raise GroupError("bad depth", f"{where}/depth: unknown depth_metric '{metric}'")
    if image.shape[:2] != depth.shape:
        raise GroupError(
            "size mismatch", f"{where}: image {image.shape[1]}x{image.shape[0]} but depth extents {depth.shape[::-1]}"
        )
    if metric == RAY_LENGTH:
        depth = ray_length_to_camera_z(depth, K)
    return View(f"v{index}", image, depth, K, R, t)


def write_group(h5: h5py.File, group: str, views: list[View], pairs, meta_json: str | None = None, quality=None):
    """Write one sample group in DeMoN's layout (depth as camera z)."""
    t0 = h5.create_group(f"{group}/frames/t0")
    for index, view in enumerate(views):
        g = t0.create_group(f"v{index}")
        image = g.create_dataset("image", data=encode_image(view.image, quality))
        image.attrs["format"] = np.bytes_("webp")
        depth = g.create_dataset("depth", data=encode_depth_block(view.depth))
        depth.attrs["format"] = np.bytes_("lz4half")
        depth.attrs["extents"] = np.array(view.depth.shape, dtype=np.int32)
        depth.attrs["depth_metric"] = np.bytes_(CAMERA_Z)
        camera = g.create_dataset("camera", data=encode_camera(view.K, view.R, view.t))
        camera.attrs["format"] = np.bytes_("pinhole")
    t0.attrs["viewpoint_pairs"] = np.asarray(pairs, dtype=np.int32).ravel()
    if meta_json is not None:
        h5[group].attrs[META_ATTRIBUTE] = meta_json


# ---------------------------------------------------------------- samples

#: Whether a file's depth and translation are in metres, by the file name's first word.
METRIC_BY_PREFIX = {"sun3d": True, "rgbd": True, "nyu2": True, "mvs": False, "scenes11": False}
#: Files whose cameras carry no motion (NYU has no poses).
MOTION_UNKNOWN_PREFIXES = ("nyu2",)


def file_traits(path: str) -> tuple[str, bool, bool]:
    """``(source, metric_scale, motion_known)`` of a DeMoN file from its name:
    ``sun3d_train_0.1m_to_0.2m.h5`` -> source ``sun3d_train_0.1m_to_0.2m``, metric."""
    stem = os.path.splitext(os.path.basename(path))[0]
    prefix = stem.split("_")[0].lower()
    return stem, METRIC_BY_PREFIX.get(prefix, False), prefix not in MOTION_UNKNOWN_PREFIXES


def fit_view(view: View, size, where: str) -> View:
    """The view at ``size`` with DeMoN's intrinsics, through the one resampler (None: as it
    is); a view already at DeMoN's intrinsics for ``size`` is passed through unchanged."""
    if size is None:
        return view
    from demon_data.geometry import np as gnp
    from demon_data.geometry import resample_to_intrinsics

    target = gnp.demon_intrinsics(*size)
    if view.image.shape[1::-1] == tuple(size) and np.allclose(view.K, target, rtol=0, atol=1e-9):
        return dataclasses.replace(view, K=target)
    if abs(view.K[0, 1]) > 1e-9:
        raise GroupError("skewed camera", f"{where}/{view.name}: camera has skew {view.K[0, 1]}, cannot resample")
    image, depth, K = resample_to_intrinsics(view.image, view.depth, view.K, size)
    return dataclasses.replace(view, image=image, depth=depth, K=K)


def pair_sample(path: str, group: str, first: View, second: View, meta: dict | None, generator: dict):
    """The :class:`~demon_data.sample.Sample` of views ``first -> second`` of a group (both
    already at the output size, see :func:`fit_view`), with ``generator`` as the options that
    made it unless the group's own meta names some.

    ``meta``: the group's own sample metadata (files written by :func:`write_group`), which
    restores names, flags and scores; else they follow from the file name.
    """
    from demon_data import sample as samples

    where = f"{path}:{group}"
    if not np.allclose(first.K, second.K, rtol=1e-9, atol=1e-9):
        raise GroupError("intrinsics differ", f"{where}: views {first.name}, {second.name} have different K; use --size")
    depth2 = second.depth
    source, metric, motion_known = file_traits(path)
    cameras_finite = all(np.all(np.isfinite(a)) for a in (first.R, first.t, second.R, second.t))
    motion_known = motion_known and cameras_finite
    fields = {"source": source, "scene": group, "metric_scale": metric, "motion_known": motion_known,
              "extra": {"h5_file": os.path.basename(path), "h5_group": group}}
    frames, scores, world_poses = (first.name, second.name), {}, motion_known
    if meta is not None:
        fields = {k: meta[k] for k in ("source", "scene", "metric_scale", "motion_known", "generator", "extra")
                  if k in meta}
        frames, scores, world_poses = meta["frames"], meta.get("scores", {}), meta.get("pose1") is not None
        if not meta.get("has_depth2", True):
            depth2 = None
    fields["generator"] = fields.get("generator") or generator
    # One K for both views, view 1's, as format 1 stores a pair.
    poses = [(view.R, view.t) if fields["motion_known"] else (None, None) for view in (first, second)]
    views = [samples.View(first.image, first.K, frames[0], *poses[0], depth=first.depth),
             samples.View(second.image, first.K, frames[1], *poses[1], depth=depth2, scores=scores)]
    return samples.Sample(views=views, world_poses=world_poses, **fields)


def read_meta(h5: h5py.File, group: str, where: str) -> dict | None:
    """The sample metadata that :func:`write_group` stored on a group, if any."""
    if META_ATTRIBUTE not in h5[group].attrs:
        return None
    try:
        return json.loads(_attr_str(h5[group].attrs[META_ATTRIBUTE]))
    except ValueError as error:
        raise GroupError("bad meta", f"{where}: attribute {META_ATTRIBUTE} is not JSON ({error})") from None


def group_samples(h5: h5py.File, path: str, group: str, pairs: str = "all", size=None, generator: dict | None = None):
    """Every sample of one group (each view decoded once), in viewpoint-pair order, with
    ``generator`` as its meta's options where the group's own meta names none."""
    where = f"{path}:{group}"
    meta = read_meta(h5, group, where)
    wanted = viewpoint_pairs(h5, group, where, pairs)
    firsts = {a for a, _ in wanted}
    views = {i: fit_view(read_view(h5, group, i, where, i in firsts), size, where)
             for i in sorted({i for p in wanted for i in p})}
    return [pair_sample(path, group, views[a], views[b], meta, generator or {}) for a, b in wanted]


def group_pairs(h5: h5py.File, path: str, group: str, pairs: str = "all", size=None) -> list:
    """The samples of one group read as pairs (:meth:`~demon_data.sample.Sample.pair`)."""
    return [pair for sample in group_samples(h5, path, group, pairs, size) for pair in sample.pairs()]


def sample_views(pair) -> tuple[list[View], str]:
    """The two views of a pair (a 2-view :class:`~demon_data.sample.Sample`) for
    :func:`write_group`, and the metadata that restores it (its format-1 ``meta.json``).

    Cameras: the pair's world poses where stored, else view 1 at the origin and view 2 at
    ``(R12, t12)``; without known motion, view 2's R and t are NaN. A missing depth 2 is
    written as zeros (unknown) and dropped again on import.
    """
    from demon_data.sample import FORMAT_VERSION

    eye, zero = np.eye(3), np.zeros(3)
    key, source = pair.views
    if pair.motion_known and pair.world_poses:
        cameras = [(key.R, key.t), (source.R, source.t)]
    elif pair.motion_known:
        cameras = [(eye, zero), tuple(pair.motion())]
    else:
        cameras = [(eye, zero), (np.full((3, 3), np.nan), np.full(3, np.nan))]
    depth2 = source.depth if source.depth is not None else np.zeros_like(key.depth)
    views = [View(view.frame, view.image, depth, key.K, R, t)
             for view, depth, (R, t) in zip(pair.views, (key.depth, depth2), cameras)]
    meta = pair.meta(FORMAT_VERSION)
    meta["has_depth2"] = source.depth is not None
    return views, json.dumps(meta, sort_keys=True)
