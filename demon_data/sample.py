"""A training sample: N views of one scene, a key view with its depth and N - 1 source views.

The record layouts are fixed in docs/conventions.md ("A sample"). Format 1, a pair:
``image1.png``, ``image2.png``, ``depth1.exr`` (+ optional ``depth2.exr``, ``normals1.exr``) and
``meta.json`` with one ``K``, under a key ``{source}-{scene}-{frame1}-{frame2}`` sanitised to
``[A-Za-z0-9_-]``. Format 2, N views each at its own size: ``image{i}``, ``depth{k}`` of the
key view, optional ``depth{i}``, ``normals{i}`` and a ``meta.json`` with ``views`` and
``keyview``. One type holds a sample in memory, :class:`Sample`, and chooses the format when
it is encoded; :class:`PairSample` is a sample read as a pair (format 1's fields). With ``--codec webp`` or
``demon-h5-like`` the images are ``.webp`` (:mod:`demon_data.codecs`).
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any

import numpy as np

from . import codecs

_UNSAFE = re.compile(r"[^A-Za-z0-9_-]")
FORMAT_VERSION = 1
MULTIVIEW_FORMAT_VERSION = 2
IMAGE_EXTENSIONS = tuple(sorted({codec.image_format for codec in codecs.CODECS.values()}))


def sanitize_key(text: str) -> str:
    """Replace every character outside ``[A-Za-z0-9_-]`` by ``_`` (WebDataset splits at dots)."""
    return _UNSAFE.sub("_", text)


def sample_key(source: str, scene: str, frames) -> str:
    """``{source}-{scene}-{frame1}-...-{frameN}`` sanitised (docs/conventions.md, "A sample")."""
    return sanitize_key("-".join([source, scene, *map(str, frames)]))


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


def is_pair_count(views: int) -> bool:
    """Whether samples of ``views`` views are pairs: the one place that says a pair is N = 2
    (a writer's counters and generator meta name pairs as they did before views existed)."""
    return views == 2


@dataclasses.dataclass
class View:
    """One view of a sample: its image at its own size with its K, its world-to-camera pose
    (``X_cam = R X_world + t``; None where the motion is unknown), its depth and normals where
    stored, and for a source view its ``scores`` against the key view."""

    image: np.ndarray
    K: np.ndarray
    frame: str
    R: np.ndarray | None = None
    t: np.ndarray | None = None
    depth: np.ndarray | None = None
    normals: np.ndarray | None = None
    scores: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def size(self) -> tuple[int, int]:
        """``(W, H)`` of the image."""
        return int(self.image.shape[1]), int(self.image.shape[0])

    @property
    def pose(self) -> np.ndarray | None:
        """The world-to-camera ``[3, 4]`` matrix, or None."""
        return None if self.R is None else pose_matrix(self.R, self.t)

    def meta(self, is_key: bool) -> dict[str, Any]:
        """This view's object in ``meta.json`` ``views``."""
        meta = {"frame": str(self.frame), "K": _matrix(self.K), "size": list(self.size),
                "R": _matrix(self.R), "t": _matrix(self.t)}
        return meta if is_key else {**meta, "scores": self.scores}


def _relative(first: View, second: View):
    """``(R12, t12)`` from view ``first`` to view ``second`` (in float64, as the writers have
    always computed a pair's motion), or ``(None, None)``."""
    if first.R is None or second.R is None:
        return None, None
    from .geometry import np as geometry

    return geometry.relative_motion(first.R, first.t, second.R, second.t)


@dataclasses.dataclass
class Sample:
    """N >= 2 views of one scene in view order; ``keyview`` (1-based) is the one whose depth is
    always stored (docs/conventions.md, "A sample"). Every writer builds this type and
    :meth:`encode` chooses the layout: a pair (:attr:`is_pair`) is written as format 1, any
    other sample as format 2.

    ``world_poses`` is false where only the motion between two views is known (a format-1
    pair stored without ``pose1``, ``pose2``): view 1 is then the world frame and the pair is
    written without poses again."""

    views: list[View]
    source: str
    scene: str
    keyview: int = 1
    metric_scale: bool = True
    motion_known: bool = True
    scores: dict[str, Any] = dataclasses.field(default_factory=dict)
    generator: dict[str, Any] = dataclasses.field(default_factory=dict)
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)
    world_poses: bool = True

    def __post_init__(self):
        if len(self.views) < 2:
            raise ValueError(f"a sample needs at least 2 views, got {len(self.views)}")
        if not 1 <= self.keyview <= len(self.views) or (len(self.views) == 2 and self.keyview != 1):
            raise ValueError(f"keyview {self.keyview} is not a view number of {len(self.views)} (1 for 2 views)")
        if self.key_view.depth is None:
            raise ValueError("the key view has no depth")
        if any((view.R is None) == self.motion_known for view in self.views):
            raise ValueError("every view has a pose exactly when motion_known")

    @property
    def key(self) -> str:
        return sample_key(self.source, self.scene, self.frames)

    @property
    def frames(self) -> tuple[str, ...]:
        return tuple(str(view.frame) for view in self.views)

    @property
    def key_view(self) -> View:
        return self.views[self.keyview - 1]

    @property
    def source_numbers(self) -> list[int]:
        """The member numbers (1-based) of the source views, in view order."""
        return [number for number in range(1, len(self.views) + 1) if number != self.keyview]

    @property
    def is_pair(self) -> bool:
        """Whether this sample is a pair, stored as format 1: two views of one size and one K."""
        first, second = self.views[0], self.views[-1]
        return is_pair_count(len(self.views)) and first.size == second.size and np.array_equal(first.K, second.K)

    def meta(self) -> dict[str, Any]:
        """The content of ``meta.json`` in format 2 (with the format-1 fields when N = 2)."""
        meta = {
            "format": MULTIVIEW_FORMAT_VERSION,
            "keyview": self.keyview,
            "views": [view.meta(number == self.keyview) for number, view in enumerate(self.views, 1)],
            "metric_scale": bool(self.metric_scale),
            "motion_known": bool(self.motion_known),
            "source": self.source,
            "scene": self.scene,
            "frames": list(self.frames),
            "scores": self.scores,
            "generator": self.generator,
            **({"extra": self.extra} if self.extra else {}),
        }
        if len(self.views) == 2:
            first, second = self.views
            r12, t12 = _relative(first, second)
            meta.update(K=_matrix(first.K), R=_matrix(r12), t=_matrix(t12), pose1=_matrix(self._pose(first)),
                        pose2=_matrix(self._pose(second)))
        return meta

    def encode(self, codec: str | None = None, *, format: int | None = None) -> dict[str, bytes | str]:
        """The WebDataset record, images and depth stored with ``codec`` (a name of
        :data:`demon_data.codecs.CODECS`; None: the default). ``format`` None: format 1 for a
        pair (:attr:`is_pair`, through :meth:`as_pair`), else format 2: ``image{i}``,
        ``depth{i}`` and ``normals{i}`` where stored, ``meta.json``."""
        if (format or (FORMAT_VERSION if self.is_pair else MULTIVIEW_FORMAT_VERSION)) == FORMAT_VERSION:
            return self.as_pair().encode(codec)
        chosen = codecs.get_codec(codec)
        record = {"__key__": self.key}
        for number, view in enumerate(self.views, 1):
            record[f"image{number}.{chosen.image_format}"] = chosen.encode_image(view.image)
            if view.depth is not None:
                record[f"depth{number}.exr"] = codecs.encode_depth(view.depth, chosen)
            if view.normals is not None:
                record[f"normals{number}.exr"] = codecs.encode_normals(view.normals, chosen)
        record["meta.json"] = codecs.encode_json(self.meta())
        return record

    @classmethod
    def from_decoded(cls, record: dict[str, Any]) -> "Sample":
        """Build from a decoded record of either format (format 1 reads as 2 views)."""
        meta = record["meta.json"]
        if "views" not in meta:
            return cls.from_pair(PairSample.from_decoded(record))
        views = [
            View(image=image_member(record, f"image{number}"), K=_array(view["K"], (3, 3)), frame=view["frame"],
                 R=_array(view["R"], (3, 3)), t=_array(view["t"], (3,)), depth=record.get(f"depth{number}.exr"),
                 normals=record.get(f"normals{number}.exr"), scores=view.get("scores", {}))
            for number, view in enumerate(meta["views"], 1)
        ]
        return cls(views=views, source=meta["source"], scene=meta["scene"], keyview=meta["keyview"],
                   metric_scale=meta["metric_scale"], motion_known=meta["motion_known"],
                   scores=meta.get("scores", {}), generator=meta.get("generator", {}), extra=meta.get("extra", {}))

    @classmethod
    def from_pair(cls, pair: "PairSample") -> "Sample":
        """A pair as two views, its scores those of view 2; without stored poses view 1 is the
        world frame (``world_poses`` false)."""
        poses, world_poses = [None, None], pair.pose1 is not None and pair.pose2 is not None
        if pair.motion_known:
            if world_poses:
                poses = [np.asarray(pair.pose1, np.float64), np.asarray(pair.pose2, np.float64)]
            else:
                poses = [pose_matrix(np.eye(3), np.zeros(3)), pose_matrix(pair.R, pair.t)]
        (r1, t1), (r2, t2) = ((None, None) if pose is None else (pose[:, :3], pose[:, 3]) for pose in poses)
        views = [View(pair.image1, np.asarray(pair.K, np.float64), pair.frames[0], r1, t1, pair.depth1, pair.normals1),
                 View(pair.image2, np.asarray(pair.K, np.float64), pair.frames[1], r2, t2, pair.depth2,
                      scores=dict(pair.scores))]
        return cls(views=views, source=pair.source, scene=pair.scene, metric_scale=pair.metric_scale,
                   motion_known=pair.motion_known, generator=pair.generator, extra=pair.extra,
                   world_poses=world_poses)

    def _pose(self, view: View) -> np.ndarray | None:
        return view.pose if self.world_poses else None

    def pair(self, number: int) -> "PairSample":
        """The key view (as view 1) with source view ``number`` (as view 2); a ValueError where
        the two differ in size or K (resample them to one first). Format 1 keeps the key
        view's normals only."""
        key, source = self.key_view, self.views[number - 1]
        if number == self.keyview:
            raise ValueError(f"view {number} is the key view, not a source view")
        if key.size != source.size or not np.array_equal(key.K, source.K):
            raise ValueError(f"views {self.keyview} and {number} differ in size or K; resample them to one first")
        r12, t12 = _relative(key, source)
        return PairSample(
            image1=key.image, image2=source.image, depth1=key.depth, K=np.asarray(key.K, np.float64), R=r12, t=t12,
            source=self.source, scene=self.scene, frames=(key.frame, source.frame), pose1=self._pose(key),
            pose2=self._pose(source), metric_scale=self.metric_scale, motion_known=self.motion_known,
            depth2=source.depth, normals1=key.normals, scores={**self.scores, **source.scores},
            generator=self.generator, extra=self.extra,
        )

    def pairs(self) -> list["PairSample"]:
        """The key view with each source view, in view order (docs/conventions.md, reading as pairs)."""
        return [self.pair(number) for number in self.source_numbers]

    def as_pair(self) -> "PairSample":
        """This sample as its one pair; a ValueError for more views."""
        if not is_pair_count(len(self.views)):
            raise ValueError(f"a {len(self.views)}-view sample is not a pair; read it as views or as pairs")
        return self.pair(self.source_numbers[0])


