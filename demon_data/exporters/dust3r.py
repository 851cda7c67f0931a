"""Samples in the preprocessed layout that DUSt3R's ScanNet++ loader reads (docs/export-dust3r.md).

``ROOT/all_metadata.npz`` holds per image its scene (``sceneids`` into ``scenes``), its file
name without extension (``images``), its OpenCV-convention ``intrinsics`` and camera-to-world
``trajectories``, and ``pairs``: rows of two image indices and the pair's covisibility.
``ROOT/<scene>/images/<name>.jpg`` and ``ROOT/<scene>/depth/<name>.png`` (uint16 millimetres,
0 invalid) hold the pixels. Each distinct frame of a scene is written once, whichever samples
share it; each sample adds its pairs (:func:`.covisibility.sample_pairs`).
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections import Counter
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError
from ..sample import Sample, View, sanitize_key
from ..shards.atomic import atomic_folder
from ..shards.reader import pair_dataset, record_views
from .covisibility import sample_pairs
from .dust3r_conversions import camera_to_world, depth_png, opencv_intrinsics

METADATA = "all_metadata.npz"
IMAGES, DEPTH = "images", "depth"


def export(shards: list[str], root: Path, jpeg_quality: int = 95, measure: bool = False,
           progress=lambda samples: None) -> "Dust3rExport":
    """Write the samples of ``shards`` as DUSt3R's layout at ``root`` (replacing an earlier
    export there) and return what was written; ``measure``: every pair's covisibility measured,
    none stored; ``progress(1)`` after each sample. On an error nothing appears at ``root``
    (:func:`atomic_folder`)."""
    check_output(root)
    with atomic_folder(root) as folder:
        layout = Dust3rExport(folder, jpeg_quality, measure)
        for record in pair_dataset(shards):
            layout.add(record_views(record), f"{record.get('__url__', '?')} [{record.get('__key__', '?')}]")
            progress(1)
        if not layout.pairs:
            raise InputError(f"{shards[0]}: no samples to export")
        layout.finish()
    return layout


def check_output(root: Path) -> None:
    """An :class:`InputError` unless ``root`` is absent, empty or an earlier export (which a
    new one replaces), so that no other folder is ever replaced."""
    if not root.exists() or (root.is_dir() and ((root / METADATA).is_file() or not any(root.iterdir()))):
        return
    raise InputError(f"{root}: exists and is not a DUSt3R export (no {METADATA}); choose another --out")


def scene_folder(sample: Sample) -> str:
    """The scene folder of a sample: its source and scene, or, where its poses share no world
    frame with other samples (a pair stored with its motion alone), the sample's own key."""
    return sanitize_key(f"{sample.source}-{sample.scene}") if sample.world_poses else sample.key


def check_exportable(sample: Sample, where: str) -> None:
    """An :class:`InputError` naming ``where`` unless every view has a pose and a depth."""
    if not sample.motion_known:
        raise InputError(f"{where}: the motion is unknown (motion_known false); DUSt3R needs every view's "
                         "camera pose, so this set cannot be exported")
    for number, view in enumerate(sample.views, 1):
        if view.depth is None:
            raise InputError(f"{where}: view {number} (frame {view.frame}) stores no depth; DUSt3R needs the depth "
                             "of both views of every pair: write the set with --depth-all")


def _fingerprint(view: View) -> str:
    """What makes two views the same frame: equal pixels, depth, K and pose."""
    digest = hashlib.sha256()
    for array in (view.image, view.depth, view.K, view.R, view.t):
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()


