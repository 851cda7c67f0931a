"""A training sample: N views of one scene, a key view with its depth and N - 1 source views.

The record layouts are fixed in docs/conventions.md ("A sample") and declared here once:
:data:`MEMBERS` (the arrays each view stores, ``image{i}``, ``depth{i}``, ``normals{i}``) and
the ``meta.json`` fields (:data:`VIEW_FIELDS`, :data:`SAMPLE_FIELDS`, :data:`PAIR_FIELDS`), which
the encoders and ``from_decoded`` here, the reader's member decoding and ``verify``'s checks
read. Format 1, a pair: ``image1``, ``image2``, ``depth1`` (+ optional ``depth2``,
``normals1``) and one ``K``, under a key ``{source}-{scene}-{frame1}-{frame2}`` sanitised to
``[A-Za-z0-9_-]``. Format 2, N views each at its own size, with ``views`` and ``keyview`` in
``meta.json``. One type holds a sample in memory, :class:`Sample`, whichever format it was
read from, and chooses the format when it is encoded; a pair is a sample of two views. With
``--codec webp`` or ``demon-h5-like`` the images are ``.webp`` (:mod:`demon_data.codecs`).
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any, NamedTuple

import numpy as np

from . import codecs
from .scene_record import SceneRecord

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


# What a sample stores, declared once: the encoders and ``from_decoded`` below, the reader's
# member decoding (demon_data/shards/reader.py) and the checks of ``verify``
# (demon_data/inspection/validate.py) all read these tables. docs/adding-a-sample-field.md.

EVERY_VIEW, KEY_VIEW, WHERE_STORED = "every view", "key view", "where stored"


@dataclasses.dataclass(frozen=True)
class Member:
    """An array stored per view as the member ``{stem}{i}.<extension>`` and held by the
    :class:`View` attribute ``stem``; format 1 stores it for the views ``pair_views`` names
    (1: the key view, 2: the source view).

    ``stored``: in every view, always in the key view (optional in the others), or only where
    a writer stores it. ``channels``: the EXR channels of a float map, one (an ``[H, W]`` map)
    or several (``[H, W, C]``); none: an 8-bit RGB image in the codec's image format.
    ``codec_compression``: the EXR takes the codec's float-map compression (DWAB with ``webp``,
    lossless only for channels DWAB does not treat as colour: not R, G, B, Y), else ZIP.
    ``nonnegative``: a valid map has no negative value.

    How it is resampled and trained on (:mod:`demon_data.crops`, :mod:`demon_model.data`):
    ``interpolation``, how it is resampled to another K or crop: ``area`` (area-averaged,
    then bilinear; grey outside) or ``nearest`` (the nearest source pixel, never averaged
    across an edge; 0 outside). ``camera_vector``: its channels are a vector's x, y, z in camera
    coordinates, whose signs a flip of the camera frame changes (x for a mirror, x and y for
    a 180-degree rotation). ``trained_views``: the views of a pair (1: the key view, 2: the
    source view) whose map a training batch holds as ``{stem}{n}``, where every sample of
    the batch has it."""

    stem: str
    stored: str
    pair_views: tuple[int, ...]
    channels: tuple[str, ...] = ()
    codec_compression: bool = False
    nonnegative: bool = False
    interpolation: str = "nearest"
    camera_vector: bool = False
    trained_views: tuple[int, ...] = ()

    @property
    def is_image(self) -> bool:
        return not self.channels

    def required(self, number: int, keyview: int) -> bool:
        """Whether view ``number`` must store this member."""
        return self.stored == EVERY_VIEW or (self.stored == KEY_VIEW and number == keyview)

    def name(self, number: int, codec: "codecs.Codec") -> str:
        return f"{self.stem}{number}.{self.extension(codec)}"

    def extension(self, codec: "codecs.Codec") -> str:
        return codec.image_format if self.is_image else "exr"

    def encode(self, value: np.ndarray, codec: "codecs.Codec") -> bytes:
        if self.is_image:
            return codec.encode_image(value)
        planes = [value] if len(self.channels) == 1 else [value[..., i] for i in range(len(self.channels))]
        compression = codec.depth_compression if self.codec_compression else "ZIP"
        return codec.encode_exr(dict(zip(self.channels, planes)), compression)

    def decode(self, data: bytes) -> np.ndarray:
        if self.is_image:
            return codecs.decode_image(data)
        channels = codecs.decode_exr(data)
        if len(self.channels) == 1:
            return channels[self.channels[0]]
        return np.stack([channels[name] for name in self.channels], -1)

    def read(self, record: dict, number: int, required: bool):
        """View ``number``'s value in a decoded record (None where not stored); a KeyError where
        ``required`` and missing (an image always is)."""
        if self.is_image:
            return image_member(record, f"{self.stem}{number}")
        name = f"{self.stem}{number}.exr"
        return record[name] if required else record.get(name)


#: The members of a view, in the order they are checked (the image first: it gives the size).
MEMBERS = (
    Member("image", EVERY_VIEW, (1, 2), interpolation="area", trained_views=(1, 2)),
    Member("depth", KEY_VIEW, (1, 2), ("Z",), codec_compression=True, nonnegative=True, trained_views=(1,)),
    Member("normals", WHERE_STORED, (1,), codecs.NORMAL_CHANNELS, camera_vector=True, trained_views=(1,)),
)
IMAGE_STEMS = tuple(member.stem for member in MEMBERS if member.is_image)
MEMBER_NAME = re.compile(rf"({'|'.join(member.stem for member in MEMBERS)})(\d+)\.(.*)$")


def member_of(name: str) -> Member | None:
    """The declared member a record's member name (``depth3.exr``) is, or None."""
    match = MEMBER_NAME.match(name)
    if match is None:
        return None
    member = next(member for member in MEMBERS if member.stem == match.group(1))
    extensions = IMAGE_EXTENSIONS if member.is_image else ("exr",)
    return member if match.group(3) in extensions else None


