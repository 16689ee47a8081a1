"""Keys of local maps: which robot made a map and its index in that robot's run."""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["MapKey"]

_KEY_RE = re.compile(r"^\s*r?(\d+)\s*[:/.m]\s*(\d+)\s*$")


@dataclass(frozen=True, order=True)
class MapKey:
    """Identity of one local map: ``robot`` (1-based) and ``index`` (0-based, per robot).

    Examples
    --------
    >>> k = MapKey(2, 7)
    >>> str(k)
    'r2:7'
    >>> MapKey.parse("r2:7") == k
    True
    """

    robot: int
    index: int

    def __hash__(self) -> int:
        # keys are hashed in every graph and solver lookup: cache it (the generated
        # dataclass hash rebuilds a tuple in Python on every call)
        try:
            return self._hash  # type: ignore[attr-defined]
        except AttributeError:
            h = hash((self.robot, self.index))
            object.__setattr__(self, "_hash", h)
            return h

    def __str__(self) -> str:
        return f"r{self.robot}:{self.index}"

    @classmethod
    def parse(cls, text: str) -> "MapKey":
        """Parse ``"r2:7"`` (or ``"2:7"``) into ``MapKey(2, 7)``; ValueError otherwise."""
        m = _KEY_RE.match(str(text))
        if not m:
            raise ValueError(f"not a map key: {text!r} (expected ROBOT:INDEX, e.g. r1:5)")
        return cls(int(m.group(1)), int(m.group(2)))
