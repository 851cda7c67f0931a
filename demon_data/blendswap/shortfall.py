"""What a Blendswap scene could not make, and what to change.

A scene that yields fewer pairs than asked (in ``render-blendswap``, or none in ``annotate``'s
preview) is named with its main rejection: the reason the sampler, the information check or
the scene's checks counted most often, with its count and its share of all the scene's
rejections, and a hint per reason (:data:`HINTS`). A scene falls short in one of two ways: a
pair runs out of proposals (``pair given up``), and then the proposals' most frequent rejection
is the cause; or no pair ran out, and the rendered views failed the information check round
after round (:data:`RENDERED`): then the most frequent of those is (``hall`` at 8e6350c: 65
pairs rejected for their baseline and drawn again, 13 rendered views too flat, and 3 pairs
short for those).
Reasons are read as the runs count them (``too_close`` or ``too close``), so a reason this
table does not know gets :data:`GENERIC`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

#: What to change, per reason (the sampler's rejections, the rendered views' information check,
#: the scene's and its annotation's checks that skip its blocks).
HINTS = {
    "not free": "cameras drawn in the camera volumes stand outside the scene's clear space (inside objects, or in "
                "a space walled off from where its cameras stand): look at the camera volumes in `demon-data "
                "annotate`'s preview and move them into that space",
    "too close": "cameras stand nearer a surface than --clearance: move the camera volumes into open space, or "
                 "lower --clearance",
    "close up": "views show mostly surfaces nearer than --near: move the camera volumes away from walls and "
                "furniture, or raise --clearance",
    "flat depth": "views show one surface at one distance (their depth spans less than --min-depth-span): put the "
                  "look-at volumes where things stand in front of the walls",
    "one surface": "views show fewer than --min-surfaces orientations (a bare wall or floor): aim the look-at "
                   "volumes at furnished parts",
    "mostly backdrop": "views show mostly sky or the backdrop around the scene: move the look-at volumes onto the "
                       "scene itself, or raise --max-backdrop",
    "near target": "cameras stand nearer their target than --min-target-distance: move the look-at volumes away "
                   "from the camera volumes",
    "vertical": "the look-at volumes lie straight above or below the camera volumes: move them aside",
    "little shared": "views share too little with what the scene's cameras see: draw the camera volumes nearer "
                     "those cameras, or lower framing.min_shared in the annotation (annotate --min-shared)",
    "wide baseline": "a pair's cameras stand too far apart for their distance to the target: smaller camera "
                     "volumes, or a larger --max-baseline-ratio",
    "low visibility": "view 2 sees too little of view 1: a smaller target noise (--noise-factor) or baseline "
                      "(--max-baseline-ratio)",
    "sources too close": "the source cameras stand too near each other: larger camera volumes, or fewer --views",
    "camera excluded": "exclusion volumes cover the camera volumes: shrink them",
    "target excluded": "exclusion volumes cover the look-at volumes: shrink them",
    "clipped view": "rendered views are mostly black or white: set overrides.exposure in the annotation, or raise "
                    "--max-clipped",
    "flat view": "rendered views show no texture: move the look-at volumes onto furnished parts, or lower "
                 "--min-gradient",
    "pair given up": "every pair ran out of --max-attempts proposals: raise it, or see what rejects them with "
                     "render-blendswap --decisions FILE.jsonl",
    "scene changed": "the .blend changed since it was annotated: annotate it again (demon-data annotate --force)",
    "unreadable blend": "Blender cannot open the file: open it in Blender and save it again",
    "framing camera missing": "the annotation names a camera the scene lacks: annotate it again",
    "camera volume outside scene": "a camera volume reaches beyond the scene's bounds: fix it in the annotation "
                                   "(demon-data check-annotations names it)",
    "look at outside scene": "a look-at volume reaches beyond the scene's bounds: fix it in the annotation "
                             "(demon-data check-annotations names it)",
    "exclusion outside scene": "an exclusion volume reaches beyond the scene's bounds: fix it in the annotation",
    "camera volume in geometry": "a camera volume holds no clear space: move it (annotate's preview shows where)",
    "empty scene": "the scene has no render-visible geometry: turn its objects' render switch on",
}
#: The hint of a reason :data:`HINTS` does not know.
GENERIC = ("see which check rejects the views with render-blendswap --decisions FILE.jsonl (docs/decisions.md), and "
           "look at the volumes in `demon-data annotate`'s preview")
#: A reason that follows from the others (a pair whose proposals ran out): the main one only when alone.
CONSEQUENCE = "pair given up"
#: The reasons counted on rendered views (:mod:`.information`), after the sampler kept their pair.
RENDERED = ("clipped view", "flat view")


def reason_name(reason: str) -> str:
    """A reason as the summary names it: ``too_close`` -> ``too close``."""
    return reason.replace("_", " ")


def hint(reason: str) -> str:
    return HINTS.get(reason_name(reason), GENERIC)


@dataclass(frozen=True)
class MainRejection:
    reason: str
    count: int
    total: int  # every rejection of the scene, the consequence included

    def text(self) -> str:
        """``main rejection: too close, 380 of 400 rejections (95%): <hint>``."""
        return (f"main rejection: {self.reason}, {self.count} of {self.total} rejections "
                f"({100 * self.count / self.total:.0f}%): {hint(self.reason)}")


def main_rejection(reasons: Mapping[str, int]) -> MainRejection | None:
    """The most frequent of ``reasons`` (counts by reason; ties: the first by name) that can have
    cost pairs: of the rendered views' reasons where no pair was given up and some view was
    rejected, else of the others, the consequence only where nothing else was counted; None
    where nothing was."""
    counts = {reason_name(reason): count for reason, count in reasons.items() if count}
    if not counts:
        return None
    rendered = {reason: counts[reason] for reason in RENDERED if reason in counts}
    causes = (rendered if rendered and CONSEQUENCE not in counts
              else {reason: count for reason, count in counts.items() if reason != CONSEQUENCE} or counts)
    reason = max(sorted(causes), key=causes.get)
    return MainRejection(reason, causes[reason], sum(counts.values()))


@dataclass(frozen=True)
class SceneYield:
    """What a scene yielded: ``written`` of the ``asked`` pairs, and its main rejection."""

    scene: str
    asked: int
    written: int
    main: MainRejection | None

    @property
    def short(self) -> bool:
        return self.written < self.asked

    def line(self) -> str:
        """``scene garage: 0 of 8 pairs written; main rejection: ...``."""
        why = self.main.text() if self.main else "no rejection recorded"
        return f"scene {self.scene}: {self.written} of {self.asked} pairs written; {why}"


def scene_yields(asked: Mapping[str, int], written: Mapping[str, int],
                 reasons: Mapping[str, Mapping[str, int]]) -> list[SceneYield]:
    """Each scene of ``asked`` (pairs by scene, in its order): the pairs ``written`` (by scene) and
    its main rejection among its ``reasons`` (counts by reason, by scene)."""
    return [SceneYield(scene, count, written.get(scene, 0), main_rejection(reasons.get(scene, {})))
            for scene, count in asked.items()]


def nothing_made(where, yields: list[SceneYield]) -> str | None:
    """The one line of a run whose scenes (``yields``, at least one) wrote no pair, else None."""
    if not yields or any(scene.written for scene in yields):
        return None
    others = f" (and {len(yields) - 1} more scenes, named above)" if len(yields) > 1 else ""
    return f"{where}: nothing made: {yields[0].line()}{others}"