_REQUIRED = object()


@dataclasses.dataclass(frozen=True)
class MetaField:
    """A key of ``meta.json`` and the attribute of the same name that holds it: its JSON type
    (``str``, ``bool``, ``int``, ``dict``; ``list``: of names), or for a float64 array its
    shape (stored as nested lists). ``nullable``: null where unknown. ``default``: a factory
    of the value a record without the key reads as (records written before it existed);
    ``source_views``: stored for source views only; ``omit_empty``: left out where empty
    (None, or an empty object)."""

    name: str
    type: type | tuple[int, ...]
    nullable: bool = False
    default: Any = _REQUIRED
    source_views: bool = False
    omit_empty: bool = False

    @property
    def shape(self) -> tuple[int, ...] | None:
        return self.type if isinstance(self.type, tuple) else None

    @property
    def required(self) -> bool:
        """Whether every record has this key (it has no default)."""
        return self.default is _REQUIRED

    def encode(self, value):
        if self.shape is not None:
            return _matrix(value)
        if self.type is list:
            return [str(item) for item in value]
        return value if self.type is dict else self.type(value)

    def decode(self, meta: dict):
        value = meta[self.name] if self.required else meta.get(self.name, _REQUIRED)
        if value is _REQUIRED:
            return self.default()
        if self.shape is not None:
            return _array(value, self.shape)
        return tuple(value) if self.type is list else value


#: Each view object of format 2's ``views`` (its ``size`` is its image's, written by
#: :meth:`View.meta` and checked against the image).
VIEW_FIELDS = (
    MetaField("frame", str),
    MetaField("K", (3, 3)),
    MetaField("R", (3, 3), nullable=True),
    MetaField("t", (3,), nullable=True),
    MetaField("scores", dict, default=dict, source_views=True),
    MetaField("time", float, nullable=True, default=lambda: None, omit_empty=True),
)
#: What describes a sample as a whole, in both formats (besides ``format``, and format 2's
#: ``keyview``, ``views`` and ``frames``, which :meth:`Sample.meta` derives from the views).
SAMPLE_FIELDS = (
    MetaField("metric_scale", bool),
    MetaField("motion_known", bool),
    MetaField("source", str),
    MetaField("scene", str),
    MetaField("scores", dict, default=dict),
    MetaField("generator", dict, default=dict),
    MetaField("extra", dict, default=dict, omit_empty=True),
)
#: Format 1's fields beside :data:`SAMPLE_FIELDS`; a 2-view format-2 sample writes them too
#: (``frames``, which format 2 always writes, with the same value).
PAIR_FIELDS = (
    MetaField("K", (3, 3)),
    MetaField("R", (3, 3), nullable=True),
    MetaField("t", (3,), nullable=True),
    MetaField("pose1", (3, 4), nullable=True, default=lambda: None),
    MetaField("pose2", (3, 4), nullable=True, default=lambda: None),
    MetaField("frames", list),
)


