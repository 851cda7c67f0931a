"""Command-line options generated from a settings dataclass: one flag per field, its help
text in the field's metadata (``field(metadata={"help": ...})``), its type from the
annotation. A setting and its option are then written once."""

from __future__ import annotations

import argparse
import dataclasses
import typing

from ..pairs.presets import count_or_off, number_or_off
from .common import bounded


def add_settings_options(group, settings_class, *, preset: bool = False, names=None, help=None) -> None:
    """Add ``--field-name`` for every field of ``settings_class`` that has help text.

    ``preset``: the options default to None, which keeps the preset's value (``None``
    types accept ``off``); otherwise they default to the field's default, shown in the help.
    ``names`` limits the options to those fields, ``help`` replaces texts by field name. The
    metadata may also hold ``metavar`` (the value's name in the help) and the limits of
    :func:`_option_type`.
    """
    hints = typing.get_type_hints(settings_class)
    for field in dataclasses.fields(settings_class):
        text = (help or {}).get(field.name, field.metadata.get("help"))
        if text is None or (names is not None and field.name not in names):
            continue
        flag = f"--{field.name.replace('_', '-')}"
        kind = hints[field.name]
        default = None if preset else field.default
        if not preset and "default" not in text:
            text += f" (default {'on' if field.default is True else 'off' if field.default is False else field.default})"
        if kind is bool:
            group.add_argument(flag, action=argparse.BooleanOptionalAction, default=default, help=text)
        else:
            group.add_argument(flag, type=_option_type(kind, field.metadata), default=default,
                               metavar=field.metadata.get("metavar"), help=text)


def _option_type(kind, limits):
    """The argparse type of an annotation, checked at parse time: a count (int) is >= 1, a
    number (float) >= 0 unless the metadata gives ``minimum``, ``above`` or ``maximum``; a
    ``None``-able count or number also accepts ``off``."""
    if kind is str:
        return str
    if kind in (int, float):
        minimum = limits.get("minimum", 1 if kind is int else None if "above" in limits else 0)
        return bounded(kind, minimum, limits.get("maximum"), above=limits.get("above"))
    members = set(typing.get_args(kind))
    if members == {float, type(None)}:
        return number_or_off
    if members == {int, type(None)}:
        return count_or_off
    if members == {str, type(None)}:
        return str
    raise TypeError(f"no command-line type for {kind}")
