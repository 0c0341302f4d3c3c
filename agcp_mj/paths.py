"""Where the shipped assets live, for a source checkout and for an installed wheel alike."""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def assets_root() -> Path:
    """The ``assets/`` folder: inside the package when installed from a wheel, the repository's otherwise."""
    for candidate in (_PACKAGE / "assets", _PACKAGE.parent / "assets"):
        if (candidate / "mjcf").is_dir():
            return candidate
    raise FileNotFoundError(f"agcp-mj assets not found next to {_PACKAGE}; reinstall the package")


def asset_path(*parts: str) -> Path:
    """Path of a shipped asset, e.g. ``asset_path("mjcf", "car.xml")``."""
    return assets_root().joinpath(*parts)


def portable_path(path: str | Path) -> str:
    """``path`` as recorded in a ``meta.json``: a shipped asset as ``assets/<path inside it>``, any other path
    as given (so that no file records where it was made)."""
    path = Path(path)
    try:
        return "assets/" + path.resolve().relative_to(assets_root().resolve()).as_posix()
    except ValueError:
        return str(path)


def episode_files(folder: str | Path) -> list[Path]:
    """The ``episode_*.npz`` files of a folder in name order, without the ``.tmp.npz`` of unfinished ones
    (datasets and traces are written to a temporary file and renamed when complete)."""
    return [p for p in sorted(Path(folder).glob("episode_*.npz")) if not p.name.endswith(".tmp.npz")]
