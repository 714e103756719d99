"""Progress bars (tqdm) that report a rate in the unit of the work, e.g. env-steps/s."""

from __future__ import annotations

import sys
from typing import Iterable, TypeVar

from tqdm import tqdm

T = TypeVar("T")


def progress_bar(iterable: Iterable[T] | None = None, *, desc: str = "", unit: str = "it", total: int | None = None,
                 disable: bool = False) -> tqdm:  # fmt: skip
    return tqdm(iterable, desc=desc, unit=unit, total=total, disable=disable, file=sys.stderr, dynamic_ncols=True,
                smoothing=0.1)  # fmt: skip