def encode_fields(fields, holder, **values) -> dict[str, Any]:
    """``meta.json`` entries of ``fields`` from ``holder``'s attributes (``values`` given by name
    instead), empty ``omit_empty`` ones left out."""
    entries = {}
    for field in fields:
        value = values[field.name] if field.name in values else getattr(holder, field.name)
        if not (field.omit_empty and (value is None or value == {})):
            entries[field.name] = field.encode(value)
    return entries


def decode_fields(fields, meta: dict) -> dict[str, Any]:
    """The attributes of ``fields`` read from ``meta.json``."""
    return {field.name: field.decode(meta) for field in fields}


def is_pair_count(views: int) -> bool:
    """Whether samples of ``views`` views are pairs: the one place that says a pair is N = 2
    (a writer's counters and generator meta name pairs as they did before views existed)."""
    return views == 2


@dataclasses.dataclass
class View:
    """One view of a sample: its image at its own size with its K, its world-to-camera pose
    (``X_cam = R X_world + t``; None where the motion is unknown), its depth and normals where
    stored, for a source view its ``scores`` against the key view, and the frame's ``time``
    (seconds, where the source states one; written only where known)."""

    image: np.ndarray
    K: np.ndarray
    frame: str
    R: np.ndarray | None = None
    t: np.ndarray | None = None
    depth: np.ndarray | None = None
    normals: np.ndarray | None = None
    scores: dict[str, Any] = dataclasses.field(default_factory=dict)
    time: float | None = None

    @property
    def size(self) -> tuple[int, int]:
        """``(W, H)`` of the image."""
        return int(self.image.shape[1]), int(self.image.shape[0])

    @property
    def pose(self) -> np.ndarray | None:
        """The world-to-camera ``[3, 4]`` matrix, or None."""
        return None if self.R is None else pose_matrix(self.R, self.t)

    def meta(self, is_key: bool) -> dict[str, Any]:
        """This view's object in ``meta.json`` ``views`` (:data:`VIEW_FIELDS` and ``size``)."""
        fields = [field for field in VIEW_FIELDS if not (is_key and field.source_views)]
        return {**encode_fields(fields, self), "size": list(self.size)}


class Motion(NamedTuple):
    """The motion from one view to another, ``X_cam2 = R X_cam1 + t`` (None, None: unknown)."""

    R: np.ndarray | None
    t: np.ndarray | None


def _relative(first: View, second: View) -> Motion:
    """The motion from view ``first`` to view ``second`` (in float64, as the writers have
    always computed a pair's motion), or ``(None, None)``."""
    if first.R is None or second.R is None:
        return Motion(None, None)
    from .geometry import np as geometry

    return Motion(*geometry.relative_motion(first.R, first.t, second.R, second.t))