@dataclasses.dataclass
class Dust3rExport:
    """The layout being written into ``root``: the images met so far, the pairs and the counts
    (``measure``: covisibility measured even where a score is stored).

    :meth:`add` takes one sample at a time, writing the files of its frames not met before;
    :meth:`finish` writes ``all_metadata.npz``. Memory grows with the frames' metadata only.
    """

    root: Path
    jpeg_quality: int = 95
    measure: bool = False
    scenes: dict[str, int] = dataclasses.field(default_factory=dict)
    frames: dict[tuple[str, str], tuple[int, str]] = dataclasses.field(default_factory=dict)
    basenames: dict[tuple[str, str], str] = dataclasses.field(default_factory=dict)
    sceneids: list[int] = dataclasses.field(default_factory=list)
    images: list[str] = dataclasses.field(default_factory=list)
    intrinsics: list[np.ndarray] = dataclasses.field(default_factory=list)
    trajectories: list[np.ndarray] = dataclasses.field(default_factory=list)
    pairs: list[tuple[int, int, float]] = dataclasses.field(default_factory=list)
    counts: Counter = dataclasses.field(default_factory=Counter)

    def add(self, sample: Sample, where: str) -> None:
        """Add a sample's frames (those not met before) and pairs; ``where`` (its shard and
        key) names it in an error."""
        check_exportable(sample, where)
        scene = scene_folder(sample)
        indices = [self._frame(scene, view, where) for view in sample.views]
        for pair in sample_pairs(sample, self.measure):
            self.pairs.append((indices[pair.first - 1], indices[pair.second - 1], pair.covisibility))
            self.counts["covisibility stored" if pair.stored else "covisibility measured"] += 1
        self.counts["samples"] += 1
        self.counts["samples not in metres"] += not sample.metric_scale

    def _frame(self, scene: str, view: View, where: str) -> int:
        """The image index of ``view`` in ``scene``, its files written when first met."""
        fingerprint = _fingerprint(view)
        known = self.frames.get((scene, view.frame))
        if known is not None:
            if known[1] != fingerprint:
                raise InputError(f"{where}: frame {view.frame} of scene {scene} differs (image, depth, K or pose) "
                                 "from the same frame in an earlier sample; export sets that name other frames "
                                 "alike (another --size, another synth run) to separate ROOTs")
            return known[0]
        basename = self._basename(scene, view.frame, where)
        self._write_files(scene, basename, view)
        index = len(self.images)
        self.frames[scene, view.frame] = (index, fingerprint)
        self.sceneids.append(self.scenes.setdefault(scene, len(self.scenes)))
        self.images.append(basename)
        self.intrinsics.append(opencv_intrinsics(view.K))
        self.trajectories.append(camera_to_world(view.R, view.t))
        return index

    def _basename(self, scene: str, frame: str, where: str) -> str:
        """The frame's file name without extension, unique in its scene."""
        basename = sanitize_key(frame)
        other = self.basenames.setdefault((scene, basename), frame)
        if other != frame:
            raise InputError(f"{where}: frames {other!r} and {frame!r} of scene {scene} both become the file "
                             f"name {basename}")
        return basename

    def _write_files(self, scene: str, basename: str, view: View) -> None:
        depth = depth_png(view.depth)
        self.counts["depth pixels"] += depth.valid
        self.counts["depth pixels out of range"] += depth.out_of_range
        self.counts["sky pixels"] += depth.sky
        folder = self.root / scene
        _write(folder / IMAGES / f"{basename}.jpg", cv2.cvtColor(view.image, cv2.COLOR_RGB2BGR),
               [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        _write(folder / DEPTH / f"{basename}.png", depth.values, [])

    def finish(self) -> None:
        """Write ``all_metadata.npz``."""
        np.savez(self.root / METADATA,
                 scenes=np.array(list(self.scenes), dtype=str),
                 sceneids=np.array(self.sceneids, np.int64),
                 images=np.array(self.images, dtype=str),
                 intrinsics=np.array(self.intrinsics, np.float64).reshape(-1, 3, 3),
                 trajectories=np.array(self.trajectories, np.float64).reshape(-1, 4, 4),
                 pairs=np.array(self.pairs, np.float64).reshape(-1, 3))


def _write(path: Path, pixels: np.ndarray, options: list[int]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), pixels, options):
        raise InputError(f"{path}: cannot write")
