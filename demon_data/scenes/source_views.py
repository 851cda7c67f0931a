"""How the renderers' samplers (synth, Scenes11, Blendswap) place source cameras around a key
camera: the gamma draw of synth's and Scenes11's angles (and synth's baselines), and the rule
that grows an N-view sample's sources, which all three call.

A sample's key camera and first source camera are drawn as a pair is. Each further source is
proposed and measured against the key camera by the sampler, and rejected
(``sources_too_close``) nearer to a source already chosen than ``separation`` times the shorter
of the two's baselines to the key camera (:func:`demon_data.geometry.np.too_near_other_sources`),
until the sample has its N - 1 sources or its tries are spent. What the samplers differ in is
passed in (:class:`SourceViews`): how a candidate is proposed and measured, what its rejection
records, and whether each source has its own tries or the sample one budget for all.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from demon_data.geometry import np as geometry


def gamma(rng: np.random.Generator, mean: float, sd: float) -> float:
    """A gamma-distributed draw with the given mean and standard deviation (both > 0): the
    paper's Table 1 gives its angles by these two."""
    shape = (mean / sd) ** 2
    return float(rng.gamma(shape, sd * sd / mean))


@dataclass(frozen=True)
class SourceViews:
    """The source views of one N-view sample around its key camera ``key`` (a
    :class:`~demon_data.scenes.description.Camera` or ``(R, t)``, as its decision lines name
    it) centred at ``key_centre``. ``centre(candidate)`` is a candidate's camera centre;
    ``line(candidate)`` its source camera and measurements as its rejection's line holds them;
    ``rejections`` the sampler's :class:`~demon_data.scenes.camera_sampler.Rejections`."""

    key: Any
    key_centre: np.ndarray
    separation: float
    rejections: Any
    centre: Callable[[Any], np.ndarray]
    line: Callable[[Any], tuple[Any, dict | None]]

    def grow(self, sources: list, count: int, tries: Callable[[], Iterator],
             check: Callable[[Any], bool] | None = None) -> bool:
        """Whether ``sources`` (the candidates kept so far, the pair's source first) grew, in
        place, to ``count``. ``tries()`` gives the next source's proposals: candidates, or None
        for one the sampler's own checks rejected (and recorded); a fresh iterator per source
        gives each source its own budget, the same one every time shares one budget among all.
        ``check(candidate)``, where given, are the sampler's checks that come after this rule
        (whether the candidate passes them; they record its rejection)."""
        while len(sources) < count:
            for candidate in tries():
                if self._kept(candidate, sources, check):
                    break
            else:
                return False
        return True

    def _kept(self, candidate, sources: list, check) -> bool:
        """Whether ``candidate`` joins ``sources``: it is rejected (``sources_too_close``) where
        it stands too near one of them."""
        if candidate is None:
            return False
        others = [self.centre(source) for source in sources]
        if geometry.too_near_other_sources(self.key_centre, self.centre(candidate), others, self.separation):
            camera, measured = self.line(candidate)
            self.rejections.reject("sources_too_close", "source", (self.key, camera), measured)
            return False
        if check is not None and not check(candidate):
            return False
        sources.append(candidate)
        return True
