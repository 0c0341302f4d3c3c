"""How much the software prints besides its results. Quiet by default: Warp's initialization and
module-load lines and rsl-rl's printouts of every network are shown only when verbose (``agcp --verbose``,
or ``set_verbose(True)`` in Python)."""

from __future__ import annotations

import contextlib
import io
import sys
from collections.abc import Iterator

_verbose = False


def set_verbose(on: bool) -> None:
    """Turns the extra output on or off (Warp's too, now if it is imported, else when the LiDAR imports it:
    a command that never scans does not pay for importing Warp)."""
    global _verbose
    _verbose = on
    if "warp" in sys.modules:
        configure_warp()


def configure_warp() -> None:
    """Warp's log level from the verbosity (called by the LiDAR caster, the package's first use of Warp)."""
    import warp

    warp.config.log_level = warp.LOG_INFO if _verbose else warp.LOG_ERROR


def is_verbose() -> bool:
    return _verbose


@contextlib.contextmanager
def quiet_unless_verbose() -> Iterator[None]:
    """Swallows what the block prints to stdout unless verbose (for libraries that print as they build)."""
    if _verbose:
        yield
        return
    with contextlib.redirect_stdout(io.StringIO()):
        yield
