"""Training logs: one CSV per kind (train, val) and TensorBoard scalars.

Each CSV starts with one comment line, ``# {json}``, holding the run's configuration
(the resolved recipe included); :func:`read` returns it and the rows.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path


class RunLog:
    """Appends rows to ``{out}/{kind}.csv`` and mirrors them to TensorBoard under
    ``{out}/tb`` when tensorboard is installed. A row with new columns (a later stage's
    losses) rewrites the file once with the wider header; older rows leave them empty."""

    def __init__(self, out: str | Path, tensorboard: bool = True, header: dict | None = None):
        self.out = Path(out)
        self.header = header or {}
        self.files, self.writers, self.columns = {}, {}, {}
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
            self._open(kind, list(row))
        if any(k not in self.columns[kind] for k in row):
            self._widen(kind, [k for k in row if k not in self.columns[kind]])
        self.writers[kind].writerow(row)
        self.files[kind].flush()
        if self.tb is not None:
            for name, value in values.items():
                if isinstance(value, (int, float)):
                    self.tb.add_scalar(f"{kind}/{name}", value, step)

    def _open(self, kind: str, columns: list[str]) -> None:
        path = self.out / f"{kind}.csv"
        fresh = not path.exists() or path.stat().st_size == 0
        if not fresh:
            columns = _columns(path)
        self.files[kind] = open(path, "a", newline="")
        if fresh:
            self.files[kind].write(f"# {json.dumps(self.header, default=str)}\n")
        self.columns[kind] = columns
        self.writers[kind] = csv.DictWriter(self.files[kind], columns, extrasaction="ignore")
        if fresh:
            self.writers[kind].writeheader()

    def _widen(self, kind: str, new: list[str]) -> None:
        path = self.out / f"{kind}.csv"
        self.files[kind].close()
        header, rows = read(path)
        columns = self.columns[kind] + new
        tmp = path.with_name(path.name + ".part")
        with open(tmp, "w", newline="") as f:
            f.write(f"# {json.dumps(header, default=str)}\n")
            writer = csv.DictWriter(f, columns)
            writer.writeheader()
            writer.writerows(rows)
        os.replace(tmp, path)
        self.files[kind] = open(path, "a", newline="")
        self.columns[kind] = columns
        self.writers[kind] = csv.DictWriter(self.files[kind], columns, extrasaction="ignore")

    def close(self) -> None:
        for f in self.files.values():
            f.close()
        if self.tb is not None:
            self.tb.close()


def read(path: str | Path) -> tuple[dict, list[dict]]:
    """The configuration of a log's comment line (empty without one) and its rows."""
    with open(path, newline="") as f:
        first = f.readline()
        header = json.loads(first[2:]) if first.startswith("# ") else {}
        if not first.startswith("# "):
            f.seek(0)
        return header, list(csv.DictReader(f))


def _columns(path: Path) -> list[str]:
    with open(path, newline="") as f:
        rows = (line for line in f if not line.startswith("# "))
        return next(csv.reader(rows))
