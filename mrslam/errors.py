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
    "IncompleteUpdateError",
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
    """A configuration file or value is malformed (unknown key, wrong type, bad value).

    Examples
    --------
    >>> from mrslam.config import config_from_dict
    >>> try:
    ...     config_from_dict({"fusion": {"confidence": 1.5}})
    ... except ValueError as e:  # a ConfigError is a ValueError too
    ...     print(type(e).__name__, "-", e)
    ConfigError - <dict> [fusion]: confidence: must be in (0, 1), got 1.5
    """


class DataError(MrslamError, ValueError):
    """A data file is malformed; the message names the file and the line.

    Examples
    --------
    >>> from mrslam.datasets.victoria import read_dataset
    >>> read_dataset("no/such/victoria_park.txt")
    Traceback (most recent call last):
    ...
    mrslam.errors.DataError: no/such/victoria_park.txt: cannot read data file: No such file or directory
    """


class GraphError(MrslamError, ValueError):
    """An operation on the map graph / cycle basis is invalid (the state is unchanged).

    Examples
    --------
    >>> from mrslam.mcb import CycleBasis
    >>> basis = CycleBasis()
    >>> basis.add_node("a")
    >>> basis.add_edge("a", "a", 1.0)
    Traceback (most recent call last):
    ...
    mrslam.errors.GraphError: add_edge: self-loop at 'a'
    >>> basis.nodes()  # unchanged
    ['a']
    """


class UnknownKeyError(MrslamError, KeyError):
    """A node key is not in the graph.

    Examples
    --------
    >>> from mrslam.mcb import CycleBasis
    >>> try:
    ...     CycleBasis().root("r9:0")
    ... except KeyError as e:  # str() is the message, without KeyError's quotes
    ...     print(type(e).__name__, "-", e)
    UnknownKeyError - unknown node 'r9:0'
    """

    def __str__(self) -> str:  # KeyError quotes its argument; keep the message readable
        return str(self.args[0]) if self.args else ""


class IncompleteUpdateError(MrslamError, RuntimeError):
    """A :class:`~mrslam.mcb.CycleBasis` update stopped part-way (Ctrl-C, a timeout's exception):
    the basis is inconsistent and refuses every later call.

    Restore a ``copy()`` taken before the update (the manager does so itself), or rebuild it.

    Examples
    --------
    >>> from mrslam.mcb import CycleBasis
    >>> b = CycleBasis(); b.add_node(0); b.add_node(1, parent=0, weight=1.0)
    >>> b._broken = "add_edge(0, 1) stopped part-way (KeyboardInterrupt)"  # what an interrupt leaves
    >>> b.weight()
    Traceback (most recent call last):
    ...
    mrslam.errors.IncompleteUpdateError: CycleBasis.weight: add_edge(0, 1) stopped part-way (KeyboardInterrupt), so the basis is inconsistent; restore a copy() taken before the update, or rebuild it
    """


class SubmitError(MrslamError, ValueError):
    """A local map submitted to the manager is invalid (the manager is unchanged).

    Examples
    --------
    >>> from mrslam import MapManager, default_config
    >>> from mrslam.datasets import synthetic_park
    >>> from mrslam.localmap import build_local_maps
    >>> first = build_local_maps(synthetic_park(robots=1, distance=45.0).runs[0], keep_remainder=False)[0]
    >>> manager = MapManager(default_config("synthetic"))
    >>> _ = manager.submit(first)
    >>> manager.submit(first)
    Traceback (most recent call last):
    ...
    mrslam.errors.SubmitError: local map r1:0: repeated index 0, expected index 1 of robot 1
    >>> manager.submissions
    1
    """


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
