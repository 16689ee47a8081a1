"""Planar rigid transforms on plain arrays, for the data sets.

The data-set layer stays free of gtsam (gtsam is touched only where factor
graphs are solved, :mod:`mrslam.localmap`), so the little SE(2) algebra it
needs lives here. Conventions match ``gtsam.Pose2``: a pose is
``(x, y, theta)`` with ``theta`` in ``(-pi, pi]``; ``compose(aTb, bTc) = aTc``; ``expmap`` is the Pose2
exponential, so ``compose(T, expmap(xi))`` perturbs ``T`` in its own frame,
which is how gtsam's ``BetweenFactorPose2`` reads its noise.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["wrap_angle", "compose", "between", "expmap", "logmap", "dead_reckon", "transform_from"]


def wrap_angle(theta: npt.ArrayLike) -> np.ndarray:
    """Wrap angles to ``(-pi, pi]``: a half turn is ``+pi``, as ``gtsam.Pose2`` gives it
    (``Pose2(0, 0, pi/2).compose(Pose2(0, 0, pi/2)).theta()`` is ``+pi``) and as
    :func:`mrslam.backend.se2.wrap_angle` does.

    Every other angle gets the same bits as ``(theta + pi) % (2 pi) - pi``
    (the ``[-pi, pi)`` wrap this module used before): only ``-pi`` becomes ``+pi``.

    Examples
    --------
    >>> round(float(wrap_angle(3 * np.pi / 2)), 6)
    -1.570796
    >>> float(wrap_angle(-np.pi)), float(wrap_angle(np.pi)), float(wrap_angle(3 * np.pi))
    (3.141592653589793, 3.141592653589793, 3.141592653589793)
    """
    w = (np.asarray(theta, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)[()]  # [()]: a scalar for a scalar, as before


def compose(a: npt.ArrayLike, b: npt.ArrayLike) -> np.ndarray:
    """``a * b`` for poses ``(..., 3)``: the pose of c in a, given aTb and bTc.

    Examples
    --------
    >>> compose([1.0, 0.0, np.pi / 2], [1.0, 0.0, 0.0]).round(6).tolist()
    [1.0, 1.0, 1.570796]
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack([x, y, wrap_angle(a[..., 2] + b[..., 2])], axis=-1)


def between(a: npt.ArrayLike, b: npt.ArrayLike) -> np.ndarray:
    """``a^-1 * b``: the pose of b in the frame of a (``aTb`` from ``wTa``, ``wTb``).

    Examples
    --------
    >>> between([1.0, 1.0, np.pi / 2], [1.0, 2.0, np.pi / 2]).round(6).tolist()
    [1.0, 0.0, 0.0]
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[..., 2] - a[..., 2])], axis=-1)


def transform_from(pose: npt.ArrayLike, points: npt.ArrayLike) -> np.ndarray:
    """Points ``(..., 2)`` given in the frame of ``pose`` expressed in the outer frame.

    Examples
    --------
    >>> transform_from([1.0, 0.0, np.pi / 2], [[2.0, 0.0]]).round(6).tolist()
    [[1.0, 2.0]]
    """
    pose = np.asarray(pose, dtype=float)
    p = np.asarray(points, dtype=float)
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    c, s = np.asarray(c)[..., None], np.asarray(s)[..., None]
    x = pose[..., 0, None] + c * p[..., 0:1] - s * p[..., 1:2]
    y = pose[..., 1, None] + s * p[..., 0:1] + c * p[..., 1:2]
    return np.concatenate([x, y], axis=-1)


def expmap(xi: npt.ArrayLike) -> np.ndarray:
    """Pose2 exponential of tangent vectors ``(..., 3)`` ordered ``(vx, vy, omega)``.

    Examples
    --------
    >>> expmap([1.0, 0.0, 0.0]).tolist()
    [1.0, 0.0, 0.0]
    >>> np.allclose(logmap(expmap([0.3, -0.2, 0.5])), [0.3, -0.2, 0.5])
    True
    """
    xi = np.asarray(xi, dtype=float)
    w = xi[..., 2]
    small = np.abs(w) < 1e-9
    ws = np.where(small, 1.0, w)
    a = np.where(small, 1.0 - w**2 / 6.0, np.sin(ws) / ws)  # sin(w)/w
    b = np.where(small, w / 2.0, 2.0 * np.sin(ws / 2.0) ** 2 / ws)  # (1-cos w)/w, without its cancellation
    x = a * xi[..., 0] - b * xi[..., 1]
    y = b * xi[..., 0] + a * xi[..., 1]
    return np.stack([x, y, wrap_angle(w)], axis=-1)


def logmap(pose: npt.ArrayLike) -> np.ndarray:
    """Pose2 logarithm (inverse of :func:`expmap` for ``|theta| < pi``).

    Examples
    --------
    >>> logmap([0.0, 0.0, 0.25]).tolist()
    [0.0, 0.0, 0.25]
    """
    p = np.asarray(pose, dtype=float)
    w = wrap_angle(p[..., 2])
    small = np.abs(w) < 1e-9
    ws = np.where(small, 1.0, w)
    a = np.where(small, 1.0 - w**2 / 6.0, np.sin(ws) / ws)
    b = np.where(small, w / 2.0, 2.0 * np.sin(ws / 2.0) ** 2 / ws)  # as in expmap
    det = a * a + b * b
    vx = (a * p[..., 0] + b * p[..., 1]) / det
    vy = (-b * p[..., 0] + a * p[..., 1]) / det
    return np.stack([vx, vy, w], axis=-1)


def dead_reckon(steps: npt.ArrayLike, start: npt.ArrayLike = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Chain relative poses ``(n, 3)`` from ``start``: returns ``(n + 1, 3)`` absolute poses.

    Exact (not an approximation): headings are cumulative sums, and each
    translation is rotated by the heading of the pose it starts from.

    Examples
    --------
    >>> dead_reckon([[1.0, 0.0, np.pi / 2], [1.0, 0.0, 0.0]]).round(6).tolist()
    [[0.0, 0.0, 0.0], [1.0, 0.0, 1.570796], [1.0, 1.0, 1.570796]]
    """
    steps = np.asarray(steps, dtype=float).reshape(-1, 3)
    start = np.asarray(start, dtype=float)
    theta = start[2] + np.concatenate([[0.0], np.cumsum(steps[:, 2])])
    c, s = np.cos(theta[:-1]), np.sin(theta[:-1])
    dx = c * steps[:, 0] - s * steps[:, 1]
    dy = s * steps[:, 0] + c * steps[:, 1]
    x = start[0] + np.concatenate([[0.0], np.cumsum(dx)])
    y = start[1] + np.concatenate([[0.0], np.cumsum(dy)])
    return np.stack([x, y, wrap_angle(theta)], axis=-1)
