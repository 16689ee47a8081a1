"""Keys of local maps: which robot made a map and its index in that robot's run."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from .checks import MAX_NUMBER, is_integer

__all__ = ["MapKey"]

#: ASCII digits only: ``\d`` alone also reads Arabic-Indic and other Unicode digits ("r١:٣" was r1:3).
_KEY_RE = re.compile(r"^\s*r?(\d+)\s*[:/.m]\s*(\d+)\s*$", re.ASCII)

#: Most digits (leading zeros aside) of a robot or index number in a key string:
#: 10**18 - 1 still fits a signed 64-bit integer; longer numbers are no robot or map of a run.
_MAX_DIGITS = len(str(MAX_NUMBER))  # 18


@dataclass(frozen=True, order=True)
class MapKey:
    """Identity of one local map: ``robot`` (1-based) and ``index`` (0-based, per robot).

    ``str(key)`` is ``"r<robot>:<index>"`` when both are integers (which
    :meth:`parse` reads back if they are non-negative and at most 18 digits).
    Keys are built and hashed on every lookup, so construction checks nothing;
    a key of anything else (``MapKey("1", "2")``, ``MapKey(True, 0)``) prints
    as its repr instead, never as the ``r1:2`` it is not equal to.

    Examples
    --------
    >>> k = MapKey(2, 7)
    >>> str(k)
    'r2:7'
    >>> MapKey.parse("r2:7") == k
    True
    >>> str(MapKey("2", "7")), MapKey("2", "7") == k
    ("MapKey(robot='2', index='7')", False)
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

    def __reduce__(self) -> tuple:
        # pickled as its two fields: the cached hash is this process's (a str field's hash
        # differs between processes: a key unpickled elsewhere missed every dict lookup)
        return (type(self), (self.robot, self.index))

    def __setstate__(self, state: Any) -> None:
        # pickles made before __reduce__ carry the writer's cached hash: drop it
        fields = state[0] if isinstance(state, tuple) else state
        for name in ("robot", "index"):
            object.__setattr__(self, name, fields[name])

    def __str__(self) -> str:
        robot, index = self.robot, self.index
        if (type(robot) is int or is_integer(robot)) and (type(index) is int or is_integer(index)):
            try:
                return f"r{robot}:{index}"
            except ValueError:  # an int beyond Python's int-to-str limit (4300 digits)
                pass
        return f"MapKey(robot={_field(robot)}, index={_field(index)})"

    @classmethod
    def parse(cls, text: str) -> "MapKey":
        """Parse ``"r2:7"`` (or ``"2:7"``) into ``MapKey(2, 7)``; ValueError otherwise.

        Raises
        ------
        ValueError
            ``text`` is not ``ROBOT:INDEX`` (ASCII digits), or the robot or the index has more
            than 18 digits, leading zeros aside (no run has that many robots or
            maps, and 18 digits fit a 64-bit integer); the message shows
            ``text`` (shortened to 60 characters) and says why.

        Examples
        --------
        >>> MapKey.parse(" r3 : 012 ")
        MapKey(robot=3, index=12)
        >>> MapKey.parse("r1:" + "9" * 19)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: not a map key: 'r1:9999999999999999999' (its index has 19 digits; ... at most 18, ...)
        """
        m = _KEY_RE.match(str(text))
        if not m:
            raise ValueError(f"not a map key: {_quoted(text)} (expected ROBOT:INDEX, e.g. r1:5)")
        numbers = []
        for name, digits in zip(("robot", "index"), m.groups()):
            digits = digits.lstrip("0") or "0"
            if len(digits) > _MAX_DIGITS:  # and int() of over 4300 digits raised Python's own ValueError
                raise ValueError(
                    f"not a map key: {_quoted(text)} (its {name} has {len(digits)} digits; a robot or index "
                    f"number has at most {_MAX_DIGITS}, so that it fits a 64-bit integer)"
                )
            numbers.append(int(digits))
        return cls(*numbers)


def _quoted(text: object) -> str:
    """``repr(text)`` for a message, shortened to 60 characters (a key string can be any length)."""
    shown = repr(text)
    return shown if len(shown) <= 60 else shown[:57] + "..."


def _field(value: object) -> str:
    """A key field for :meth:`MapKey.__str__`: its repr, shortened; never an exception for a huge int."""
    try:
        return _quoted(value)
    except ValueError:  # repr of an int beyond Python's int-to-str limit
        return f"<int of {value.bit_length()} bits>" if isinstance(value, int) else f"<{type(value).__name__}>"
