"""N-view samples from the pair filter: a key frame and N - 1 partners.

Every partner is a pair the filter kept with the key frame as its reference, so each passed
every criterion (baseline, visibility, the photometric pose check, ...) against the key
frame. Two ways of choosing them:

- videos (:func:`view_groups`): of a key frame's kept partners, the N - 1 that spread the
  baseline: sorted by baseline, the ones at evenly spaced ranks from the shortest to the
  longest, rather than the N - 1 nearest frames. The released code's groups also hold
  partner-partner and partner-reference pairs; only the pairs tested with the key frame as
  view 1 are partners.
- reconstructions (:func:`preferred_groups`): the candidates in an order of preference (the
  MVS view-selection score, :mod:`demon_data.pairs.view_selection`), the first N - 1 that
  pass every criterion.

Key frames with fewer partners give no sample.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np

from demon_data.pairs.engine import Pair, SequenceFilter
from demon_data.sample import is_pair_count

#: The counters of kept pairs that no sample uses, by reason.
LEFT_OUT = "partners left out: "
TOO_FEW = LEFT_OUT + "key frame has too few"
NOT_SPREAD = LEFT_OUT + "baseline spread"
UNTESTED = LEFT_OUT + "not tested from the key frame"
#: The counter of the source views in the written samples.
SOURCE_VIEWS = "source views written"


@dataclass
class ViewGroup:
    """A key frame ``i`` and its chosen partners (kept pairs ``(i, j)``), in view order."""

    i: int
    partners: list[Pair]

    @property
    def frames(self) -> list[int]:
        """The frame indices of the key frame and its partners (the test-set choice keeps them apart)."""
        return [self.i] + [pair.j for pair in self.partners]

    @property
    def scores(self) -> dict:
        """The worst photo-consistency error of the partners (the test-set choice starts from the lowest)."""
        errors = [pair.scores.get("photo_error", np.nan) for pair in self.partners]
        return {"photo_error": float(np.nanmax(errors)) if np.isfinite(errors).any() else np.nan}


def sample_groups(pairs: list[Pair], views: int, counters: collections.Counter) -> list[ViewGroup]:
    """The samples of ``views`` = N views a sequence's kept pairs give: each kept pair for a
    pair, the groups of :func:`view_groups` for N > 2."""
    if is_pair_count(views):
        return [ViewGroup(pair.i, [pair]) for pair in pairs]
    return view_groups(pairs, views, counters)


def count_source_views(counters: collections.Counter, views: int, samples: int) -> None:
    """Count the source views of ``samples`` written samples of N > 2 views under
    :data:`SOURCE_VIEWS` (pairs keep the counters they always had)."""
    if not is_pair_count(views):
        counters[SOURCE_VIEWS] += (views - 1) * samples


def spread_by_baseline(pairs: list[Pair], count: int) -> list[Pair]:
    """``count`` of ``pairs`` (at least as many) at evenly spaced baseline ranks, in frame order."""
    ranked = sorted(pairs, key=lambda pair: (pair.scores["baseline"], pair.j))
    picks = np.round(np.linspace(0, len(ranked) - 1, count)).astype(int)
    return sorted((ranked[k] for k in picks), key=lambda pair: pair.j)


def tested_with_key(pair: Pair) -> bool:
    """Whether the filter measured ``pair`` with its view 1 as the reference."""
    return pair.scores.get("tested", "reference-partner") == "reference-partner"


def view_groups(pairs: list[Pair], views: int, counters: collections.Counter | None = None) -> list[ViewGroup]:
    """The N-view groups (``views`` = N) of a sequence's kept pairs, by key frame; the kept
    pairs no group uses are counted in ``counters`` under :data:`UNTESTED`, :data:`TOO_FEW`
    and :data:`NOT_SPREAD`."""
    by_key = collections.defaultdict(list)
    counters = collections.Counter() if counters is None else counters
    for pair in pairs:
        if tested_with_key(pair):
            by_key[pair.i].append(pair)
        else:
            counters[UNTESTED] += 1
    groups = []
    for i, partners in sorted(by_key.items()):
        if len(partners) < views - 1:
            counters[TOO_FEW] += len(partners)
            continue
        groups.append(ViewGroup(i, spread_by_baseline(partners, views - 1)))
        counters[NOT_SPREAD] += len(partners) - (views - 1)
    return groups


def preferred_groups(pair_filter: SequenceFilter, preferences: dict[int, list[int]], views: int,
                     counters: collections.Counter) -> list[ViewGroup]:
    """For each key frame ``i`` of ``preferences`` (its candidates, most preferred first), the
    first N - 1 (``views`` = N) that pass every criterion of ``pair_filter``, in that order;
    the filter must keep its partners in the order given (``partner_choice`` ``first``) and
    N - 1 of them (``max_partners``). Counts ``pairs kept`` and :data:`TOO_FEW` in ``counters``."""
    settings = pair_filter.settings
    if settings.partner_choice != "first" or settings.max_partners != views - 1:
        raise ValueError(f"preferred_groups needs partner_choice 'first' and max_partners {views - 1}")
    groups = []
    for i, ranked in preferences.items():
        chosen = dict(pair_filter.partners(i, ranked))
        counters["pairs kept"] += len(chosen)
        if len(chosen) < views - 1:
            counters[TOO_FEW] += len(chosen)
            continue
        groups.append(ViewGroup(i, [Pair(i, j, chosen[j]) for j in ranked if j in chosen]))
    return groups
