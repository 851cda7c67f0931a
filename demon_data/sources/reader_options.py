"""A reader option: a field of a video reader's options dataclass, which is both the reader's
keyword defaults and its command's reader options (:mod:`demon_data.commands.generated_options`)."""

from __future__ import annotations

from dataclasses import field


def reader_option(default, text: str, metavar: str | None = None, **limits):
    """A reader option: its default and --help text, the value's name there, and its limits;
    a number is a time gap, scale or count, so >= 0 unless ``limits`` say otherwise."""
    if isinstance(default, (int, float)) and not isinstance(default, bool) and not limits:
        limits = {"minimum": 0}
    return field(default=default, metadata={"help": text, **({"metavar": metavar} if metavar else {}), **limits})
