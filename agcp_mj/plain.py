"""Configs as plain data and back: what checkpoints and ``meta.json`` files store instead of pickled classes.

``to_plain(cfg)`` is ``dataclasses.asdict`` with paths as strings and tuples as lists; ``from_plain(cls,
data)`` rebuilds the frozen dataclass (nested configs, tuples, paths) and runs its checks. A field missing
from ``data`` takes its default, so a file written before a field existed still loads.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path

from agcp_mj.output import to_jsonable
from agcp_mj.paths import portable_path

T = typing.TypeVar("T")


def to_plain(cfg: object, portable: bool = False) -> dict:
    """A config dataclass as JSON-ready plain data; ``portable``: shipped assets' paths as ``assets/...``
    (``agcp_mj.paths.portable_path``), for files that must not record where they were made."""
    return to_jsonable(dataclasses.asdict(cfg), portable_path if portable else str)


def from_plain(cls: type[T], data: dict) -> T:
    """The config ``cls`` from ``to_plain`` data; ``ValueError`` naming an unknown field."""
    if not isinstance(data, dict):
        raise ValueError(f"{cls.__name__}: expected a mapping of its fields, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown fields {', '.join(unknown)}")
    return cls(**{k: _value(hints[k], v) for k, v in data.items()})


def _value(hint: object, value: object) -> object:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if value is None:
        return None
    if origin in (typing.Union, types.UnionType):
        members = [a for a in args if a is not type(None)]
        return _value(members[0], value) if len(members) == 1 else value
    if dataclasses.is_dataclass(origin or hint):
        cls = origin or hint
        if args:  # a generic config such as PerAgent[tuple[float, float]]: its fields share the one argument
            return cls(**{k: _value(args[0], v) for k, v in value.items()})
        return from_plain(cls, value)
    if hint is Path:
        return Path(value)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_value(args[0], v) for v in value)
        return tuple(_value(a, v) for a, v in zip(args, value, strict=True)) if args else tuple(value)
    return value


def differences(a: object, b: object, prefix: str = "") -> list[str]:
    """The dotted names of the settings in which two plain-data configs differ (a key only one has counts)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += differences(a[k], b[k], f"{prefix}{k}.") if k in a and k in b else [prefix + k]
        return out
    return [] if a == b else [prefix.rstrip(".")]
