"""Which files of a source a sample was made from, with their sha256: recorded in the sample's
``meta.json`` (``extra.source_files``) when it is written, so that a pair index can name them
relative to the source's root and ``demon-data rebuild`` can check a user's own copy.

A video sample names the image and depth files of both frames and the metadata files of its
sequence folder (TUM's ``rgb.txt``, ``groundtruth.txt``; SUN3D's ``intrinsics.txt``); poses
kept in per-frame files are checked through the rebuilt sample's content instead.
"""

from __future__ import annotations

import functools
import os

from ..hashing import sha256_of

#: The ``meta.json`` ``extra`` key of a sample's source files.
SOURCE_FILES = "source_files"


@functools.lru_cache(maxsize=4096)
def _sha256(path: str, size: int, mtime_ns: int) -> str:
    return sha256_of(path)


def file_sha256(path: str) -> str:
    """The sha256 of a file, computed once per process while the file is unchanged."""
    status = os.stat(path)
    return _sha256(os.path.abspath(path), status.st_size, status.st_mtime_ns)


def relative(root: str, path: str) -> str:
    """``path`` as named inside the source: relative to ``root``, with ``/`` separators."""
    return os.path.relpath(path, root).replace(os.sep, "/")


def _hashed(root: str, paths) -> dict[str, str]:
    return {relative(root, path): file_sha256(path) for path in paths if path and os.path.isfile(path)}


#: The files of a sequence folder that hold its metadata (association lists, poses, calibration).
METADATA_SUFFIXES = (".txt",)


def sequence_files(root: str, frames) -> dict[str, str]:
    """The metadata files (:data:`METADATA_SUFFIXES`) directly in the folder that holds the
    frames' image and depth folders (TUM's ``rgb.txt``, ``groundtruth.txt``; SUN3D's
    ``intrinsics.txt``), by relative path, with their sha256; none where images and depth
    share one folder (7-Scenes: that folder holds the frames)."""
    paths = [path for frame in frames for path in (frame.image_path, frame.depth_path) if path]
    folder = os.path.commonpath([os.path.dirname(os.path.abspath(path)) for path in paths])
    if folder == os.path.dirname(os.path.abspath(paths[0])) or not folder.startswith(os.path.abspath(root)):
        return {}
    names = sorted(name for name in os.listdir(folder) if name.endswith(METADATA_SUFFIXES))
    return _hashed(root, [os.path.join(folder, name) for name in names])


def video_source_files(root: str, frames) -> dict[str, dict[str, str]]:
    """``{"sequence": {...}, "view1": {...}, "view2": {...}}`` of a pair of
    :class:`~demon_data.sources.frames.Frame` objects: relative path -> sha256."""
    views = {f"view{index}": _hashed(root, (frame.image_path, frame.depth_path))
             for index, frame in enumerate(frames, 1)}
    return {"sequence": sequence_files(root, frames), **views}


def video_extra(root: str | None, frames) -> dict:
    """The ``meta.json`` ``extra`` of a video sample: its source files, where the sequence lies
    under a source root (``root`` None: frames given as files, e.g. a COLMAP model's images)."""
    return {} if root is None else {SOURCE_FILES: video_source_files(root, frames)}
