"""What the registries name (engines, policy kinds, motion formats): an object, or a
"module:attribute" string imported on first use, so that listing the names loads nothing; and
the user's plugins, the modules that register theirs."""

from __future__ import annotations

import importlib
import os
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


PLUGINS_ENV = "FARM_WARP_PLUGINS"
ENTRY_POINTS = "farm_warp.plugins"


def load_plugins() -> list[str]:
    """Import the modules that register a user's engines, policy kinds, reward measures and motion
    formats: those named in FARM_WARP_PLUGINS (comma-separated module names) and the entry points
    of group "farm_warp.plugins" of installed packages. Every command calls this before it parses
    its arguments, so that --help, --physics, --set policy.kind and checkpoints find them.
    Returns the modules imported; a plugin that fails to import is a ValueError naming it."""
    from importlib.metadata import entry_points

    names = [n.strip() for n in os.environ.get(PLUGINS_ENV, "").split(",") if n.strip()]
    loaded = []
    for name in names:
        try:
            importlib.import_module(name)
        except Exception as e:  # report any failure of a user's module in one line
            raise ValueError(f"{PLUGINS_ENV}: cannot import {name!r} ({type(e).__name__}: {e})") from None
        loaded.append(name)
    for point in entry_points(group=ENTRY_POINTS):
        try:
            point.load()
        except Exception as e:
            raise ValueError(
                f"plugin {point.name!r} ({point.value}): cannot be loaded ({type(e).__name__}: {e})"
            ) from None
        loaded.append(point.value)
    return loaded
