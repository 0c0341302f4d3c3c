"""Validation helpers of the config dataclasses: each raises ``ValueError`` naming the class and the field.

A config checks its values in ``__post_init__`` with these, so that a bad value fails when the config is
made (on the command line: before any work starts), with one line such as
``RadioCfg.carrier_ghz: must be > 0, got -1``.
"""

from __future__ import annotations


def check(ok: bool, cfg: object, name: str, message: str) -> None:
    """Raises ``ValueError("<Class>.<name>: <message>")`` unless ``ok``."""
    if not ok:
        raise ValueError(f"{type(cfg).__name__}.{name}: {message}")


def check_min(cfg: object, names: tuple[str, ...], low: float, strict: bool = False) -> None:
    """Raises ``ValueError`` naming the first field of ``names`` below ``low`` (or at it, when ``strict``)."""
    for name in names:
        value = getattr(cfg, name)
        ok = value > low if strict else value >= low
        check(ok, cfg, name, f"must be {'>' if strict else '>='} {low}, got {value}")


def check_range(cfg: object, name: str, low_bound: float = 0.0, strict: bool = False, value: object = None) -> None:
    """Checks that the ``(low, high)`` range ``value`` (by default the field ``name``) has ``low_bound <=
    low <= high`` (``low_bound < low`` when ``strict``)."""
    low, high = getattr(cfg, name) if value is None else value
    ok_low = low > low_bound if strict else low >= low_bound
    check(
        ok_low and high >= low, cfg, name, f"needs {low_bound} {'<' if strict else '<='} low <= high, got {(low, high)}"
    )


def check_choice(cfg: object, name: str, choices: tuple[str, ...]) -> None:
    """Checks that the field ``name`` is one of ``choices``."""
    value = getattr(cfg, name)
    check(value in choices, cfg, name, f"must be one of {', '.join(choices)}, got {value!r}")


def check_choices(cfg: object, name: str, choices: tuple[str, ...]) -> None:
    """Checks that every item of the tuple field ``name`` is one of ``choices``, none of them twice."""
    value = getattr(cfg, name)
    unknown = sorted(set(value) - set(choices))
    check(not unknown, cfg, name, f"unknown {unknown}; known: {', '.join(choices)}")
    check(len(set(value)) == len(value), cfg, name, f"repeats an item: {value}")
