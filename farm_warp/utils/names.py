"""Messages about names: the closest valid names to a wrong one, and lists that say when they
are cut."""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from pathlib import Path


def listed(names: Sequence[str], limit: int = 12) -> str:
    """``names`` joined by commas; more than ``limit`` are cut, and the text says how many are left out."""
    shown = ", ".join(str(n) for n in names[:limit])
    return shown if len(names) <= limit else f"{shown}, ... ({len(names) - limit} more, {len(names)} in all)"


def count(n: int, noun: str) -> str:
    """``n`` and the noun, plural unless one: "1 clip", "3 clips"."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def closest(name: str, valid: Sequence[str], n: int = 3) -> list[str]:
    return difflib.get_close_matches(name, list(valid), n=n, cutoff=0.6)


def unknown(kind: str, names: Sequence[str], valid: Sequence[str], where: str = "") -> str:
    """One line on names that are not among ``valid``: each with its closest matches, and the
    count of valid names (``kind``: what they name, plural, e.g. "clips")."""
    parts = [f"{name!r}{did_you_mean(closest(name, valid))}" for name in names[:8]]
    more = f" and {len(names) - 8} more" if len(names) > 8 else ""
    where = f" {where}" if where else ""
    return f"{kind} not{where}: {', '.join(parts)}{more}; it has {len(valid)} {kind}"


def near_paths(path: str) -> list[str]:
    """Files and folders beside a missing ``path`` whose names are close to its name."""
    p = Path(path)
    if not p.parent.is_dir():
        return []
    siblings = [q.name for q in p.parent.iterdir() if not q.name.startswith(".")]
    return [name if str(p.parent) == "." else str(p.parent / name) for name in closest(p.name, siblings)]


def did_you_mean(options: Sequence[str]) -> str:
    return f" (did you mean {' or '.join(map(repr, options))}?)" if options else ""
