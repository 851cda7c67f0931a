"""Checks of one decoded sample against the format (docs/conventions.md: depth, a sample).

What a sample holds is read from its declaration in :mod:`demon_data.sample`: the members
(:data:`~demon_data.sample.MEMBERS`: which views store each, an image or a float map of which
channels) and the ``meta.json`` fields (:data:`~demon_data.sample.VIEW_FIELDS`,
``SAMPLE_FIELDS``, ``PAIR_FIELDS``: type or shape, null allowed, optional). A declared field
is checked for its type or shape; the camera's ``K`` and the motion ``R``, ``t`` have the
checks below, and the image size is checked against each view's ``size``.
"""

from __future__ import annotations

import numpy as np

from .. import codecs, scene_record
from ..sample import (IMAGE_EXTENSIONS, MEMBER_NAME, MEMBERS, PAIR_FIELDS, SAMPLE_FIELDS, VIEW_FIELDS, MetaField,
                      image_member, sanitize_key)

#: Format 1's required members (images named in the default codec's format: .png or .webp).
REQUIRED = (*(member.name(number, codecs.get_codec(None)) for member in MEMBERS for number in member.pair_views
              if member.required(number, 1)), "meta.json")
ORTHONORMAL_TOLERANCE = 1e-5
_CAMERA_FIELDS = {"K", "R", "t"}  # _check_intrinsics and _check_motion
_TYPE_NAMES = {str: "a string", bool: "true or false", int: "an integer", float: "a number", dict: "an object",
               list: "a list of names"}


def _check_map(member, name, value, shape, image, problems, size_described=None):
    """A float map: one channel is float32 at ``image``'s ``shape`` without NaN; several
    channels are ``[H, W, C]`` at that size (``size_described``: how a mismatch names it)."""
    if len(member.channels) > 1:
        if getattr(value, "shape", None) != (*shape, len(member.channels)):
            problems.append(f"{name} does not match {size_described or f'the size of {image}'}")
        elif member.nonnegative and (value < 0).any():
            problems.append(f"{name} has negative values")
        return
    if not isinstance(value, np.ndarray) or value.dtype != np.float32:
        problems.append(f"{name} is not float32")
        return
    if value.shape != shape:
        problems.append(f"{name} has shape {value.shape}, {image} has {shape}")
    if np.isnan(value).any():
        problems.append(f"{name} contains NaN")
    if member.nonnegative and (value < 0).any():
        problems.append(f"{name} has negative values")


def _check_motion(r, t, known, problems, name=""):
    """``R``, ``t`` (``name`` prefixes them): null when the motion is unknown, else a finite
    rotation and translation."""
    if not known:
        if r is not None or t is not None:
            problems.append(f"motion_known is false but {name}R or {name}t is not null")
        return
    try:
        r = np.asarray(r, np.float64).reshape(3, 3)
        t = np.asarray(t, np.float64).reshape(3)
    except (TypeError, ValueError):
        problems.append(f"{name}R must be 3x3 and {name}t 3 numbers when motion_known")
        return
    if not (np.isfinite(r).all() and np.isfinite(t).all()):
        problems.append(f"{name}R or {name}t is not finite")
    elif np.abs(r @ r.T - np.eye(3)).max() > ORTHONORMAL_TOLERANCE or np.linalg.det(r) < 0:
        problems.append(f"{name}R is not a rotation (not orthonormal with det +1)")


def _check_intrinsics(k, problems, name="K"):
    try:
        k = np.asarray(k, np.float64).reshape(3, 3)
    except (TypeError, ValueError):
        problems.append(f"{name} is missing or not 3x3")
        return
    if not np.isfinite(k).all():
        problems.append(f"{name} is not finite")
    elif k[0, 0] <= 0 or k[1, 1] <= 0 or not np.allclose(k[2], [0, 0, 1]):
        problems.append(f"{name} must have positive focal lengths and last row 0 0 1")


def _check_field(field: MetaField, meta: dict, problems: list[str], prefix: str = "") -> None:
    """A declared ``meta.json`` field (``prefix`` names its view) against its type or shape."""
    if field.name not in meta:
        if field.required:
            problems.append(f"{prefix}{field.name} is missing")
        return
    value, name = meta[field.name], f"{prefix}{field.name}"
    if value is None and field.nullable:
        return
    if field.shape is not None:
        described = "x".join(map(str, field.shape))
        try:
            array = np.asarray(value, np.float64).reshape(field.shape)
        except (TypeError, ValueError):
            problems.append(f"{name} must be {described} numbers{' or null' if field.nullable else ''}")
            return
        if not np.isfinite(array).all():
            problems.append(f"{name} is not finite")
        return
    wrong_items = field.type is list and isinstance(value, list) and not all(isinstance(v, str) for v in value)
    if not isinstance(value, field.type) or isinstance(value, bool) != (field.type is bool) or wrong_items:
        problems.append(f"{name} must be {_TYPE_NAMES[field.type]}")


def _check_fields(fields, meta: dict, problems: list[str], prefix: str = "") -> None:
    for field in fields:
        if field.name not in _CAMERA_FIELDS:
            _check_field(field, meta, problems, prefix)


