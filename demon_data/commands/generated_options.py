"""Command-line options generated from a settings dataclass: one flag per field, its type from
the annotation, its help text and limits in the field's metadata
(``field(metadata={"help": ..., "minimum": 1})``). A setting and its option are then written
once."""

from __future__ import annotations

import argparse
import dataclasses
import enum
import functools
import typing

from ..pairs.presets import count_or_off, number_or_off
from .common import bounded


class _Unset(enum.Enum):
    """The value of a preset's option left off the command line: the preset's value stays.
    Distinct from None, which turns a threshold off (an enum member: one object in every
    process that unpickles it)."""

    KEEP_PRESET = "the preset's"


KEEP_PRESET = _Unset.KEEP_PRESET


@functools.cache
def _field_types(settings_class) -> dict:
    """The fields' types, their string annotations evaluated once a process (every command's
    parser is built on each call of ``cli.main``)."""
    return typing.get_type_hints(settings_class)


def add_settings_options(group, settings_class, *, preset: bool = False, names=None, help=None, defaults=None,
                         reasons=None) -> None:
    """Add ``--field-name`` for the fields of ``settings_class``.

    ``preset``: only fields with help text become options; they default to :data:`KEEP_PRESET`
    (``X | None`` fields also accept ``off``, parsed to None: off), and :func:`given_settings`
    reads the ones given. Otherwise every field is an
    option defaulting to the field's default (or to that of ``defaults``, an instance), shown
    in the help with its reason from ``reasons`` (by field name). ``names`` limits the options
    to those fields, ``help`` replaces texts by field name. The metadata may also give
    ``option`` (the flag's name where it is not the field's), ``metavar`` (the value's name in
    the help), ``choices``, and ``minimum``, ``maximum`` or ``above``: limits checked at parse
    time (numbers must be finite in any case).
    """
    hints = _field_types(settings_class)
    for field in dataclasses.fields(settings_class):
        text = (help or {}).get(field.name, field.metadata.get("help"))
        if (preset and text is None) or (names is not None and field.name not in names):
            continue
        flag = f"--{field.metadata.get('option', field.name).replace('_', '-')}"
        kind = hints[field.name]
        default = KEEP_PRESET if preset else getattr(defaults, field.name) if defaults is not None else field.default
        if not preset:
            shown = {True: "on", False: "off"}.get(default, default) if isinstance(default, bool) else default
            shown = f"{shown}: {reasons[field.name]}" if field.name in (reasons or {}) else shown
            text = f"default {shown}" if text is None else text if "default" in text else f"{text} (default {shown})"
        if kind is bool:
            group.add_argument(flag, action=argparse.BooleanOptionalAction, default=default, help=text, dest=field.name)
        else:
            kind = _option_type(kind, field.metadata)
            choices = field.metadata.get("choices")
            metavar = None if choices else field.metadata.get("metavar", _METAVARS.get(kind, kind.__name__.upper()))
            group.add_argument(flag, type=kind, default=default, help=text, choices=choices, metavar=metavar,
                               dest=field.name)


def add_render_options(group, preset) -> None:
    """The flags of a renderer's :class:`render.render_settings.RenderPreset`, defaulting to its settings."""
    add_settings_options(group, type(preset.defaults), names=preset.options, help=preset.help, defaults=preset.defaults,
                         reasons=preset.reasons)


def render_settings_from_args(args, preset):
    """The renderer's settings: its preset with the values of its flags in the parsed ``args``."""
    return preset.settings(**{name: getattr(args, name) for name in preset.options})


def settings_from_args(args, settings_class) -> dict:
    """The values of ``settings_class``'s options in the parsed ``args`` (for its constructor)."""
    return {field.name: getattr(args, field.name) for field in dataclasses.fields(settings_class)
            if hasattr(args, field.name)}


def given_settings(args, settings_class) -> dict:
    """The preset options (``add_settings_options(..., preset=True)``) given in the parsed
    ``args``, by field name: the changes to make to the preset; one left out is absent."""
    return {field.name: getattr(args, field.name) for field in dataclasses.fields(settings_class)
            if "help" in field.metadata and getattr(args, field.name, KEEP_PRESET) is not KEEP_PRESET}


#: The value's name in --help for the thresholds that can be turned off.
_METAVARS = {number_or_off: "X|off", count_or_off: "N|off"}


def _option_type(kind, limits):
    """The argparse type of an annotation: a finite int or float within the metadata's limits;
    ``float | None`` and ``int | None`` (criteria that can be turned off) accept ``off``."""
    if kind in (int, float):
        return bounded(kind, limits.get("minimum"), limits.get("maximum"), above=limits.get("above"))
    if kind is str:
        return str
    members = set(typing.get_args(kind))
    if members == {float, type(None)}:
        return number_or_off
    if members == {int, type(None)}:
        return count_or_off
    if members == {str, type(None)}:
        return str
    raise TypeError(f"no command-line type for {kind}")
