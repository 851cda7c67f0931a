"""Running the criteria over one video: candidates, cheapest test first, every rejection counted.

For each reference frame the candidates go through the stages in order of cost, each on
the survivors of the one before: pose only (baseline, optical-axis angle, all candidates of
a reference at once), then depth only (valid depth, visibility, two-way depth consistency),
then the images (photo-consistency error, then the photometric pose check). A candidate is counted under the first criterion it
fails (``rejected: <criterion>``). Frames are decoded through a bounded cache, so each is
read once however many candidates use it, and depth-stage and image-stage tensors are
batched over ``batch`` candidates.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

import numpy as np
import torch

from demon_data.errors import InputError, count_skip
from demon_data.pairs import alignment, criteria
from demon_data.pairs.presets import FilterSettings
from demon_data.sources.frames import FrameCache, FrameError, Sequence

#: Rotation corrections below this are floating-point rounding, not a stored error.
ROTATION_CORRECTION_REPORTED = 1e-9
#: Counter of the largest ``max |R_stored - R|`` over frames (merged by maximum).
LARGEST_CORRECTION = "largest rotation correction"


@dataclass
class Pair:
    """A kept pair: frame indices into ``sequence.frames`` and the scores that admitted it."""

    i: int
    j: int
    scores: dict


@dataclass
class FilterResult:
    pairs: list[Pair]
    counters: collections.Counter
    cache: FrameCache
    sharpness: dict = field(default_factory=dict)
    #: The first skipped frames of each ``frames skipped: <reason>`` counter, by message.
    examples: dict = field(default_factory=dict)


class _Views:
    """Frames as tensors (image ``[3, H, W]`` uint8, depth ``[H, W]``; on the CPU they share
    memory with the decoded numpy arrays, which come along), through one bounded cache;
    records frame failures once."""

    def __init__(self, sequence: Sequence, capacity: int, device, counters, examples, strict):
        self.device, self.counters, self.examples, self.strict = device, counters, examples, strict
        self.cache = FrameCache(sequence, capacity, convert=self._convert)
        self.valid_fraction: dict[int, float] = {}

    def _convert(self, image, depth):
        image_t = torch.from_numpy(image).to(self.device).permute(2, 0, 1)
        return image, depth, image_t, torch.from_numpy(depth).to(self.device)

    def get(self, index: int):
        """``(image, depth, image_t, depth_t)`` or None for a frame that cannot be decoded."""
        try:
            return self.cache.get(index)
        except FrameError as error:
            if self.strict:
                raise InputError(str(error)) from None
            if index not in self.valid_fraction:
                count_skip(self.counters, self.examples, f"frames skipped: {error.reason}", error)
                self.valid_fraction[index] = -1.0
            return None

    def valid(self, index: int) -> float:
        """Valid-depth fraction of a frame (-1 where it cannot be decoded)."""
        if index not in self.valid_fraction:
            item = self.get(index)
            if item is not None:
                self.valid_fraction[index] = float(criteria.valid_depth_fraction(item[3][None])[0])
        return self.valid_fraction[index]


class SequenceFilter:
    """The pair filter of one :class:`Sequence` under one :class:`FilterSettings`."""

    def __init__(self, sequence: Sequence, settings: FilterSettings, seed_sequence=None,
                 strict: bool = False, device="cpu", batch: int = 8, cache_frames: int | None = None,
                 record: bool = False):
        self.sequence, self.settings, self.batch, self.device = sequence, settings, batch, device
        #: With ``record``, every candidate's fate: ``(i, j, "kept" or the failed criterion)``.
        self.decisions: list[tuple[int, int, str]] | None = [] if record else None
        self.rng = np.random.default_rng(seed_sequence)
        self.counters = collections.Counter()
        self.examples: dict[str, list[str]] = {}
        capacity = cache_frames or 2 * (settings.window or 32) + 8
        self.views = _Views(sequence, capacity, device, self.counters, self.examples, strict)
        self.K = torch.as_tensor(sequence.K, dtype=torch.float32, device=device)
        self._aligned_reference: tuple[int, alignment.Reference] | None = None
        self.usable = self._usable_frames(strict)
        poses = [(f.R, f.t) for f in sequence.frames]
        self.R = torch.as_tensor(np.array([p[0] if p[0] is not None else np.eye(3) for p in poses]))
        self.t = torch.as_tensor(np.array([p[1] if p[1] is not None else np.zeros(3) for p in poses]))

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

    # -- pose stage -------------------------------------------------------------------
    def pose_scores(self, i: int, js: list[int]) -> dict[str, torch.Tensor]:
        """Relative motion and pose-only scores of candidates ``(i, j)`` (float64, CPU)."""
        js_t = torch.as_tensor(js, dtype=torch.long)
        R12, t12 = criteria.motion(self.R[i].expand(len(js), 3, 3), self.t[i].expand(len(js), 3),
                                   self.R[js_t], self.t[js_t])
        return {"R12": R12, "t12": t12, "baseline": criteria.baseline(t12),
                "axis_angle": criteria.optical_axis_angle_deg(R12),
                "rotation": criteria.rotation_deg(R12)}

    def _pose_pass(self, scores, bin_range) -> list[tuple[str, torch.Tensor]]:
        s = self.settings
        tests = []
        lo, hi = bin_range if bin_range else (s.min_baseline, s.max_baseline)
        if lo is not None:
            tests.append(("baseline", scores["baseline"] >= lo))
        if hi is not None:
            tests.append(("baseline", scores["baseline"] < hi))
        if s.max_axis_angle is not None:
            tests.append(("axis angle", scores["axis_angle"] <= s.max_axis_angle))
        return tests

    # -- depth and image stages ---------------------------------------------------------
    def _depth_image_stage(self, i, js, pose) -> list[dict | str]:
        """Scores dict for each candidate that passes, else the name of the first failure."""
        s = self.settings
        outcome: list = [None] * len(js)
        ref = self.views.get(i)
        if ref is None:
            return ["frame data"] * len(js)
        if s.min_valid_depth is not None and self.views.valid(i) < s.min_valid_depth:
            return ["valid depth"] * len(js)
        alive = []
        for k, j in enumerate(js):
            other = self.views.get(j)
            if other is None:
                outcome[k] = "frame data"
            elif s.valid_depth_both and s.min_valid_depth is not None \
                    and self.views.valid(j) < s.min_valid_depth:
                outcome[k] = "valid depth"
            else:
                alive.append(k)
        for start in range(0, len(alive), self.batch):
            chunk = alive[start:start + self.batch]
            for k, result in zip(chunk, self._measure(i, [js[k] for k in chunk],
                                                      {n: v[chunk] for n, v in pose.items()})):
                outcome[k] = result
        return outcome

    def _measure(self, i, js, pose) -> list[dict | str]:
        s = self.settings
        ref = self.views.get(i)
        others = [self.views.get(j) for j in js]
        n = len(js)
        R12 = pose["R12"].to(self.device, torch.float32)
        t12 = pose["t12"].to(self.device, torch.float32)
        K = self.K.expand(n, 3, 3)
        depth1, K1 = criteria.subgrid(ref[3].expand(n, *ref[3].shape), K, s.check_stride)
        scores = {name: pose[name].tolist() for name in ("baseline", "axis_angle", "rotation")}
        scores["valid_depth1"] = [self.views.valid(i)] * n
        if s.valid_depth_both:
            scores["valid_depth2"] = [self.views.valid(j) for j in js]
        failed: list[str | None] = [None] * n
        tests = []
        self.counters["measured: depth"] += n
        flow = None
        if s.min_visibility is not None or s.max_photo_error is not None or s.max_pose_correction is not None:
            flow = criteria.flow(depth1, K1, R12, t12, K)
        if s.min_visibility is not None:
            vis = criteria.visibility(depth1, K1, R12, t12, tuple(ref[3].shape), K, flow)
            scores["visibility"] = vis.tolist()
            tests.append(("visibility", vis >= s.min_visibility))
        if s.depth_ratio is not None:
            depth2_full = torch.stack([o[3] for o in others])
            depth2, K2 = criteria.subgrid(depth2_full, K, s.check_stride)
            dc = criteria.depth_consistency_two_way((depth1, K1, ref[3].expand_as(depth2_full), K),
                                                    (depth2, K2, depth2_full, K), R12, t12, s.depth_ratio)
            ok = torch.ones(n, dtype=torch.bool)
            for tag in ("12", "21"):
                ok &= (dc[f"depth_finite_{tag}"] >= s.min_depth_finite).cpu()
                ok &= (dc[f"depth_consistent_{tag}"] >= s.min_depth_consistent).cpu()
            scores.update({name: v.tolist() for name, v in dc.items()})
            tests.append(("depth consistency", ok))
        self._first_failures(failed, tests)
        if s.max_photo_error is not None or s.max_pose_correction is not None:
            self._images(i, ref, others, depth1, K1, K, R12, t12, flow, failed, scores)
        return [failed[k] or {name: v[k] for name, v in scores.items()} for k in range(n)]

    def _images(self, i, ref, others, depth1, K1, K, R12, t12, flow, failed, scores):
        """Image stage: the photo-consistency error (a score always, a criterion when its
        threshold is set), then the photometric pose check on the survivors."""
        s = self.settings
        alive = [k for k in range(len(others)) if failed[k] is None]
        error = [float("nan")] * len(others)
        self.counters["measured: images"] += len(alive)
        if alive:
            image1 = criteria.subgrid(ref[2], K, s.check_stride)[0].float().div_(255.0)
            image1 = image1.expand(len(alive), *image1.shape)
            image2 = torch.stack([others[k][2] for k in alive]).float().div_(255.0)
            values = criteria.photo_consistency(image1, image2, depth1[alive], K1[alive], R12[alive],
                                                t12[alive], s.gain_correction, K[alive], flow[alive])
            for k, value in zip(alive, values.tolist()):
                error[k] = value
                if s.max_photo_error is not None and not value <= s.max_photo_error:  # NaN fails too
                    failed[k] = "photo consistency"
            if s.max_pose_correction is not None:
                self._pose_check(i, ref, others, image2, R12, t12, alive, failed, scores)
        scores["photo_error"] = error

    def _pose_check(self, i, ref, others, image2, R12, t12, alive, failed, scores):
        """Reject candidates whose pose photometric alignment corrects by more than the limit."""
        s = self.settings
        position = {k: n for n, k in enumerate(alive)}
        alive = [k for k in alive if failed[k] is None]
        correction = [float("nan")] * len(others)
        self.counters["measured: pose check"] += len(alive)
        if alive:
            rows = torch.as_tensor([position[k] for k in alive])
            depth2 = torch.stack([others[k][3] for k in alive])
            result = criteria.pose_correction(self._reference(i, ref), alignment.grey(image2[rows]),
                                              R12[alive], t12[alive], depth2)
            for k, value in zip(alive, result.tolist()):
                correction[k] = value
                if not value <= s.max_pose_correction:  # NaN (nothing to align on) fails too
                    failed[k] = "pose correction"
        scores["pose_correction"] = correction

    def _reference(self, i, ref) -> alignment.Reference:
        """View ``i`` prepared for the pose check, once for all its candidates."""
        if self._aligned_reference is None or self._aligned_reference[0] != i:
            image1 = alignment.grey(ref[2][None].float().div_(255.0))[0]
            self._aligned_reference = (i, alignment.Reference(image1, ref[3], self.K))
        return self._aligned_reference[1]

    @staticmethod
    def _first_failures(failed, tests):
        for name, ok in tests:
            for k, passed in enumerate(ok.tolist()):
                if failed[k] is None and not passed:
                    failed[k] = name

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
        failed: list[str | None] = [None] * len(js)
        self._first_failures(failed, self._pose_pass(pose, bin_range))
        for k, reason in enumerate(failed):
            if reason:
                self._decide(i, js[k], reason)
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
            results = self._depth_image_stage(i, [js[k] for k in chunk],
                                              {n: v[chunk] for n, v in pose.items()})
            for k, result in zip(chunk, results):
                if isinstance(result, str):
                    self._decide(i, js[k], result)
                else:
                    survivors.append((js[k], result))
        for j, _ in survivors[s.max_partners:]:
            self._decide(i, j, "partner limit")
        for k in alive[position:]:
            self._decide(i, js[k], "partner limit")
        chosen = sorted(survivors[: s.max_partners], key=lambda item: item[0])
        if self.decisions is not None:
            self.decisions.extend((i, j, "kept") for j, _ in chosen)
        return chosen

    def _decide(self, i: int, j: int, reason: str) -> None:
        self.counters[f"rejected: {reason}"] += 1
        if self.decisions is not None:
            self.decisions.append((i, j, reason))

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
        self.counters["frames decoded"] += self.views.cache.decodes
        return FilterResult(pairs, self.counters, self.views.cache, sharpness, self.examples)

    def _sharp_frames(self):
        values = np.full(len(self.sequence.frames), -np.inf)
        for index in self.usable:
            item = self.views.get(index)
            if item is not None:
                values[index] = criteria.laplacian_sharpness(item[0])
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
                pose = self.pose_scores(a, [c])
                scores = {n: float(pose[n][0]) for n in ("baseline", "axis_angle", "rotation")}
                if a == i:
                    scores = dict(tested[c], tested="reference-partner")
                else:
                    scores["tested"] = "partner-reference" if c == i else "untested"
                scores["baseline_bin"] = b
                pairs.append(Pair(a, c, scores))
        return pairs


def filter_sequence(sequence: Sequence, settings: FilterSettings, seed_sequence=None, **kwargs):
    """Run :class:`SequenceFilter` on one sequence; see its arguments."""
    return SequenceFilter(sequence, settings, seed_sequence, **kwargs).run()
