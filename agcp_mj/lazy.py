"""Packages whose public names are imported on first use, so that ``import agcp_mj.<package>.config`` (and
``agcp --help``) does not load torch, Warp or MuJoCo."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable


def lazy_exports(package: str, exports: dict[str, tuple[str, ...]]) -> tuple[Callable, Callable, list[str]]:
    """The ``__getattr__``, ``__dir__`` and ``__all__`` of ``package``: ``exports`` maps each submodule to the
    names it provides; a name is imported from its submodule when first asked for and then kept in the
    package."""
    home = {name: module for module, names in exports.items() for name in names}

    def get_attribute(name: str) -> object:
        if name not in home:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(home[name]), name)
        setattr(sys.modules[package], name, value)
        return value

    def names() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(home))

    return get_attribute, names, sorted(home)
