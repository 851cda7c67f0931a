"""One training pair: two images, depth of view 1, intrinsics and the motion between them.

The record layout is fixed in docs/conventions.md ("A sample"): ``image1.png``, ``image2.png``,
``depth1.exr`` (+ optional ``depth2.exr``, ``normals1.exr``) and ``meta.json``, under a key
``{source}-{scene}-{frame1}-{frame2}`` sanitised to ``[A-Za-z0-9_-]``; with ``--codec webp``
or ``demon-h5-like`` the images are ``image1.webp``, ``image2.webp`` (:mod:`demon_data.codecs`).
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any

import numpy as np

from . import codecs

_UNSAFE = re.compile(r"[^A-Za-z0-9_-]")
FORMAT_VERSION = 1
IMAGE_EXTENSIONS = tuple(sorted({codec.image_format for codec in codecs.CODECS.values()}))


def sanitize_key(text: str) -> str:
    """Replace every character outside ``[A-Za-z0-9_-]`` by ``_`` (WebDataset splits at dots)."""
    return _UNSAFE.sub("_", text)


def image_member(record: dict, stem: str):
    """Image ``stem`` (``image1``, ``image2``) of a record, whichever codec stored it."""
    for extension in IMAGE_EXTENSIONS:
        if f"{stem}.{extension}" in record:
            return record[f"{stem}.{extension}"]
    raise KeyError(f"{stem}.png")


def _matrix(value):
    return None if value is None else np.asarray(value, dtype=np.float64).tolist()


def _array(value, shape):
    return None if value is None else np.asarray(value, dtype=np.float64).reshape(shape)


@dataclasses.dataclass
class PairSample:
    """A pair in memory. Depth is camera z, float32: 0 unknown, +inf sky (docs/conventions.md)."""

    image1: np.ndarray
    image2: np.ndarray
    depth1: np.ndarray
    K: np.ndarray
    R: np.ndarray | None
    t: np.ndarray | None
    source: str
    scene: str
    frames: tuple[str, str]
    pose1: np.ndarray | None = None
    pose2: np.ndarray | None = None
    metric_scale: bool = True
    motion_known: bool = True
    depth2: np.ndarray | None = None
    normals1: np.ndarray | None = None
    scores: dict[str, Any] = dataclasses.field(default_factory=dict)
    generator: dict[str, Any] = dataclasses.field(default_factory=dict)
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def key(self) -> str:
        return sanitize_key(f"{self.source}-{self.scene}-{self.frames[0]}-{self.frames[1]}")

    def meta(self) -> dict[str, Any]:
        """The content of ``meta.json``."""
        return {
            "format": FORMAT_VERSION,
            "K": _matrix(self.K),
            "R": _matrix(self.R),
            "t": _matrix(self.t),
            "pose1": _matrix(self.pose1),
            "pose2": _matrix(self.pose2),
            "metric_scale": bool(self.metric_scale),
            "motion_known": bool(self.motion_known),
            "source": self.source,
            "scene": self.scene,
            "frames": [str(frame) for frame in self.frames],
            "scores": self.scores,
            "generator": self.generator,
            **({"extra": self.extra} if self.extra else {}),
        }

    def encode(self, codec: str | None = None) -> dict[str, bytes | str]:
        """The WebDataset record: ``__key__`` plus one bytes value per member, images and depth
        stored with ``codec`` (a name of :data:`demon_data.codecs.CODECS`; None: the default)."""
        chosen = codecs.get_codec(codec)
        image = chosen.image_format
        record = {
            "__key__": self.key,
            f"image1.{image}": chosen.encode_image(self.image1),
            f"image2.{image}": chosen.encode_image(self.image2),
            "depth1.exr": codecs.encode_depth(self.depth1, chosen),
            "meta.json": codecs.encode_json(self.meta()),
        }
        if self.depth2 is not None:
            record["depth2.exr"] = codecs.encode_depth(self.depth2, chosen)
        if self.normals1 is not None:
            record["normals1.exr"] = codecs.encode_normals(self.normals1, chosen)
        return record

    @classmethod
    def from_decoded(cls, record: dict[str, Any]) -> "PairSample":
        """Build from a record whose members were decoded by :func:`demon_data.shards.reader.decode_member`."""
        meta = record["meta.json"]
        return cls(
            image1=image_member(record, "image1"),
            image2=image_member(record, "image2"),
            depth1=record["depth1.exr"],
            K=_array(meta["K"], (3, 3)),
            R=_array(meta["R"], (3, 3)),
            t=_array(meta["t"], (3,)),
            source=meta["source"],
            scene=meta["scene"],
            frames=tuple(meta["frames"]),
            pose1=_array(meta.get("pose1"), (3, 4)),
            pose2=_array(meta.get("pose2"), (3, 4)),
            metric_scale=meta["metric_scale"],
            motion_known=meta["motion_known"],
            depth2=record.get("depth2.exr"),
            normals1=record.get("normals1.exr"),
            scores=meta.get("scores", {}),
            generator=meta.get("generator", {}),
            extra=meta.get("extra", {}),
        )


def pose_matrix(r, t) -> np.ndarray:
    """A world-to-camera ``[3, 4]`` matrix ``[R | t]``."""
    return np.concatenate([np.asarray(r, np.float64), np.asarray(t, np.float64).reshape(3, 1)], 1)


def pair_scores(depth1, depth2, K, R12, t12) -> dict[str, float]:
    """The scores stored with a rendered pair (``meta.json`` ``scores``), rounded to 6 digits.

    ``rotation_deg`` and ``triangulation_deg`` (the median over view 1's pixels) in degrees,
    ``visible``: the share of view 1's pixels with depth that land inside view 2 and are not
    occluded there (view 2's depth), ``sky1``, ``sky2``: the share of sky (+inf) in each view.
    """
    from .geometry import np as geometry

    K = np.asarray(K)
    scores = {
        "rotation_deg": float(np.degrees(geometry.rotation_angle(R12))),
        "triangulation_deg": float(np.degrees(geometry.median_triangulation_angle(depth1, K, R12, t12))),
        "visible": float(geometry.visible_fraction(depth1, K, R12, t12, depth2.shape, depth2=depth2)),
        "sky1": float(np.isinf(depth1).mean()),
        "sky2": float(np.isinf(depth2).mean()),
    }
    return {key: round(value, 6) for key, value in scores.items()}
