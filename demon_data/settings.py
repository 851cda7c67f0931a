"""Fields of settings dataclasses (scene and camera distributions, camera checks) with the
limits that their command-line options check at parse time (:mod:`demon_data.commands.options`),
and the check that each ``<x>_min`` setting is at most its ``<x>_max``."""

from __future__ import annotations

import dataclasses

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
