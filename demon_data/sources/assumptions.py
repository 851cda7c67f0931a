"""What a reader assumes about its input where the layout does not say it: one line each,
stated the same way by every reader and printed in the filter's summary.

A reader lists the defaults it took for a sequence (``Sequence.assumptions``): the depth
unit, the pose direction, the pixel-centre convention of K, the frame times, a calibration
a layout without one stands in for. Each line says what was taken, why (the layout's
definition or a default) and which option says otherwise, so a user can check it against
the recording. The filter job counts them per sequence under ``assumed: <line>``
(:data:`COUNTER`), which the summary prints and the manifest keeps with the other counters.
"""

from __future__ import annotations

#: Counter prefix of an assumption (the count is the number of sequences that made it).
COUNTER = "assumed: "

#: The line of a recording whose layout has no frame times and no rate was given.
NO_FRAME_TIMES = ("frame times: none in the layout, so the angular-speed and shutter-skew rules are not applied "
                  "(--frame-rate gives the frames a rate)")


def assumed(what: str, value: str, why: str, option: str | None = None) -> str:
    """``"<what>: <value> (<why>; <option> says otherwise)"``."""
    return f"{what}: {value} ({why}{f'; {option} says otherwise' if option else ''})"


def depth_unit(units_per_metre: float, why: str, option: str | None = "--depth-scale") -> str:
    return assumed("depth", f"{units_per_metre:g} units per metre", why, option)


def frame_rate(rate: float, why: str, option: str | None = "--frame-rate") -> str:
    return assumed("frame times", f"frame number / {rate:g} s", why, option)


def pose_direction(direction: str, why: str, option: str | None = None) -> str:
    return assumed("poses", direction, why, option)


def pixel_centres(convention: str, why: str, option: str | None = None) -> str:
    """``convention``: ``"integer (OpenCV)"`` or ``"half-integer (this project's)"``."""
    return assumed("K's pixel centres", convention, why, option)


def counted(assumptions) -> dict[str, int]:
    """The job's counters of one sequence's assumptions."""
    return {f"{COUNTER}{line}": 1 for line in assumptions}