@dataclasses.dataclass
class PairSample:
    """A sample read as a pair under format 1's names: the key view (``image1``, ``depth1``,
    ``normals1``) and one source view (``image2``, ``depth2``) sharing ``K``, the motion
    ``R``, ``t`` from view 1 to view 2 and the poses. Depth is camera z, float32: 0 unknown,
    +inf sky (docs/conventions.md).

    Writers build :class:`Sample`; a pair is what :meth:`Sample.pair` and the pair readers
    (:func:`demon_data.shards.reader.iter_pair_samples`) give, and what the trainer, the
    statistics and the previews read. It is kept beside :class:`Sample` rather than as
    properties on it because a pair's ``scores`` are the source view's merged with the
    sample's, and because format 1 stores exactly these fields: :meth:`encode` is format 1's
    one writer (a read pair written back stays byte-identical, its ``R`` and ``t`` as read)."""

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
        return sample_key(self.source, self.scene, self.frames)

    def meta(self) -> dict[str, Any]:
        """The content of ``meta.json`` (format 1)."""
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
        """The format-1 WebDataset record: ``__key__`` plus one bytes value per member, images
        and depth stored with ``codec`` (a name of :data:`demon_data.codecs.CODECS`; None: the default)."""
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
        """Build from a record whose members were decoded by :func:`demon_data.shards.reader.decode_member`:
        a format-1 sample or a 2-view format-2 one (their format-1 fields); a sample of more
        views is a ValueError (read it with :meth:`Sample.from_decoded`)."""
        meta = record["meta.json"]
        if len(meta.get("views", ())) > 2:
            raise ValueError(f"a {len(meta['views'])}-view sample is not a pair; read it as views or as pairs")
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
