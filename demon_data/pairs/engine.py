"""Running the declared criteria over one video: candidates, cheapest stage first, every
rejection counted.

For each reference frame the candidates go through the stages of
:data:`demon_data.pairs.declaration.STAGES` in order, each on the survivors of the one before:
pose only (baseline, optical-axis angle, all candidates of a reference at once), each view's
frame (valid depth), then depth (visibility, two-way depth consistency), then the images
(photo-consistency error, then the photometric pose check), running the criteria that
:mod:`demon_data.pairs.registry` lists for each stage. A candidate is counted under the first
criterion it fails (``rejected: <criterion>``); with ``record``, every candidate's decision is
kept with what was measured of it up to then (:class:`Decision`). Frames are decoded through a bounded cache
(:class:`demon_data.pairs.decoded_frames.Frames`), so each is read once however many candidates use
it, and the batched stages measure ``batch`` candidates at a time.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

import numpy as np
import torch

from demon_data.decision_lines import kept, rejected
from demon_data.errors import InputError, count_skip
from demon_data.pairs import alignment, criteria, judging
from demon_data.pairs.candidates import Candidates
from demon_data.pairs.declaration import STAGES
from demon_data.pairs.decoded_frames import Frames
from demon_data.pairs.presets import FilterSettings
from demon_data.sources.frames import Sequence

#: Rotation corrections below this are floating-point rounding, not a stored error.
ROTATION_CORRECTION_REPORTED = 1e-9
#: Counter of the largest ``max |R_stored - R|`` over frames (merged by maximum).
LARGEST_CORRECTION = "largest rotation correction"
#: The name under which a candidate whose frame cannot be decoded is rejected.
FRAME_DATA = "frame data"
#: Edges of the rotation bins (degrees) in which candidates and kept pairs are counted
#: (``rotation 10-20 deg: candidates``, ``rotation 10-20 deg: kept``; the summary's table).
ROTATION_BINS = (0, 10, 20, 30, 45, 60, 90, 180)


def rotation_bin(degrees: float) -> str:
    """The counter label of the rotation bin holding ``degrees``."""
    edges = ROTATION_BINS
    k = min(max(int(np.searchsorted(edges, degrees, side="right")) - 1, 0), len(edges) - 2)
    return f"rotation {edges[k]}-{edges[k + 1]} deg"


@dataclass
class Pair:
    """A kept pair: frame indices into ``sequence.frames`` and the scores that admitted it."""

    i: int
    j: int
    scores: dict


@dataclass
class Decision:
    """The fate of candidate ``(i, j)``: ``reason`` is ``"kept"`` or the criterion it failed
    (as its ``rejected: <reason>`` counter names it), ``scores`` what was measured of it up to
    then, ``bin_range`` the baseline bin it was tested in (the released script's groups).
    Unpacks as ``(i, j, reason)``."""

    i: int
    j: int
    reason: str
    scores: dict
    bin_range: tuple | None = None

    def __iter__(self):
        return iter((self.i, self.j, self.reason))


@dataclass
class FilterResult:
    """The kept pairs, the counters, and the sequence's decoded ``frames`` (the kept pairs'
    pixels, without decoding them again)."""

    pairs: list[Pair]
    counters: collections.Counter
    frames: Frames
    sharpness: dict = field(default_factory=dict)
    #: The first skipped frames of each ``frames skipped: <reason>`` counter, by message.
    examples: dict = field(default_factory=dict)
    #: With ``record``: every candidate's :class:`Decision`, in the order decided.
    decisions: list[Decision] | None = None


def _values(values) -> list:
    """One plain value per candidate from a criterion's tensor or list."""
    return values.tolist() if isinstance(values, torch.Tensor) else list(values)


