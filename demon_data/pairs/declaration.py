"""How a pair criterion is declared: once, with the stage it runs in, the settings it reads, its
function and the rejection it counts.

:mod:`demon_data.pairs.registry` lists the filters' criteria. The settings class
(:class:`demon_data.pairs.presets.FilterSettings`) has a field per declared setting, checked
against that list by ``tests/test_filters_settings.py``; from the declarations come the
fields' defaults, the presets and the command-line options; the engine
(:mod:`demon_data.pairs.engine`) runs the criteria stage by stage, counts each rejection as
``rejected: <name>`` (the rows of the rejection table) and stores the scores each function
returns with the pair.

A criterion's function, by the kind of its stage:

- ``pose`` and ``batch`` stages: ``function(candidates, settings) -> (scores, passed)``, with
  :class:`demon_data.pairs.candidates.Candidates` (a reference view and a batch of its
  candidates, and what criteria share: relative motion, depth, flow, images); ``scores``
  maps a score name to one value per candidate (a list or a tensor), ``passed`` is a boolean
  per candidate, or None where the criterion has nothing to test (it is off: a criterion
  measured ``always`` is called then too).
- the ``view`` stage: ``function(frames, index, role, settings) -> (scores, passed)`` on one
  view, ``role`` being ``"reference"`` or ``"candidate"``; ``frames`` is the engine's
  :class:`demon_data.pairs.decoded_frames.Frames`, ``scores`` maps names to one value, ``passed``
  is a bool (True where the criterion is off).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping


@dataclass(frozen=True)
class Setting:
    """A field of the filter settings.

    ``default`` is its value in the ``paper`` preset, ``presets`` its value in others (preset
    name -> value); ``help`` makes it a command-line option of the filters (None: a preset's
    choice only), ``limits`` are checked when the option is parsed (``minimum``, ``maximum``,
    ``above``: :mod:`demon_data.commands.generated_options`). A setting typed ``X | None`` is a
    threshold that ``off`` (None) disables.
    """

    name: str
    kind: Any
    default: Any
    help: str | None = None
    presets: Mapping[str, Any] = field(default_factory=dict)
    limits: Mapping[str, Any] = field(default_factory=dict)

    def dataclass_field(self):
        metadata = {} if self.help is None else {"help": self.help, **self.limits}
        return field(default=self.default, metadata=metadata)


@dataclass(frozen=True)
class Stage:
    """A step of the engine; the stages run in the order of :data:`STAGES`, each on the
    candidates that passed the ones before.

    ``kind``: ``pose`` (poses only, every candidate of a reference at once), ``view`` (each
    view's decoded frame alone) or ``batch`` (batches of candidates with their frames).
    A ``batch`` stage counts its candidates under ``counter`` (the rejection table's
    ``label`` row) and runs where one of its criteria, or of a later stage, is on, or
    ``always``.
    """

    name: str
    kind: str
    counter: str | None = None
    label: str | None = None
    always: bool = False


POSE = Stage("pose", "pose")
VIEWS = Stage("views", "view")
DEPTH = Stage("depth", "batch", counter="measured: depth", label="through the depth stage", always=True)
IMAGES = Stage("images", "batch", counter="measured: images", label="through the image stage")
POSE_CHECK = Stage("pose check", "batch", counter="measured: pose check", label="through the pose check")
#: The stages in the order they run: cheapest first.
STAGES = (POSE, VIEWS, DEPTH, IMAGES, POSE_CHECK)


@dataclass(frozen=True)
class Criterion:
    """A pair criterion: a candidate failing it is counted as ``rejected: <name>``.

    ``settings``: the fields it reads; the first ``thresholds`` of them are its thresholds and
    the criterion is on where one of them is not None (a criterion without thresholds only
    reports its scores). ``always``: its scores are measured and stored whenever its stage
    runs, also where it is off. ``checks_depth2``: it reads view 2's depth, which is then
    stored with the pair.
    """

    name: str
    stage: Stage
    function: Callable
    settings: tuple[Setting, ...] = ()
    thresholds: int = 1
    always: bool = False
    checks_depth2: bool = False

    def on(self, settings) -> bool:
        return any(getattr(settings, s.name) is not None for s in self.settings[: self.thresholds])

    def runs(self, settings) -> bool:
        """Whether the engine calls the function: the criterion is on or always measured."""
        return self.always or self.on(settings)
