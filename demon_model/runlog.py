"""Training logs: one CSV per kind (train, val) and TensorBoard scalars."""

from __future__ import annotations

import csv
from pathlib import Path


class RunLog:
    """Appends rows to ``{out}/{kind}.csv`` (columns fixed by the first row of a run) and
    mirrors them to TensorBoard under ``{out}/tb`` when tensorboard is installed."""

    def __init__(self, out: str | Path, tensorboard: bool = True):
        self.out = Path(out)
        self.files, self.writers = {}, {}
        self.tb = None
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:  # tensorboard is an optional extra
                SummaryWriter = None
            if SummaryWriter is not None:
                self.tb = SummaryWriter(str(self.out / "tb"))

    def write(self, kind: str, step: int, values: dict[str, float]) -> None:
        row = {"step": step, **values}
        if kind not in self.writers:
            path = self.out / f"{kind}.csv"
            fresh = not path.exists() or path.stat().st_size == 0
            columns = list(row) if fresh else _header(path)
            self.files[kind] = open(path, "a", newline="")
            self.writers[kind] = csv.DictWriter(self.files[kind], columns, extrasaction="ignore")
            if fresh:
                self.writers[kind].writeheader()
        self.writers[kind].writerow(row)
        self.files[kind].flush()
        if self.tb is not None:
            for name, value in values.items():
                self.tb.add_scalar(f"{kind}/{name}", value, step)

    def close(self) -> None:
        for f in self.files.values():
            f.close()
        if self.tb is not None:
            self.tb.close()


def _header(path: Path) -> list[str]:
    with open(path, newline="") as f:
        return next(csv.reader(f))