class SequenceFilter:
    """The pair filter of one :class:`Sequence` under one settings object (a
    :class:`~demon_data.pairs.presets.FilterSettings`, or a class derived from it for more
    criteria, whose ``CRITERIA`` it runs)."""

    def __init__(self, sequence: Sequence, settings: FilterSettings, seed_sequence=None,
                 strict: bool = False, device="cpu", batch: int = 8, cache_frames: int | None = None,
                 record: bool = False):
        self.sequence, self.settings, self.batch, self.device = sequence, settings, batch, device
        #: With ``record``, every candidate's :class:`Decision`.
        self.decisions: list[Decision] | None = [] if record else None
        self.rng = np.random.default_rng(seed_sequence)
        self.counters = collections.Counter()
        self.examples: dict[str, list[str]] = {}
        capacity = cache_frames or 2 * (settings.window or 32) + 8
        self.frames = Frames(sequence, capacity, device, self.counters, self.examples, strict)
        self.K = torch.as_tensor(sequence.K, dtype=torch.float32, device=device)
        self._aligned_reference: tuple[int, alignment.Reference] | None = None
        #: ``(stage, its criteria that run)`` of every stage, in order.
        self.stages = [(stage, [c for c in settings.CRITERIA if c.stage == stage and c.runs(settings)])
                       for stage in STAGES]
        #: The batched stages that run: ``always``, or one of their criteria or of a later stage's is on.
        self.batched = [(stage, listed) for position, (stage, listed) in enumerate(self.stages)
                        if stage.kind == "batch" and (stage.always or any(
                            c.on(settings) for _, later in self.stages[position:] for c in later))]
        self.usable = self._usable_frames(strict)
        poses = [(f.R, f.t) for f in sequence.frames]
        self.R = torch.as_tensor(np.array([p[0] if p[0] is not None else np.eye(3) for p in poses]))
        self.t = torch.as_tensor(np.array([p[1] if p[1] is not None else np.zeros(3) for p in poses]))
        self.omega = torch.as_tensor(self._angular_velocities())

    def _angular_velocities(self) -> np.ndarray:
        """Each frame's angular velocity from its neighbours' poses (NaN where one is unknown)."""
        frames = self.sequence.frames
        R = np.array([f.R if f.R is not None else np.full((3, 3), np.nan) for f in frames])
        return judging.angular_velocity_deg(R, np.array([f.timestamp for f in frames], np.float64))

    def _usable_frames(self, strict) -> list[int]:
        usable = []
        for index, frame in enumerate(self.sequence.frames):
            self.counters["frames"] += 1
            if frame.rotation_correction > ROTATION_CORRECTION_REPORTED:
                self.counters["frames with rotation projected onto SO(3)"] += 1
                self.counters[LARGEST_CORRECTION] = max(self.counters[LARGEST_CORRECTION],
                                                        frame.rotation_correction)
            if frame.problem is None:
                usable.append(index)
                continue
            if strict:
                raise InputError(frame.problem[1])
            count_skip(self.counters, self.examples, f"frames skipped: {frame.problem[0]}", frame.problem[1])
        return usable

    def _criteria(self, kind: str):
        """``(stage, its running criteria)`` of the stages of ``kind``, in order."""
        return [(stage, listed) for stage, listed in self.stages if stage.kind == kind]

    # -- pose stage -------------------------------------------------------------------
    def pose_scores(self, i: int, js: list[int]) -> dict[str, torch.Tensor]:
        """Relative motion and pose-only measures of candidates ``(i, j)`` (float64, CPU)."""
        js_t = torch.as_tensor(js, dtype=torch.long)
        R12, t12 = criteria.motion(self.R[i].expand(len(js), 3, 3), self.t[i].expand(len(js), 3),
                                   self.R[js_t], self.t[js_t])
        return {"R12": R12, "t12": t12, "baseline": criteria.baseline(t12),
                "axis_angle": criteria.optical_axis_angle_deg(R12),
                "rotation": criteria.rotation_deg(R12),
                "omega1": self.omega[i].expand(len(js), 3), "omega2": self.omega[js_t]}

    def _pose_stage(self, i, js, pose, bin_range=None) -> tuple[list[dict], list[str | None]]:
        """Scores and first failure of each candidate in the pose stage (``pose``: :meth:`pose_scores`)."""
        candidates = Candidates(self.settings, i, js, pose, bin_range)
        scores, failed = [{} for _ in js], [None] * len(js)
        for _, listed in self._criteria("pose"):
            self._apply(listed, candidates, list(range(len(js))), scores, failed)
        return scores, failed

    def _apply(self, listed, candidates, rows, scores, failed) -> None:
        """Run ``listed`` criteria on ``candidates`` (the batch rows ``rows``): store their
        scores, and mark each row's first failure."""
        for criterion in listed:
            values, passed = criterion.function(candidates, self.settings)
            for name, column in values.items():
                for row, value in zip(rows, _values(column)):
                    scores[row][name] = value
            if passed is None:
                continue
            for row, ok in zip(rows, _values(passed)):
                if failed[row] is None and not ok:
                    failed[row] = criterion.name

    # -- view and batched stages ----------------------------------------------------------
    def _view_stage(self, i, js, scores) -> tuple[list, list[tuple[dict, str | None]]]:
        """The decoded views (reference, then each candidate's) and, per candidate, its scores
        so far (``scores``) with the view stage's, and the name of its first failure (None
        where it passed)."""
        views = self._criteria("view")
        reference = self.frames.get(i)
        if reference is None:
            return [None] * (len(js) + 1), [(dict(known), FRAME_DATA) for known in scores]
        measured = {}
        for _, listed in views:
            for criterion in listed:
                values, ok = criterion.function(self.frames, i, "reference", self.settings)
                measured.update(values)
                if not ok:
                    return [None] * (len(js) + 1), [({**known, **measured}, criterion.name) for known in scores]
        decoded, outcome = [reference], []
        for j, known in zip(js, scores):
            other = self.frames.get(j)
            decoded.append(other)
            joined = {**known, **measured}
            outcome.append((joined, FRAME_DATA) if other is None else self._view_checks(views, j, joined))
        return decoded, outcome

    def _view_checks(self, views, j, scores) -> tuple[dict, str | None]:
        for _, listed in views:
            for criterion in listed:
                values, ok = criterion.function(self.frames, j, "candidate", self.settings)
                scores.update(values)
                if not ok:
                    return scores, criterion.name
        return scores, None

    def _depth_image_stage(self, i, js, pose, scores) -> list[tuple[dict, str | None]]:
        """The view and batched stages on candidates ``js`` that passed the pose stage (their
        ``pose`` measures and ``scores``): each one's scores and the name of its first failure
        (None where it passed every criterion)."""
        decoded, outcome = self._view_stage(i, js, scores)
        alive = [k for k, (_, reason) in enumerate(outcome) if reason is None]
        for start in range(0, len(alive), self.batch):
            chunk = alive[start:start + self.batch]
            candidates = Candidates(self.settings, i, [js[k] for k in chunk], {n: v[chunk] for n, v in pose.items()},
                                    reference=decoded[0], others=[decoded[k + 1] for k in chunk], K=self.K,
                                    aligned=self._reference)
            for k, result in zip(chunk, self._batched(candidates, [outcome[k][0] for k in chunk])):
                outcome[k] = result
        return outcome

    def _batched(self, candidates: Candidates, scores: list[dict]) -> list[tuple[dict, str | None]]:
        """The batched stages on one batch of candidates, each stage on the survivors of the last."""
        failed: list[str | None] = [None] * len(candidates)
        for stage, listed in self.batched:
            rows = [k for k in range(len(candidates)) if failed[k] is None]
            self.counters[stage.counter] += len(rows)
            if rows:
                entering = candidates if len(rows) == len(candidates) else candidates.subset(rows)
                self._apply(listed, entering, rows, scores, failed)
        return list(zip(scores, failed))

    def _reference(self, i, frame) -> alignment.Reference:
        """View ``i`` (decoded: ``frame``) prepared for the pose check, once for all its candidates."""
        if self._aligned_reference is None or self._aligned_reference[0] != i:
            image1 = alignment.grey(frame.image_t[None].float().div_(255.0))[0]
            self._aligned_reference = (i, alignment.Reference(image1, frame.depth_t, self.K))
        return self._aligned_reference[1]

    # -- the whole sequence -----------------------------------------------------------------
    def candidates(self, i: int, pool: list[int]) -> list[int]:
        s = self.settings
        return [j for j in pool if j - i >= s.min_offset and (s.window is None or j - i <= s.window)]

    def partners(self, i: int, js: list[int], bin_range=None) -> list[tuple[int, dict]]:
        """Test candidates ``js`` of reference ``i``; returns the chosen ``(j, scores)``."""
        s = self.settings
        if not js:
            return []
        self.counters["candidates"] += len(js)
        pose = self.pose_scores(i, js)
        bins = [rotation_bin(value) for value in pose["rotation"].tolist()]
        for label in bins:
            self.counters[f"{label}: candidates"] += 1
        scores, failed = self._pose_stage(i, js, pose, bin_range)
        for k, reason in enumerate(failed):
            if reason:
                self._decide(i, js[k], reason, scores[k], bin_range)
        alive = [k for k in range(len(js)) if failed[k] is None]
        if s.partner_choice == "random":
            # The first k survivors in a uniformly random order are a uniformly random k-subset
            # of all survivors, so the rest need not be measured.
            alive = [alive[k] for k in self.rng.permutation(len(alive))]
        survivors: list[tuple[int, dict]] = []
        position = 0
        while position < len(alive) and len(survivors) < s.max_partners:
            chunk = alive[position:position + min(self.batch, s.max_partners - len(survivors) + 1)]
            position += len(chunk)
            results = self._depth_image_stage(i, [js[k] for k in chunk], {n: v[chunk] for n, v in pose.items()},
                                              [scores[k] for k in chunk])
            for k, (measured, reason) in zip(chunk, results):
                if reason is not None:
                    self._decide(i, js[k], reason, measured, bin_range)
                else:
                    survivors.append((js[k], measured))
        for j, measured in survivors[s.max_partners:]:
            self._decide(i, j, "partner limit", measured, bin_range)
        for k in alive[position:]:
            self._decide(i, js[k], "partner limit", scores[k], bin_range)
        chosen = sorted(survivors[: s.max_partners], key=lambda item: item[0])
        for j, measured in chosen:
            self.counters[f"{bins[js.index(j)]}: kept"] += 1
            self._record(i, j, "kept", measured, bin_range)
        return chosen

    def _decide(self, i: int, j: int, reason: str, scores: dict, bin_range=None) -> None:
        """Count candidate ``(i, j)`` as rejected by ``reason`` (and record it, with its ``scores``)."""
        self.counters[f"rejected: {reason}"] += 1
        self._record(i, j, reason, scores, bin_range)

    def reject(self, i: int, j: int, reason: str, scores: dict) -> None:
        """Count (and record) a candidate that a caller's own criterion rejected before the filter's."""
        self.counters["candidates"] += 1
        self._decide(i, j, reason, scores)

    def _record(self, i, j, reason, scores, bin_range=None) -> None:
        """Where recording, keep the :class:`Decision` on ``(i, j)`` with its ``scores`` as they
        are now (a kept pair's gain more later)."""
        if self.decisions is not None:
            self.decisions.append(Decision(i, j, reason, dict(scores), bin_range))

    def run(self) -> FilterResult:
        s = self.settings
        sharpness = {}
        pool = self.usable
        if s.sharpness_window:
            pool, sharpness = self._sharp_frames()
        pairs = []
        if s.groups:
            pairs = self._grouped(pool)
        else:
            for i in pool[:: s.stride]:
                for j, scores in self.partners(i, self.candidates(i, [j for j in pool if j > i])):
                    pairs.append(Pair(i, j, scores))
        for pair in pairs:
            if sharpness:
                pair.scores["sharpness1"], pair.scores["sharpness2"] = sharpness[pair.i], sharpness[pair.j]
        self.counters["pairs kept"] += len(pairs)
        self.counters["frames decoded"] += self.frames.decodes
        return FilterResult(pairs, self.counters, self.frames, sharpness, self.examples, self.decisions)

    def _sharp_frames(self):
        values = np.full(len(self.sequence.frames), -np.inf)
        for index in self.usable:
            frame = self.frames.get(index)
            if frame is not None:
                values[index] = criteria.laplacian_sharpness(frame.image)
        sharp = criteria.sharp_frames(values, self.settings.sharpness_window).tolist()
        self.counters["frames not sharp"] += len(self.usable) - len(sharp)
        return sharp, {index: float(values[index]) for index in sharp}

    def _grouped(self, pool) -> list[Pair]:
        """The released script's groups, one pass per baseline bin (frames reused per bin)."""
        s = self.settings
        bins = s.baseline_bins or ((s.min_baseline or 0.0, s.max_baseline or float("inf")),)
        used = [set() for _ in bins]
        pairs = []
        for i in pool[:: s.stride]:
            later = self.candidates(i, [j for j in pool if j > i])
            for b, bin_range in enumerate(bins):
                if i in used[b]:
                    continue
                partners = self.partners(i, later, bin_range)
                used[b].update(j for j, _ in partners)
                pairs.extend(self._group_pairs(i, partners, b))
        return pairs

    def _group_pairs(self, i, partners, b) -> list[Pair]:
        if not partners:
            return []
        tested = {j: scores for j, scores in partners}
        views = [i] + [j for j, _ in partners]
        pairs = []
        for a in views:
            for c in views:
                if a == c:
                    continue
                scores = self._pose_stage(a, [c], self.pose_scores(a, [c]))[0][0]
                if a == i:
                    scores = dict(tested[c], tested="reference-partner")
                else:
                    scores["tested"] = "partner-reference" if c == i else "untested"
                scores["baseline_bin"] = b
                pairs.append(Pair(a, c, scores))
        return pairs