@dataclasses.dataclass
class Sample:
    """N >= 2 views of one scene in view order; ``keyview`` (1-based) is the one whose depth is
    always stored (docs/conventions.md, "A sample"). Every writer builds this type and every
    reader gives it; :meth:`encode` chooses the layout: a pair (:attr:`is_pair`: two views of
    one size and K, the key view first) is written as format 1, any other sample as format 2.
    :meth:`pair` gives the key view with one source view as such a pair, its ``scores`` the
    sample's updated with the source view's.

    ``world_poses`` is false where only the motion between two views is known (a format-1
    pair stored without ``pose1``, ``pose2``): view 1 is then the world frame and the pair is
    written without poses again. ``stored_motion`` is format 1's ``R``, ``t`` of a pair read
    from that layout: its :meth:`motion` and what it encodes, so that a record read and written
    back keeps its bytes (recomputing them from the poses can differ in the last bit, or in
    the sign of a zero); None for a sample built from views. ``scene_record``: a scene's
    measurements of every ordered pair of its views (:mod:`demon_data.scene_record`), None
    for any other sample."""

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
    stored_motion: Motion | None = None
    scene_record: SceneRecord | None = None

    def __post_init__(self):
        if len(self.views) < 2:
            raise ValueError(f"a sample needs at least 2 views, got {len(self.views)}")
        if not 1 <= self.keyview <= len(self.views) or (len(self.views) == 2 and self.keyview != 1):
            raise ValueError(f"keyview {self.keyview} is not a view number of {len(self.views)} (1 for 2 views)")
        if self.key_view.depth is None:
            raise ValueError("the key view has no depth")
        if any((view.R is None) == self.motion_known for view in self.views):
            raise ValueError("every view has a pose exactly when motion_known")
        if self.stored_motion is not None and not is_pair_count(len(self.views)):
            raise ValueError("only a pair has a stored motion")
        if self.scene_record is not None and self.scene_record.count != len(self.views):
            raise ValueError(f"a scene of {len(self.views)} views with {self.scene_record.count} x "
                             f"{self.scene_record.count} measurements")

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

    def motion(self, number: int | None = None) -> Motion:
        """The motion from the key view to source view ``number`` (None: a pair's one source
        view): ``stored_motion`` where a pair has one, else from the two views' poses."""
        if number is None:
            (number,) = self._pair_source()
        if self.stored_motion is not None:
            return self.stored_motion
        return _relative(self.key_view, self.views[number - 1])

    def _pair_source(self) -> list[int]:
        if not is_pair_count(len(self.views)):
            raise ValueError(f"a {len(self.views)}-view sample is not a pair; read it as views or as pairs")
        return self.source_numbers

    def meta(self, format: int | None = None) -> dict[str, Any]:
        """The content of ``meta.json`` in ``format`` (None: the one :meth:`encode` chooses)."""
        if self._format(format) == FORMAT_VERSION:
            return self._pair_meta()
        meta = {
            "format": MULTIVIEW_FORMAT_VERSION,
            "keyview": self.keyview,
            "views": [view.meta(number == self.keyview) for number, view in enumerate(self.views, 1)],
            "frames": list(self.frames),
            **encode_fields(SAMPLE_FIELDS, self),
        }
        if is_pair_count(len(self.views)):
            meta.update(self._pair_fields())
        if self.scene_record is not None:
            meta.update(self.scene_record.meta())
        return meta

    def _format(self, format: int | None) -> int:
        return format or (FORMAT_VERSION if self.is_pair and self.scene_record is None else MULTIVIEW_FORMAT_VERSION)

    def _pair_fields(self, **values) -> dict[str, Any]:
        """The :data:`PAIR_FIELDS` of a 2-view sample (``values`` given by name instead)."""
        first, second = self.views
        motion = self.motion()
        return encode_fields(PAIR_FIELDS, self, K=first.K, R=motion.R, t=motion.t, pose1=self._pose(first),
                             pose2=self._pose(second), **values)

    def _pair_meta(self) -> dict[str, Any]:
        """Format 1's ``meta.json``: one K, the motion, and the scores of the pair as a whole."""
        _, source = self._pair_views(self._pair_source()[0])
        scores = {**self.scores, **source.scores}
        return {"format": FORMAT_VERSION, **self._pair_fields(frames=self.frames),
                **encode_fields(SAMPLE_FIELDS, self, scores=scores)}

    def encode(self, codec: str | None = None, *, format: int | None = None) -> dict[str, bytes | str]:
        """The WebDataset record, images and depth stored with ``codec`` (a name of
        :data:`demon_data.codecs.CODECS`; None: the default). ``format`` None: format 1 for a
        pair (:attr:`is_pair`), else format 2. Format 1 stores the members of the views each
        member's ``pair_views`` names, format 2 every member where stored; ``meta.json``."""
        if self._format(format) == FORMAT_VERSION:
            meta, stored = self._pair_meta(), [(member, number) for member in MEMBERS for number in member.pair_views]
        else:
            meta = self.meta(MULTIVIEW_FORMAT_VERSION)
            stored = [(member, number) for number in range(1, len(self.views) + 1) for member in MEMBERS]
        members = self._members(stored, codecs.get_codec(codec))
        return {"__key__": self.key, **members, "meta.json": codecs.encode_json(meta)}

    def _members(self, stored: list[tuple[Member, int]], codec: "codecs.Codec") -> dict[str, bytes]:
        """The encoded members of ``(member, view number)``: each the view holds or must store."""
        encoded = {}
        for member, number in stored:
            value = getattr(self.views[number - 1], member.stem)
            if value is not None or member.required(number, self.keyview):
                encoded[member.name(number, codec)] = member.encode(value, codec)
        return encoded

    @classmethod
    def from_decoded(cls, record: dict[str, Any]) -> "Sample":
        """Build from a decoded record of either format (format 1 reads as 2 views)."""
        meta = record["meta.json"]
        if "views" not in meta:
            return cls._from_pair_record(record)
        views = [
            View(**decode_fields(VIEW_FIELDS, view),
                 **{member.stem: member.read(record, number, member.stored == EVERY_VIEW) for member in MEMBERS})
            for number, view in enumerate(meta["views"], 1)
        ]
        return cls(views=views, keyview=meta["keyview"], scene_record=SceneRecord.from_meta(meta),
                   **decode_fields(SAMPLE_FIELDS, meta))

    @classmethod
    def _from_pair_record(cls, record: dict[str, Any]) -> "Sample":
        """A format-1 record as two views sharing its K, its scores those of view 2, its ``R``,
        ``t`` kept as ``stored_motion``; without stored poses view 1 is the world frame
        (``world_poses`` false)."""
        pair = decode_fields(PAIR_FIELDS, record["meta.json"])
        fields = decode_fields(SAMPLE_FIELDS, record["meta.json"])
        world_poses = pair["pose1"] is not None and pair["pose2"] is not None
        poses = [None, None]
        if fields["motion_known"]:
            poses = [pair["pose1"], pair["pose2"]] if world_poses else [
                pose_matrix(np.eye(3), np.zeros(3)), pose_matrix(pair["R"], pair["t"])]
        views = [View(K=pair["K"], frame=pair["frames"][number - 1],
                      R=None if pose is None else pose[:, :3], t=None if pose is None else pose[:, 3],
                      scores=fields["scores"] if number == 2 else {},
                      **{member.stem: member.read(record, number, member.required(number, 1))
                         if number in member.pair_views else None for member in MEMBERS})
                 for number, pose in enumerate(poses, 1)]
        stored_motion = Motion(pair["R"], pair["t"]) if fields["motion_known"] else None
        return cls(views=views, world_poses=world_poses, stored_motion=stored_motion,
                   **{**fields, "scores": {}})

    def _pose(self, view: View) -> np.ndarray | None:
        return view.pose if self.world_poses else None

    def pair(self, number: int) -> "Sample":
        """The key view (as view 1) with source view ``number`` (as view 2), its ``scores`` the
        sample's updated with that view's; a ValueError where the two differ in size or K
        (resample them to one first)."""
        key, source = self._pair_views(number)
        return dataclasses.replace(self, views=[key, source], keyview=1, scores={**self.scores, **source.scores})

    def _pair_views(self, number: int) -> tuple[View, View]:
        """The key view and source view ``number``, checked to share one size and K."""
        key, source = self.key_view, self.views[number - 1]
        if number == self.keyview:
            raise ValueError(f"view {number} is the key view, not a source view")
        if key.size != source.size or not np.array_equal(key.K, source.K):
            raise ValueError(f"views {self.keyview} and {number} differ in size or K; resample them to one first")
        return key, source

    def pairs(self) -> list["Sample"]:
        """The key view with each source view, in view order; a scene's admitted pairs
        (docs/conventions.md, reading as pairs)."""
        if self.scene_record is not None:
            return [self._scene_pair(i, j, scores) for i, j, scores in self.scene_record.admitted()]
        return [self.pair(number) for number in self.source_numbers]

    def _scene_pair(self, i: int, j: int, scores: dict[str, Any]) -> "Sample":
        """Views ``i`` and ``j`` (0-based) of a scene as a pair, its scores the pair's measurements."""
        first, second = self.views[i], self.views[j]
        if first.size != second.size or not np.array_equal(first.K, second.K):
            raise ValueError(f"views {i + 1} and {j + 1} differ in size or K; resample them to one first")
        return dataclasses.replace(self, views=[dataclasses.replace(first, scores={}), dataclasses.replace(
            second, scores=scores)], keyview=1, scores={**self.scores, **scores}, scene_record=None)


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
