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


def read_npz(path: str | Path, what: str, error: type[Exception] = ValueError) -> dict:
    """Every array of an ``.npz`` file (no pickled objects); ``error`` naming the file and ``what`` it
    should have been when it is missing, cut short, corrupt or not an ``.npz`` at all."""
    import zipfile
    import zlib

    import numpy as np

    try:
        with np.load(path, allow_pickle=False) as f:
            return {k: f[k] for k in f.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise error(f"{path}: cannot be read as {what} ({type(exc).__name__}: {exc})") from None


def episode_files(folder: str | Path) -> list[Path]:
    """The ``episode_*.npz`` files of a folder in name order, without the ``.tmp.npz`` of unfinished ones
    (datasets and traces are written to a temporary file and renamed when complete)."""
    return [p for p in sorted(Path(folder).glob("episode_*.npz")) if not p.name.endswith(".tmp.npz")]
