"""Run logs: one CSV row and one TensorBoard scalar set per iteration."""

from __future__ import annotations

import csv
import math
import warnings
from pathlib import Path


class RunLogger:
    """``resume_iteration``: a run resumed from that iteration's checkpoint. The rows a killed run
    logged after it are dropped (CSV and TensorBoard): the resumed run logs those iterations again."""

    def __init__(self, out_dir: Path, resume_iteration: int | None = None):
        self.out_dir = out_dir
        self.csv_path = out_dir / "progress.csv"
        self._fields: list[str] | None = None
        if resume_iteration is not None and self.csv_path.exists():
            with open(self.csv_path, newline="") as f:
                rows = list(csv.reader(f))
            if rows:
                self._fields = rows[0]
                kept = [r for r in rows[1:] if r and int(float(r[0])) <= resume_iteration]
                if len(kept) < len(rows) - 1:
                    self._rewrite(kept)
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError as e:  # tensorboard is a dependency; a hand-made environment may lack it
            warnings.warn(f"TensorBoard logging is off ({e}); progress.csv is still written", stacklevel=2)
            self.tb = None
        else:
            # purge_step: TensorBoard hides what an earlier writer logged from that step on.
            purge = None if resume_iteration is None else resume_iteration + 1
            self.tb = SummaryWriter(log_dir=str(out_dir / "tensorboard"), purge_step=purge)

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
        self._fields = (self._fields or []) + new_fields
        self._rewrite(rows)

    def _rewrite(self, rows: list[list[str]]) -> None:
        """The CSV as the header and ``rows`` (padded to the header), replaced atomically."""
        fields = self._fields or []
        tmp = self.csv_path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(fields)
            w.writerows(r + [""] * (len(fields) - len(r)) for r in rows)
        tmp.replace(self.csv_path)

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()


def last_logged_iteration(out_dir: Path) -> int | None:
    """The last iteration a run directory's progress.csv holds (None: no rows)."""
    path = Path(out_dir) / "progress.csv"
    if not path.exists():
        return None
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(f)][1:]
    return max((int(float(r[0])) for r in rows if r and r[0]), default=None)


def _fmt(v):
    return f"{v:.6g}" if isinstance(v, float) else v
