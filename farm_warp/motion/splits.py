"""Train / validation splits of a motion corpus, as clip-name lists in one JSON file.

    {"format": "farm_warp.split/1", "train": [...], "validation": [...],
     "families": {"clip": "family", ...}}            # families: optional, for reports

``make_split`` draws one deterministically, stratified by dataset and motion family: every
family with at least two clips puts about ``validation_share`` of them (at least one) in the
validation list, so each family, the high-dynamic ones included, is seen in both.
``make_grouped_split`` holds out whole groups instead (clips of one source, content and style):
no validation clip then shares its group with a training clip (``shared_groups`` checks it).
"""

from __future__ import annotations

import json
import math
import random
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeGuard

from farm_warp.utils.io import write_text_atomic
from farm_warp.utils.names import listed

FORMAT = "farm_warp.split/1"


@dataclass
class Split:
    train: list[str]
    validation: list[str]
    families: dict[str, str] = field(default_factory=dict)
    path: str = ""

    def check(self, names: list[str]) -> None:
        """Every listed clip must be among ``names`` (the loaded motions)."""
        missing = [n for n in self.train + self.validation if n not in set(names)]
        if missing:
            raise ValueError(
                f"{self.path or 'split'}: {len(missing)} clips are not in the motions given: "
                f"{listed(missing, 8)} (same --motions as when the split was made?)"
            )

    def label(self, name: str) -> str | None:
        if name in self._train_set:
            return "train"
        if name in self._validation_set:
            return "validation"
        return None

    def __post_init__(self) -> None:
        overlap = sorted(set(self.train) & set(self.validation))
        if overlap:
            raise ValueError(f"{self.path or 'split'}: clips in both train and validation: {listed(overlap, 8)}")
        self._train_set, self._validation_set = set(self.train), set(self.validation)


def _is_names(value: object) -> TypeGuard[list[str]]:
    return isinstance(value, list) and all(isinstance(n, str) for n in value)


def read_split(path: str | Path) -> Split:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{path}: no such split file") from None
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: not a JSON split file ({e})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path}: not a split file (expected format {FORMAT!r})")
    train, validation = data.get("train"), data.get("validation")
    if not (_is_names(train) and _is_names(validation)):
        raise ValueError(f"{path}: 'train' and 'validation' must be lists of clip names")
    families = data.get("families") or {}
    if not isinstance(families, dict):
        raise ValueError(f"{path}: 'families' must map clip names to family names")
    return Split(train, validation, {str(k): str(v) for k, v in families.items()}, str(path))


def make_split(
    families: dict[str, str],
    datasets: dict[str, str],
    validation_share: float = 0.15,
    seed: int = 0,
    pooled: tuple[str, ...] = (),
) -> Split:
    """A split stratified by (dataset, family): ``families`` and ``datasets`` map clip names to
    their family and dataset. Families in ``pooled`` are stratified across datasets (rare ones,
    e.g. a flip in each of two sources, then still reach both lists). A group of one clip stays
    in training; a larger one keeps at least one clip there."""
    if not 0 < validation_share < 1:
        raise ValueError(f"validation_share must lie in (0, 1), got {validation_share}")
    groups: dict[tuple[str, str], list[str]] = {}
    for name in sorted(families):
        source = "*" if families[name] in pooled else datasets[name]
        groups.setdefault((source, families[name]), []).append(name)
    rng = random.Random(seed)
    train, validation = [], []
    for key in sorted(groups):
        names = list(groups[key])
        rng.shuffle(names)
        k = 0 if len(names) < 2 else max(1, math.floor(validation_share * len(names) + 0.5))
        k = min(k, len(names) - 1)  # a group keeps one clip in training, however large the share
        validation += sorted(names[:k])
        train += sorted(names[k:])
    return Split(sorted(train), sorted(validation), dict(sorted(families.items())))


def make_grouped_split(
    groups: dict[str, str],
    families: dict[str, str],
    validation_groups: set[str],
    keep_in_validation: Sequence[str] = (),
) -> Split:
    """A split by whole groups: ``groups`` maps clip names to their group (one source, content and
    style). Every group in ``validation_groups``, and the group of every clip in
    ``keep_in_validation`` (an earlier split's validation clips), goes to validation whole; the
    rest trains."""
    unknown = [n for n in keep_in_validation if n not in groups]
    if unknown:
        raise ValueError(f"clips to keep in validation are not in the corpus: {listed(unknown, 8)}")
    held = set(validation_groups) | {groups[n] for n in keep_in_validation}
    validation = sorted(n for n, g in groups.items() if g in held)
    train = sorted(n for n, g in groups.items() if g not in held)
    return Split(train, validation, dict(sorted(families.items())))


def shared_groups(split: Split, groups: dict[str, str]) -> list[str]:
    """The validation clips whose group also holds a training clip (none, for a grouped split)."""
    trained = {groups[n] for n in split.train}
    return [n for n in split.validation if groups[n] in trained]


def write_split(split: Split, path: str | Path, **meta) -> Path:
    data = {"format": FORMAT, **meta, "train": split.train, "validation": split.validation, "families": split.families}
    write_text_atomic(Path(path), json.dumps(data, indent=1) + "\n")
    return Path(path)
