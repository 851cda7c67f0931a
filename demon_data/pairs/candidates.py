"""A reference view and a batch of its candidate views: what a criterion's function reads.

The quantities criteria share (relative motion on the device, view 1's depth on the
measurement grid, the flow into view 2, the images) are computed once, on first use, for the
batch that entered the first batched stage; a later stage sees the survivors as
:meth:`Candidates.subset`, which reads the rows of the same tensors, so every criterion
measures the same numbers whichever criteria ran before it.
"""

from __future__ import annotations

from typing import Callable

import torch

from demon_data.pairs import alignment, criteria
from demon_data.pairs.decoded_frames import DecodedFrame


class Candidates:
    """Reference ``i`` and candidates ``js`` (frame indices into the sequence).

    ``pose``: the pose-stage measures of these candidates (``R12``, ``t12`` float64 on the CPU,
    ``baseline``, ``axis_angle``, ``rotation``); ``bin_range``: the baseline bin the released
    script's groups are built in, None otherwise. In the batched stages ``reference`` and
    ``others`` are the decoded views 1 and 2 (:class:`~demon_data.pairs.decoded_frames.DecodedFrame`),
    ``K`` the sequence's intrinsics on the filter's device and ``aligned`` maps a reference
    index and its decoded frame to its :class:`~demon_data.pairs.alignment.Reference` (kept
    by the engine for all the reference's batches).
    """

    def __init__(self, settings, i: int, js: list[int], pose: dict, bin_range=None,
                 reference: DecodedFrame | None = None, others: list[DecodedFrame] | None = None,
                 K: torch.Tensor | None = None,
                 aligned: Callable[[int, DecodedFrame], alignment.Reference] | None = None):
        self.settings, self.i, self.js, self.pose, self.bin_range = settings, i, js, pose, bin_range
        self.reference, self.others = reference, others
        self._K, self._aligned = K, aligned
        self._root, self._rows, self._shared = self, None, {}

    def __len__(self) -> int:
        return len(self.js)

    def subset(self, rows: list[int]) -> "Candidates":
        """The candidates at positions ``rows`` of this batch, sharing its computed quantities."""
        base = self._rows or list(range(len(self._root.js)))
        chosen = [base[r] for r in rows]
        sub = Candidates.__new__(Candidates)
        sub.__dict__.update(self.__dict__)
        sub.js = [self._root.js[r] for r in chosen]
        sub.pose = {name: value[chosen] for name, value in self._root.pose.items()}
        sub.others = None if self._root.others is None else [self._root.others[r] for r in chosen]
        sub._rows = chosen
        return sub

    def _get(self, name: str, compute: Callable[["Candidates"], torch.Tensor]) -> torch.Tensor:
        root = self._root
        if name not in root._shared:
            root._shared[name] = compute(root)
        value = root._shared[name]
        return value if self._rows is None else value[self._rows]

    # -- what criteria share ----------------------------------------------------------------
    @property
    def R12(self) -> torch.Tensor:
        """Relative rotations ``[B, 3, 3]``, float32 on the device."""
        return self._get("R12", lambda c: c.pose["R12"].to(c._K.device, torch.float32))

    @property
    def t12(self) -> torch.Tensor:
        return self._get("t12", lambda c: c.pose["t12"].to(c._K.device, torch.float32))

    @property
    def K(self) -> torch.Tensor:
        """The intrinsics of both views, ``[B, 3, 3]``."""
        return self._get("K", lambda c: c._K.expand(len(c.js), 3, 3))

    @property
    def depth1(self) -> torch.Tensor:
        """View 1's depth on the measurement grid (``check_stride``), ``[B, h, w]``."""
        return self._measured()[0]

    @property
    def K1(self) -> torch.Tensor:
        """The intrinsics of the measurement grid, ``[B, 3, 3]``."""
        return self._measured()[1]

    def _measured(self):
        def compute(c):
            depth = c.reference.depth_t
            return criteria.subgrid(depth.expand(len(c.js), *depth.shape), c.K, c.settings.check_stride)

        return self._get("depth1", lambda c: compute(c)[0]), self._get("K1", lambda c: compute(c)[1])

    @property
    def size(self) -> tuple[int, int]:
        """``(H, W)`` of the full views."""
        return tuple(self.reference.depth_t.shape)

    @property
    def depth1_full(self) -> torch.Tensor:
        """View 1's depth at full size, ``[B, H, W]``."""
        return self._get("depth1_full", lambda c: c.reference.depth_t.expand(len(c.js), *c.reference.depth_t.shape))

    @property
    def depth2(self) -> torch.Tensor:
        """The candidates' depth at full size, ``[B, H, W]``."""
        return self._get("depth2", lambda c: torch.stack([o.depth_t for o in c.others]))

    @property
    def flow(self) -> torch.Tensor:
        """Flow of the measured view-1 pixels into view 2, ``[B, 2, h, w]``."""
        return self._get("flow", lambda c: criteria.flow(c.depth1, c.K1, c.R12, c.t12, c.K))

    @property
    def image1(self) -> torch.Tensor:
        """View 1's image on the measurement grid, ``[B, 3, h, w]`` on [0, 1]."""
        def compute(c):
            image = criteria.subgrid(c.reference.image_t, c.K, c.settings.check_stride)[0].float().div_(255.0)
            return image.expand(len(c.js), *image.shape)

        return self._get("image1", compute)

    @property
    def image2(self) -> torch.Tensor:
        """The candidates' images at full size, ``[B, 3, H, W]`` on [0, 1]."""
        return self._get("image2", lambda c: torch.stack([o.image_t for o in c.others]).float().div_(255.0))

    @property
    def aligned_reference(self) -> alignment.Reference:
        """View 1 prepared for photometric alignment (:mod:`demon_data.pairs.alignment`)."""
        return self._aligned(self.i, self.reference)

    @property
    def alignment(self) -> dict[str, torch.Tensor]:
        """The photometric alignment of these candidates' images 2 to view 1 over their motion
        (:func:`~demon_data.pairs.alignment.photometric_correction`'s measures), run once for
        these rows: the pose check and the criteria that say whether it can judge read one run."""
        key = ("alignment", None if self._rows is None else tuple(self._rows))
        shared = self._root._shared
        if key not in shared:
            shared[key] = alignment.photometric_correction(self.aligned_reference, alignment.grey(self.image2),
                                                           self.R12, self.t12, self.depth2)
        return shared[key]
