"""Are a training and a test set disjoint? ``demon-data check-splits TRAIN TEST``.

Two sets overlap where a sequence or scene is in both:

- by identity: the same source and scene (video sources compared by their recording's name,
  so TUM's ``rgbd_dataset_freiburg1_desk`` and ``fr1_desk`` are one; generated scenes by
  seed and name, since Synth scene ``000003`` of two seeds are different scenes); the scenes
  a set holds are read from its manifest where the writer recorded them (every shard's
  ``scenes``), else from the samples' ``meta.json``;
- by content: a frame whose pixels (image 1 or 2, hashed after decoding, so a frame stored
  with two lossless codecs is one) or whose source file (``extra.source_files``, by sha256)
  is in both, which catches the same recording reached through two sources (a SUN3D
  sequence that is also in 3DMatch) under different names.
"""

from __future__ import annotations

import dataclasses
import hashlib
import re
import numpy as np

from .. import codecs
from ..sample import IMAGE_EXTENSIONS
from ..shards.contents import manifest_scene_counts
from ..shards.reader import manifest_of
from ..sources.files import SOURCE_FILES
from ..writers import source_licence
from ..sources.registry import video_sources


@dataclasses.dataclass
class SplitSide:
    """What one side of a split holds: samples per scene identity, and where each frame
    content hash was seen (``hash -> (scene identity, frame name)``)."""

    samples: dict[tuple, int] = dataclasses.field(default_factory=dict)
    names: dict[tuple, str] = dataclasses.field(default_factory=dict)
    frames: dict[str, tuple[tuple, str]] = dataclasses.field(default_factory=dict)
    total: int = 0


@dataclasses.dataclass
class Overlap:
    """A scene of the training set that is also in the test set, and why."""

    train: str
    test: str
    train_samples: int
    test_samples: int
    same_identity: bool
    shared_frames: int
    generated: bool = False

    def describe(self) -> str:
        where = self.train if self.train == self.test else f"{self.train} (train) and {self.test} (test)"
        same = "same generated scene (source, seed and name)" if self.generated else "same sequence"
        reasons = ([same] if self.same_identity else []) + (
            [f"{self.shared_frames} frame{'s' if self.shared_frames != 1 else ''} with the same content"]
            if self.shared_frames else [])
        return (f"{where}: {self.train_samples} train and {self.test_samples} test samples; "
                + ", ".join(reasons))


def recording_name(source: str, scene: str) -> str:
    """The name of a recording comparable across sources: lower case, letters and digits only,
    a leading dataset name dropped (3DMatch's ``sun3d-home_at-home_at_scan1`` is SUN3D's
    ``home_at/home_at_scan1``), TUM's short names expanded to folder names' form."""
    for registered in video_sources():
        if registered.name == source and registered.short_name:
            scene = registered.short_name(scene)
    text = re.sub(r"[^a-z0-9]", "", scene.lower())
    for prefix in ("sun3d", "7scenes", "scannet", "rgbddataset"):
        if text.startswith(prefix) and len(text) > len(prefix):
            text = text[len(prefix):]
    return text


def _generated(source: str) -> bool:
    licence = source_licence(source)
    return licence is not None and licence.generated


def scene_identity(source: str, scene: str, seed) -> tuple:
    """What makes two scenes the same: the recording's name, or for generated scenes the
    source, seed and name."""
    if _generated(source):
        return ("generated", source, seed, scene)
    return ("recording", recording_name(source, scene))


def pixel_hash(image: np.ndarray) -> str:
    digest = hashlib.sha256(f"{image.shape}{image.dtype}".encode())
    digest.update(np.ascontiguousarray(image).tobytes())
    return digest.hexdigest()


def _image_members(record: dict, views: int):
    """The encoded image of each view (``image1`` ... ``image{N}``), whichever codec stored it."""
    for number in range(1, views + 1):
        for extension in IMAGE_EXTENSIONS:
            if f"image{number}.{extension}" in record:
                yield record[f"image{number}.{extension}"]


def _source_file_hashes(meta: dict):
    files = (meta.get("extra") or {}).get(SOURCE_FILES) or {}
    for index, frame in enumerate(meta["frames"]):
        for path, sha in (files.get(f"view{index + 1}") or {}).items():
            yield f"file:{sha}", str(frame)


def scan(spec, raw_records, bar=None) -> SplitSide:
    """Read one side: its scenes from the manifest where recorded, its frames' hashes from the
    samples (``raw_records``: undecoded WebDataset records of ``spec``)."""
    side = SplitSide()
    manifest = manifest_of(spec)
    recorded = manifest_scene_counts(manifest) if manifest else None
    seed = manifest.get("seed") if manifest else None
    if recorded is not None:
        for source, scenes in recorded.items():
            for scene, samples in scenes.items():
                identity = scene_identity(source, scene, seed)
                side.samples[identity] = side.samples.get(identity, 0) + samples
                side.names.setdefault(identity, f"{source}/{scene}")
    for record in raw_records:
        meta = codecs.decode_json(record["meta.json"])
        identity = scene_identity(meta["source"], meta["scene"], meta.get("generator", {}).get("seed", seed))
        side.names.setdefault(identity, f"{meta['source']}/{meta['scene']}")
        if recorded is None:
            side.samples[identity] = side.samples.get(identity, 0) + 1
        side.total += 1
        for index, data in enumerate(_image_members(record, len(meta["frames"]))):
            side.frames.setdefault(f"pixels:{pixel_hash(codecs.decode_image(data))}",
                                   (identity, str(meta["frames"][index])))
        for key, frame in _source_file_hashes(meta):
            side.frames.setdefault(key, (identity, frame))
        if bar is not None:
            bar.update(1)
    return side


def overlaps(train: SplitSide, test: SplitSide) -> list[Overlap]:
    """Every pair of (train scene, test scene) that is the same scene or shares a frame."""
    shared: dict[tuple, set] = {}
    for key, (identity, frame) in train.frames.items():
        if key in test.frames:
            shared.setdefault((identity, test.frames[key][0]), set()).add(frame)
    pairs = set(shared) | {(identity, identity) for identity in train.samples if identity in test.samples}
    found = [Overlap(train.names[a], test.names[b], train.samples.get(a, 0), test.samples.get(b, 0),
                     a == b, len(shared.get((a, b), ())), a[0] == "generated") for a, b in pairs]
    return sorted(found, key=lambda overlap: (overlap.train, overlap.test))
