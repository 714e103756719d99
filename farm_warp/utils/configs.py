"""Dataclass configs to plain dicts (for checkpoints and JSON) and back, strictly.

A config class that is not a dataclass (the reward table, whose entries come from a registry)
takes part through three methods: ``to_config_dict()``, the classmethod
``from_config_dict(data, where)`` and ``config_children()`` (name -> (value, type)), which
``--set`` walks like a dataclass's fields."""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")


def to_dict(obj: Any) -> Any:
    if hasattr(obj, "to_config_dict"):
        return obj.to_config_dict()
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj


def from_dict(cls: type[T], data: dict, where: str = "config") -> T:
    """Rebuild a (nested) dataclass; unknown keys are an error naming them."""
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown}")
    kwargs = {k: _convert(hints[k], v, f"{where}.{k}") for k, v in data.items()}
    return cls(**kwargs)


def _convert(tp, value, where: str):
    origin = typing.get_origin(tp)
    if isinstance(tp, type) and hasattr(tp, "from_config_dict"):
        return tp.from_config_dict(value, where)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):  # a hint is a class, never an instance
        return from_dict(tp, value, where)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _convert(args[0], value, where) if len(args) == 1 else value
    if origin is tuple:
        return tuple(value)
    if origin is list:
        (arg,) = typing.get_args(tp) or (Any,)
        return [_convert(arg, v, where) for v in value]
    return value


def apply_overrides(cfg: Any, overrides: list[str], flag: str = "--set") -> None:
    """Apply ``section.field=value`` strings to a nested dataclass config, strictly.

    Values are parsed by the field's type (int, float, bool, str, Literal choices, optional
    ``none``, tuples as comma lists); an unknown name or a bad value is an error naming it."""
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{flag} {item!r}: expected KEY=VALUE, e.g. {flag} ppo.actor_lr=3e-4")
        obj, parts = cfg, key.split(".")
        hint: Any = None
        for i, name in enumerate(parts):
            children = _children(obj)
            if children is None:
                raise ValueError(f"{flag} {key}: {'.'.join(parts[:i])} is a value, not a section")
            if name not in children:
                where = ".".join(parts[:i]) or "the config"
                listed = ", ".join(sorted(children))
                raise ValueError(f"{flag} {key}: {where} has no setting {name!r} (it has: {listed})")
            value, hint = children[name]
            if i < len(parts) - 1:
                obj = value
        if _is_section(hint):
            raise ValueError(f"{flag} {key}: is a section; set one of its fields")
        try:
            value = _parse(hint, raw.strip())
        except ValueError as e:
            raise ValueError(f"{flag} {key}={raw}: {e}") from None
        setattr(obj, parts[-1], value)


def _children(obj: Any) -> dict[str, tuple[Any, Any]] | None:
    """A section's settings, name -> (value, type); None for a plain value."""
    if hasattr(obj, "config_children"):
        return obj.config_children()
    if dataclasses.is_dataclass(obj):
        hints = typing.get_type_hints(type(obj))
        return {f.name: (getattr(obj, f.name), hints[f.name]) for f in dataclasses.fields(obj)}
    return None


def _is_section(tp: Any) -> bool:
    return isinstance(tp, type) and (dataclasses.is_dataclass(tp) or hasattr(tp, "config_children"))


def _parse(tp, raw: str):
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if raw.lower() in ("none", "null") and type(None) in typing.get_args(tp):
            return None
        return _parse(args[0], raw)
    if origin is typing.Literal:
        choices = typing.get_args(tp)
        if raw not in [str(c) for c in choices]:
            raise ValueError(f"choose from {', '.join(map(str, choices))}")
        return next(c for c in choices if str(c) == raw)
    if origin is tuple:
        (arg, *_rest) = typing.get_args(tp) or (str,)
        return tuple(_parse(arg, v.strip()) for v in raw.split(",") if v.strip())
    if tp is bool:
        if raw.lower() in ("1", "true", "yes", "on"):
            return True
        if raw.lower() in ("0", "false", "no", "off"):
            return False
        raise ValueError("expected true or false")
    if tp in (int, float):
        try:
            return tp(raw)
        except ValueError:
            raise ValueError(f"expected {'an integer' if tp is int else 'a number'}") from None
    if tp is str:
        return raw
    raise ValueError(f"settings of type {tp} cannot be set from the command line")