def decision_lines(sequence: Sequence, decisions: list[Decision], pairs: list[Pair] = (),
                   sharpness: dict | None = None) -> list[dict]:
    """The decision record's lines of one filtered sequence (:mod:`demon_data.decision_lines`):
    a line per candidate in the order decided (``decisions``), with its frames and what was
    measured of it (the frames' ``sharpness`` where the run measured it), then, in the
    released script's groups, a kept line per pair a group made (of ``pairs``) that was not
    tested as a candidate (``tested``)."""

    def fields(i, j, scores, **extra):
        measured = dict(scores)
        if sharpness:
            measured.update(sharpness1=sharpness.get(i), sharpness2=sharpness.get(j))
        frames = sequence.frames
        return dict(source=sequence.source, sequence=sequence.name, frames=[frames[i].name, frames[j].name],
                    index=[i, j], measurements=measured, **extra)

    lines = []
    for decision in decisions:
        extra = {} if decision.bin_range is None else {"baseline_range": list(decision.bin_range)}
        line = fields(decision.i, decision.j, decision.scores, **extra)
        lines.append(kept(**line) if decision.reason == "kept" else rejected(decision.reason, **line))
    for pair in pairs:
        tested = pair.scores.get("tested", "reference-partner")
        if tested != "reference-partner":
            measured = {k: v for k, v in pair.scores.items() if k not in ("tested", "baseline_bin")}
            lines.append(kept(**fields(pair.i, pair.j, measured, tested=tested)))
    return lines


def filter_sequence(sequence: Sequence, settings: FilterSettings, seed_sequence=None, **kwargs):
    """Run :class:`SequenceFilter` on one sequence; see its arguments."""
    return SequenceFilter(sequence, settings, seed_sequence, **kwargs).run()
