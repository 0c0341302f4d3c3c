"""Checkpoints: written atomically with a backup of the previous one, read safely, refused by name.

A checkpoint is a ``torch.save`` of plain data only (tensors, numbers, strings, lists, dicts): configs are
stored as ``agcp_mj.plain.to_plain`` dicts, so every file loads with ``weights_only=True`` and can run no
code. Each carries its ``kind`` (what wrote it: a perception model, a decision policy) and ``version``.

Writing goes to a temporary file in the same folder, which is renamed into place once complete; with
``backup`` the file it replaces is kept as ``<name>.bak.pt``. Reading a file that is missing, cut short or
corrupt falls back to that backup, saying which file failed and which was read instead.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import pickle
import shutil
import sys
import zipfile
from pathlib import Path

import torch

from agcp_mj.plain import to_plain

READ_ERRORS = (pickle.UnpicklingError, RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError)
"""What ``torch.load`` raises on a file that is not a complete checkpoint."""


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: missing, unreadable, of another kind or version. The message names
    the file."""


def backup_path(path: Path) -> Path:
    """Where the checkpoint that ``path`` replaced is kept."""
    return path.with_name(path.stem + ".bak" + path.suffix)


def save_checkpoint(path: str | Path, kind: str, version: int, backup: bool = False, **state: object) -> Path:
    """Writes ``state`` (config dataclasses as plain data) with its ``kind`` and ``version`` to ``path``,
    atomically; with ``backup`` the previous file at ``path`` becomes its backup."""
    path = Path(path)
    plain = {k: to_plain(v) if dataclasses.is_dataclass(v) else v for k, v in state.items()}
    tmp = path.with_name(path.name + ".tmp")
    try:
        torch.save({"kind": kind, "version": version, **plain}, tmp)
    except (OSError, RuntimeError) as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        free = _free_mb(path.parent)
        disk = f"; {free:.0f} MB free on its disk" if free is not None else ""
        raise CheckpointError(f"{path}: could not be written ({' '.join(str(exc).split())}{disk}); the previous "
                              "file is kept") from None  # fmt: skip
    if backup and path.exists():
        os.replace(path, backup_path(path))
    os.replace(tmp, path)
    return path


def _free_mb(folder: Path) -> float | None:
    try:
        return shutil.disk_usage(folder).free / 1e6
    except OSError:
        return None


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """The contents of one checkpoint file, read with ``weights_only=True``; ``CheckpointError`` naming the
    file if it is missing or not a complete checkpoint of plain data."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint")
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        if "Unsupported global" in str(exc):
            raise CheckpointError(f"{path}: holds more than plain data (a file of another program, or of an "
                                  "earlier agcp-mj); refused without running it") from None  # fmt: skip
        raise CheckpointError(f"{path}: not a readable checkpoint (not a torch file)") from None
    except READ_ERRORS as exc:
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(exc).__name__}: {exc})") from None
    if not isinstance(ckpt, dict):
        raise CheckpointError(f"{path}: not an agcp-mj checkpoint")
    return ckpt


def read_checkpoint(
    path: str | Path, kind: str, versions: tuple[int, ...], map_location: str | torch.device = "cpu"
) -> dict:
    """A checkpoint of ``kind`` at one of ``versions``; a missing or broken file falls back to its backup
    (with a message naming both); ``CheckpointError`` naming the file otherwise."""
    path = Path(path)
    try:
        ckpt = load_checkpoint(path, map_location)
    except CheckpointError as error:
        spare = backup_path(path)
        if not spare.is_file():
            raise
        ckpt = load_checkpoint(spare, map_location)
        print(f"{error}; read its backup {spare} instead", file=sys.stderr)
        path = spare
    check_kind(ckpt, path, kind, versions)
    return ckpt


def check_kind(ckpt: dict, path: Path, kind: str, versions: tuple[int, ...]) -> None:
    """``CheckpointError`` unless ``ckpt`` is a ``kind`` checkpoint at one of ``versions``."""
    if ckpt.get("kind") != kind:
        what = f"a {ckpt['kind']!r} checkpoint" if "kind" in ckpt else "not an agcp-mj checkpoint"
        raise CheckpointError(f"{path}: {what}, not a {kind!r} one")
    if ckpt.get("version") not in versions:
        raise CheckpointError(f"{path}: {kind} checkpoint version {ckpt.get('version')}, this agcp-mj reads "
                              f"{', '.join(map(str, versions))}")  # fmt: skip
