"""The mrslam exception hierarchy.

Every error mrslam raises on purpose is a :class:`MrslamError` (or, where the
API promises one, a standard ``KeyError``/``ValueError``; the subclasses below
inherit from both so either ``except`` works). The CLI maps each of them to a
one-line message and exit code 2.
"""

from __future__ import annotations

__all__ = [
    "MrslamError",
    "ConfigError",
    "DataError",
    "GraphError",
    "UnknownKeyError",
    "SubmitError",
]


class MrslamError(Exception):
    """Base class of every error mrslam raises on purpose.

    Examples
    --------
    >>> from mrslam.mcb import CycleBasis
    >>> try:
    ...     CycleBasis().add_edge("a", "b", 1.0)
    ... except MrslamError as e:  # also a KeyError: "unknown node 'a'"
    ...     print(type(e).__name__, isinstance(e, KeyError))
    UnknownKeyError True
    """


class ConfigError(MrslamError, ValueError):
    """A configuration file or value is malformed (unknown key, wrong type, bad value)."""


class DataError(MrslamError, ValueError):
    """A data file is malformed; the message names the file and the line."""


class GraphError(MrslamError, ValueError):
    """An operation on the map graph / cycle basis is invalid (the state is unchanged)."""


class UnknownKeyError(MrslamError, KeyError):
    """A node key is not in the graph."""

    def __str__(self) -> str:  # KeyError quotes its argument; keep the message readable
        return str(self.args[0]) if self.args else ""


class SubmitError(MrslamError, ValueError):
    """A local map submitted to the manager is invalid (the manager is unchanged)."""


def first_paragraph(exc: BaseException) -> str:
    """The message up to its first blank line, on one line (gtsam appends a page of advice).

    Examples
    --------
    >>> first_paragraph(RuntimeError("\\nIndeterminate system\\nnear x7.\\n\\nThrown when ..."))
    'Indeterminate system near x7.'
    """
    text = str(exc).strip()
    return " ".join(text.split("\n\n")[0].split()) or type(exc).__name__


def one_line(exc: BaseException) -> str:
    """The whole message on one line (a missing file's name added when the message lacks it).

    Examples
    --------
    >>> one_line(ValueError("bad\\n  value"))
    'bad value'
    """
    text = str(exc) or type(exc).__name__
    if isinstance(exc, FileNotFoundError) and exc.filename and str(exc.filename) not in text:
        text = f"{text}: {exc.filename}"
    return " ".join(text.split())
