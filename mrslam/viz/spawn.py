"""Can a native rerun viewer start here? Answered without importing rerun."""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

__all__ = ["can_spawn", "rerun_executable"]


def rerun_executable() -> str | None:
    """The ``rerun`` viewer executable: on PATH, or beside this Python (an unactivated venv)."""
    found = shutil.which("rerun")
    if found:
        return found
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.exists() else None


def can_spawn() -> tuple[bool, str]:
    """Whether a native viewer can start here, and if not, why (one short phrase).

    Examples
    --------
    >>> ok, why = can_spawn()
    >>> ok or bool(why)
    True
    """
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False, "no display (DISPLAY and WAYLAND_DISPLAY are unset)"
    if rerun_executable() is None:
        return False, "the rerun viewer executable is not on PATH"
    return True, ""
