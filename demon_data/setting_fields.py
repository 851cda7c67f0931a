"""Fields of settings dataclasses (scene and camera distributions, camera checks) with the
limits that their command-line options check at parse time (:mod:`demon_data.commands.generated_options`),
the check that each ``<x>_min`` setting is at most its ``<x>_max``, and the image size option
that the writers and the network share (:func:`parse_size`)."""

from __future__ import annotations

import argparse
import dataclasses
import re

#: A share of something, such as the fraction of floating objects.
FRACTION = {"minimum": 0, "maximum": 1}
#: A spread, length or strength that may be zero.
NON_NEGATIVE = {"minimum": 0}
#: A scale, such as a distance or the mean of a gamma distribution.
POSITIVE = {"above": 0}


def limited(default, limits: dict):
    """A setting with ``limits`` (``minimum``, ``maximum``, ``above``) on its option."""
    return dataclasses.field(default=default, metadata=dict(limits))


def check_min_max(settings) -> None:
    """Raise ValueError where a ``<x>_min`` field of ``settings`` is above its ``<x>_max``
    (a sampler would fail on the empty range, or draw from the reversed one)."""
    for field in dataclasses.fields(settings):
        if not field.name.endswith("_min"):
            continue
        upper = field.name[:-len("_min")] + "_max"
        low, high = getattr(settings, field.name), getattr(settings, upper, None)
        if high is not None and low > high:
            raise ValueError(f"{field.name} {low} is above {upper} {high}")


def parse_size(text: str, *, native: bool = False, four_by_three: bool = True, multiple: int = 1):
    """``WxH`` as ``(W, H)``; ``native`` (None) where ``native`` allows it.

    ``four_by_three``: the writers' sizes are 4:3, where DeMoN's intrinsics have ``fx = fy``;
    ``multiple``: both sides a multiple of it (the network's encoders halve the size five
    times: 32). A bad size raises ``argparse.ArgumentTypeError``, so the function is an
    argparse type as it stands.
    """
    if native and text == "native":
        return None
    match = re.fullmatch(r"(\d+)x(\d+)", text.lower())
    if not match:
        wanted = "WxH or 'native'" if native else "WxH"
        raise argparse.ArgumentTypeError(f"size must be {wanted}, e.g. 256x192, not {text!r}")
    width, height = int(match[1]), int(match[2])
    if width < 4 or height < 3:
        raise argparse.ArgumentTypeError(f"size {text} is too small (at least 4x3)")
    if four_by_three and width * 3 != height * 4:
        raise argparse.ArgumentTypeError(f"size {text} is not 4:3 (DeMoN's intrinsics have fx = fy only at 4:3)")
    if width % multiple or height % multiple:
        raise argparse.ArgumentTypeError(f"size {text}: width and height must be multiples of {multiple}")
    return width, height
