"""The pose graph in g2o's text format (``VERTEX_SE2`` / ``EDGE_SE2``), for other tools.

g2o's 2-D format is what g2o, gtsam (``gtsam.readG2o``), SE-Sync and most
pose-graph tools read. A vertex is ``VERTEX_SE2 id x y theta``; an edge
``EDGE_SE2 i j x y theta I11 I12 I13 I22 I23 I33``: the measured pose of j in
i's frame and the upper triangle of its information matrix (the inverse
covariance), in the tangent order (x, y, theta) that gtsam's Pose2 uses too.
Numbers are written as Python's shortest round-trip text, so a file read back
gives the same floats (gtsam's own ``writeG2o`` keeps 6 significant digits:
1 mm on a coordinate of 1 km).

Ids are integers: a map key ``r<robot>:<index>`` is ``robot * 1,000,000 + index``
(:func:`vertex_id`). Priors (a graph's anchor) have no g2o form and are left
out, as ``gtsam.writeG2o`` leaves them out; the manager's export names each graph's
root on a ``FIX`` line instead (g2o's way to fix a gauge), after the edges.
Pure numpy; the manager's ``export_g2o`` gathers what it writes.
"""

from __future__ import annotations

import os
from typing import Any, Iterable, Mapping

import numpy as np

from ..checks import finite_xyt, is_integer
from ..staging import write_replacing
from .factors import check_covariance

__all__ = ["MAX_INDEX", "MAX_ROBOT", "vertex_id", "write_g2o"]

#: Map indices below this fit the ``robot * 1,000,000 + index`` ids (a robot's run has far fewer maps).
MAX_INDEX = 1_000_000
#: Robots up to this keep the ids within a signed 64-bit integer, as g2o readers (gtsam's) parse them.
MAX_ROBOT = (2**63 - 1) // MAX_INDEX - 1


def vertex_id(key: Any) -> int:
    """The g2o vertex id of a map key: ``robot * 1,000,000 + index``.

    Examples
    --------
    >>> from mrslam.keys import MapKey
    >>> vertex_id(MapKey(3, 17))
    3000017
    """
    robot, index = getattr(key, "robot", None), getattr(key, "index", None)
    if not (is_integer(robot) and is_integer(index)) or not 0 <= robot <= MAX_ROBOT or not 0 <= index < MAX_INDEX:
        raise ValueError(
            f"g2o: key {key!r} has no vertex id (a robot in [0, {MAX_ROBOT:,}] and an index in "
            f"[0, {MAX_INDEX:,}) needed: the id must fit in 64 bits)"
        )
    return int(robot) * MAX_INDEX + int(index)


def write_g2o(
    path: str | os.PathLike,
    poses: Mapping[Any, Any],
    edges: Iterable[tuple[Any, Any, Any, Any]],
    fixed: Iterable[Any] = (),
) -> tuple[int, int]:
    """Write vertices ``poses`` and ``edges`` to a g2o file; returns ``(vertices, edges)`` written.

    Parameters
    ----------
    path : path-like
        The file (replaced).
    poses : mapping key -> (x, y, theta)
        Vertex estimates; keys as :func:`vertex_id` takes them.
    edges : iterable of (a, b, measured, covariance)
        ``measured`` (x, y, theta) of b in a's frame, ``covariance`` 3x3 symmetric
        positive definite; both ends must be vertices.
    fixed : iterable of keys, optional
        Vertices a reader should hold fixed (one per graph: its gauge), written
        as one ``FIX`` line after the edges (``gtsam.readG2o`` drops the edges
        that follow a ``FIX`` line: measured with gtsam 4.3; after them it reads
        the file as without it).

    Raises
    ------
    TypeError
        ``path`` is not a file name (an int would be taken for a file descriptor).
    ValueError
        A key without a vertex id, an edge end or a fixed key that is no vertex, a non-finite
        number, or a covariance that is not symmetric positive definite; nothing
        is written then.
    OSError
        The file cannot be written (naming it); an earlier file at ``path`` is
        then left as it was (the text goes to a hidden file beside it first).

    Examples
    --------
    >>> import os, tempfile
    >>> from mrslam.keys import MapKey
    >>> a, b = MapKey(1, 0), MapKey(1, 1)
    >>> path = os.path.join(tempfile.mkdtemp(), "tiny.g2o")
    >>> write_g2o(path, {a: (0, 0, 0), b: (1, 0, 0)}, [(a, b, (1, 0, 0), np.diag([0.25, 0.25, 0.01]))])
    (2, 1)
    >>> print(open(path).read(), end="")
    VERTEX_SE2 1000000 0 0 0
    VERTEX_SE2 1000001 1 0 0
    EDGE_SE2 1000000 1000001 1 0 0 4 0 0 4 0 100
    """
    if not isinstance(path, (str, bytes, os.PathLike)):  # open(3) would write to file descriptor 3
        raise TypeError(f"g2o: path must be a file name (str or path-like), got {type(path).__name__} {path!r}")
    lines = []
    for key, pose in poses.items():
        x, y, th = finite_xyt(pose, f"g2o: the pose of {key}")
        lines.append(f"VERTEX_SE2 {vertex_id(key)} {_num(x)} {_num(y)} {_num(th)}")
    vertices = len(lines)
    count = 0
    for a, b, measured, covariance in edges:
        for end in (a, b):
            if end not in poses:
                raise ValueError(f"g2o: edge {a}–{b}: {end} is no vertex")
        if a == b:
            raise ValueError(f"g2o: edge {a}–{b} is a self-loop (a factor needs two poses)")
        z = finite_xyt(measured, f"g2o: the measurement of edge {a}–{b}")
        info = _information(covariance, f"edge {a}–{b}")
        upper = (info[0, 0], info[0, 1], info[0, 2], info[1, 1], info[1, 2], info[2, 2])
        lines.append(
            f"EDGE_SE2 {vertex_id(a)} {vertex_id(b)} {' '.join(_num(v) for v in z)} {' '.join(_num(v) for v in upper)}"
        )
        count += 1
    fix = []
    for key in fixed:
        if key not in poses:
            raise ValueError(f"g2o: fixed {key} is no vertex")
        fix.append(str(vertex_id(key)))
    if fix:
        lines.append("FIX " + " ".join(fix))
    # whole or not at all: a write that fails part-way leaves an earlier file as it was
    write_replacing(path, "\n".join(lines) + ("\n" if lines else ""), encoding="ascii", suffix=".g2o")
    return vertices, count


def _information(covariance: Any, what: str) -> np.ndarray:
    c = check_covariance(covariance, (3, 3), f"g2o: {what}: the covariance")  # the factors' own rule
    info = np.linalg.inv(c)
    return 0.5 * (info + info.T)


def _num(v: float) -> str:
    """Shortest text that reads back as the same float (``repr``), ints without ``.0``."""
    v = float(v)  # a numpy scalar's repr is "np.float64(...)"
    if v == 0.0:
        return "0"  # also -0.0
    if v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    return repr(v)  # finite: checked by the callers
