"""Run logs: one CSV row and one TensorBoard scalar set per iteration."""

from __future__ import annotations

import csv
import math
import warnings
from pathlib import Path


class RunLogger:
    def __init__(self, out_dir: Path, resume: bool = False):
        self.out_dir = out_dir
        self.csv_path = out_dir / "progress.csv"
        self._fields: list[str] | None = None
        if resume and self.csv_path.exists():
            with open(self.csv_path, newline="") as f:
                self._fields = next(csv.reader(f), None)
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError as e:  # tensorboard is a dependency; a hand-made environment may lack it
            warnings.warn(f"TensorBoard logging is off ({e}); progress.csv is still written", stacklevel=2)
            self.tb = None
        else:
            self.tb = SummaryWriter(log_dir=str(out_dir / "tensorboard"))

    def log(self, iteration: int, values: dict[str, float]) -> None:
        """One CSV row (columns seen for the first time widen the file: earlier rows get blanks)."""
        row = {"iteration": iteration, **values}
        if self._fields is None:
            self._fields = list(row)
            with open(self.csv_path, "w", newline="") as f:
                csv.writer(f).writerow(self._fields)
        elif any(k not in self._fields for k in row):
            self._widen([k for k in row if k not in self._fields])
        with open(self.csv_path, "a", newline="") as f:
            csv.writer(f).writerow([_fmt(row.get(k, "")) for k in self._fields])
        if self.tb is None:
            return
        for k, v in values.items():
            if isinstance(v, (int, float)) and math.isfinite(v):
                self.tb.add_scalar(k, v, iteration)
        self.tb.flush()

    def _widen(self, new_fields: list[str]) -> None:
        with open(self.csv_path, newline="") as f:
            rows = list(csv.reader(f))[1:]
        self._fields = self._fields + new_fields
        tmp = self.csv_path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(self._fields)
            w.writerows(r + [""] * (len(self._fields) - len(r)) for r in rows)
        tmp.replace(self.csv_path)

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()


def _fmt(v):
    return f"{v:.6g}" if isinstance(v, float) else v