def _check_image(name, image, problems) -> bool:
    if not isinstance(image, np.ndarray) or image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        problems.append(f"{name} is not 8-bit RGB (shape {getattr(image, 'shape', None)})")
        return False
    return True


def _other_image_format(record: dict, member: str) -> bool:
    stem, extension = member.split(".")
    return extension in IMAGE_EXTENSIONS and any(f"{stem}.{other}" in record for other in IMAGE_EXTENSIONS)


def _has_image(record: dict, stem: str) -> bool:
    return any(f"{stem}.{extension}" in record for extension in IMAGE_EXTENSIONS)


def sample_problems(record: dict) -> list[str]:
    """Everything wrong with a decoded record; empty when it is a valid sample of either format."""
    meta = record.get("meta.json")
    if isinstance(meta, dict) and "views" in meta:
        return _key_problems(record) + multiview_problems(record, meta)
    missing = [member for member in REQUIRED if member not in record and not _other_image_format(record, member)]
    if missing:
        return [f"missing {', '.join(missing)}"]
    problems = _key_problems(record)
    _check_pair_members(record, problems)
    if not isinstance(meta, dict):
        return problems + ["meta.json is not an object"]
    _check_intrinsics(meta.get("K"), problems)
    _check_motion(meta.get("R"), meta.get("t"), meta.get("motion_known"), problems)
    _check_fields(PAIR_FIELDS + SAMPLE_FIELDS, meta, problems)
    return problems


def _check_pair_members(record: dict, problems: list[str]) -> None:
    """Format 1's members: image 1 is 8-bit RGB and gives the size every other member has."""
    image1 = image_member(record, "image1")
    _check_image("image1", image1, problems)
    shape = image1.shape[:2]
    for member in MEMBERS:
        for number in member.pair_views:
            name = f"{member.stem}{number}"
            if member.is_image:
                image = image_member(record, name)
                if number > 1 and image.shape != image1.shape:
                    problems.append(f"{name} has shape {image.shape}, image1 has {image1.shape}")
            elif f"{name}.exr" in record:
                _check_map(member, name, record[f"{name}.exr"], shape, "image1", problems, "the image size")


def _key_problems(record: dict) -> list[str]:
    key = record.get("__key__", "")
    return ["key has characters outside [A-Za-z0-9_-]"] if sanitize_key(key) != key else []


def multiview_problems(record: dict, meta: dict) -> list[str]:
    """A format-2 sample: the view list and key view, then every view's image (at its
    ``size``), K, pose, other members and fields, a scene's measurements
    (:func:`demon_data.scene_record.problems`), and for 2 views the format-1 fields."""
    views, keyview = meta["views"], meta.get("keyview")
    if not isinstance(views, list) or len(views) < 2 or not all(isinstance(view, dict) for view in views):
        return ["views must be a list of at least 2 objects"]
    count = len(views)
    if not isinstance(keyview, int) or not 1 <= keyview <= count or (count == 2 and keyview != 1):
        return [f"keyview {keyview!r} is not a view number 1..{count} (1 for 2 views)"]
    problems = []
    if meta.get("frames") != [view.get("frame") for view in views]:
        problems.append("frames differ from the views' frames")
    numbers = {int(match.group(2)) for name in record if (match := MEMBER_NAME.match(name))}
    if any(number > count or number < 1 for number in numbers):
        problems.append(f"members of views beyond the {count} listed: {sorted(n for n in numbers if n > count or n < 1)}")
    for member in MEMBERS:
        if not member.is_image and member.required(keyview, keyview) and f"{member.stem}{keyview}.exr" not in record:
            problems.append(f"missing {member.stem}{keyview}.exr of the key view")
    for number, view in enumerate(views, 1):
        _check_view(record, number, view, number == keyview, meta.get("motion_known"), problems)
    _check_fields(SAMPLE_FIELDS, meta, problems)
    problems += scene_record.problems(meta, {name.split(".")[0] for name in record if not name.startswith("__")})
    if count == 2:
        _check_intrinsics(meta.get("K"), problems)
        _check_motion(meta.get("R"), meta.get("t"), meta.get("motion_known"), problems)
        _check_fields(PAIR_FIELDS, meta, problems)
    return problems


def _check_view(record: dict, number: int, view: dict, is_key: bool, known, problems: list[str]) -> None:
    name = f"image{number}"
    _check_intrinsics(view.get("K"), problems, f"view {number} K")
    _check_motion(view.get("R"), view.get("t"), known, problems, f"view {number} ")
    _check_fields([field for field in VIEW_FIELDS if not (is_key and field.source_views)], view, problems,
                  f"view {number} ")
    if not _has_image(record, name):
        problems.append(f"missing {name}")
        return
    image = image_member(record, name)
    if not _check_image(name, image, problems):
        return
    shape = image.shape[:2]
    if view.get("size") != [shape[1], shape[0]]:
        problems.append(f"{name} is {shape[1]}x{shape[0]}, view {number}'s size says {view.get('size')}")
    for member in MEMBERS:
        if member.is_image:
            continue
        value = record.get(f"{member.stem}{number}.exr")
        if value is not None:
            _check_map(member, f"{member.stem}{number}", value, shape, name, problems)
