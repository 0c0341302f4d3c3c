"""What the commands write: JSON-ready configs and summaries, aligned tables, the machine a number was
measured on."""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path


def to_jsonable(obj: object, path_to: Callable[[Path], str] = str) -> object:
    """A config (as ``dataclasses.asdict``) or summary made JSON-serializable: paths (through ``path_to``) and
    numpy scalars to plain values, tuples to lists."""
    if isinstance(obj, dict):
        return {k: to_jsonable(v, path_to) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v, path_to) for v in obj]
    if isinstance(obj, Path):
        return path_to(obj)
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalars
        return obj.item()
    return obj


def machine() -> dict:
    """What the numbers were measured on."""
    import mujoco
    import numpy as np

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "platform": platform.platform(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }


def print_table(rows: list[dict], columns: list[str]) -> None:
    """Prints ``rows`` as left-aligned columns under a header line."""
    widths = [max(len(c), *(len(str(r[c])) for r in rows)) for c in columns]
    print("  ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True)))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print("  ".join(str(r[c]).ljust(w) for c, w in zip(columns, widths, strict=True)))


def write_text_atomic(path: Path, text: str) -> None:
    """Writes ``text`` to a temporary file beside ``path`` and renames it into place: a kill leaves the
    previous file or the new one, never part of one."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def keep_rows(path: Path, keep: Callable[[dict], bool]) -> None:
    """Rewrites a JSON-lines log with the rows ``keep`` accepts (and without a line cut short by a kill):
    a resumed run drops what it logged after its last checkpoint, then logs it again."""
    if not path.exists():
        return
    rows = []
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if keep(row):
            rows.append(line)
    write_text_atomic(path, "".join(r + "\n" for r in rows))


def write_json(path: Path | str, payload: dict) -> None:
    """Writes ``payload`` as indented JSON (creating the folder, atomically) and says where."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(payload, indent=2))
    print(f"wrote {path}")
