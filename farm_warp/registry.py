"""What the registries name (engines, policy kinds, motion formats): an object, or a
"module:attribute" string imported on first use, so that listing the names loads nothing."""

from __future__ import annotations

import importlib
from typing import Any


def resolve(target: Any) -> Any:
    """``target`` itself, or the attribute a "module:attribute" string names."""
    if not isinstance(target, str):
        return target
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def subclass(target: Any, base: type, what: str) -> type:
    """``target`` resolved, checked to be a subclass of ``base`` (a one-line error naming ``what``)."""
    cls = resolve(target)
    if not (isinstance(cls, type) and issubclass(cls, base)):
        raise TypeError(f"{what}: {target!r} is not a {base.__name__} subclass")
    return cls
