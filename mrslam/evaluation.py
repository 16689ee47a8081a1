"""Accuracy of a map against ground truth (the synthetic park has it): pure numpy.

Every graph of the manager has its own frame (its root map is the origin), so
each graph's estimate is first aligned to the truth by the rigid motion that
fits it best (least squares over its maps' positions, no scale: Kabsch /
Umeyama in 2-D), and the errors left are pooled: the absolute trajectory
error (ATE) of the maps' reference poses, as evo's ``ape`` reports it after
``--align``.

:func:`mrslam.replay` puts :func:`map_accuracy`'s numbers in its summary when
the data have ground truth (``map_error_rmse``, ``map_error_max``,
``map_heading_rmse``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Hashable, Mapping

import numpy as np

from .checks import finite_xyt, holds_bool, shown

__all__ = ["MapAccuracy", "align_se2", "map_accuracy"]


@dataclass(frozen=True)
class MapAccuracy:
    """Errors of estimated poses against the truth, after aligning each graph rigidly.

    Attributes
    ----------
    maps : int
        Poses compared.
    graphs : int
        Graphs aligned, each by its own rigid motion. A graph of one map is
        left out (its frame is arbitrary, and fitting it leaves no error to
        measure).
    rmse, max : float
        Root mean square and largest position error, metres.
    heading_rmse : float
        Root mean square heading error, radians (wrapped to [-pi, pi]).

    Examples
    --------
    >>> acc = map_accuracy({1: (0.0, 0.0, 0.0), 2: (4.0, 0.0, 0.0)}, {1: (1.0, 1.0, 0.0), 2: (5.0, 1.0, 0.0)})
    >>> acc.maps, acc.graphs, acc.rmse < 1e-12
    (2, 1, True)
    """

    maps: int
    graphs: int
    rmse: float
    max: float
    heading_rmse: float


def _positions(value: Any, name: str) -> np.ndarray:
    """``value`` as a float array of real numbers: text ("1") and bools are refused, as
    :func:`~mrslam.checks.finite_xyt` refuses them (``dtype=float`` converted both)."""
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):  # ragged nesting
        a = None
    if a is None or a.dtype.kind not in "iuf" or holds_bool(value):
        raise ValueError(f"align_se2: {name} must be an (n, 2) array of real numbers, got {shown(value)}")
    return a.astype(float)


def align_se2(estimated: Any, true: Any) -> tuple[float, np.ndarray]:
    """The rotation ``theta`` and translation ``t`` minimising ``sum |R(theta) p_i + t - q_i|^2``.

    Parameters
    ----------
    estimated, true : array_like, shape (n, 2)
        Matching positions p_i (estimate) and q_i (truth), n >= 1.

    Returns
    -------
    theta : float
        Radians; 0 for a single point (any rotation fits it).
    t : numpy.ndarray, shape (2,)

    Raises
    ------
    ValueError
        The arrays are not both (n, 2) with n >= 1, or hold a non-finite number, text or a bool.

    Examples
    --------
    >>> import math
    >>> p = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    >>> c, s = math.cos(0.3), math.sin(0.3)
    >>> q = p @ np.array([[c, s], [-s, c]]) + [5.0, -1.0]  # rotated by 0.3 rad, then moved
    >>> theta, t = align_se2(p, q)
    >>> round(theta, 12), t.round(12).tolist()
    (0.3, [5.0, -1.0])
    """
    p, q = _positions(estimated, "estimated"), _positions(true, "true")
    if p.ndim != 2 or p.shape[1:] != (2,) or p.shape != q.shape or len(p) == 0:
        raise ValueError(f"align_se2: expected two (n, 2) arrays with n >= 1, got shapes {p.shape} and {q.shape}")
    if not (np.isfinite(p).all() and np.isfinite(q).all()):
        raise ValueError("align_se2: the positions must be finite")
    pc, qc = p.mean(axis=0), q.mean(axis=0)
    a, b = p - pc, q - qc
    # the best rotation maximises sum q_i . R p_i = cos(theta) * (a.b) + sin(theta) * (a x b)
    dot = float(np.sum(a * b))
    cross = float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    theta = math.atan2(cross, dot) if (dot or cross) else 0.0
    c, s = math.cos(theta), math.sin(theta)
    t = qc - np.array([c * pc[0] - s * pc[1], s * pc[0] + c * pc[1]])
    return theta, t


def map_accuracy(
    poses: Mapping[Any, Any],
    truth: Mapping[Any, Any],
    graph_of: Mapping[Any, Any] | None = None,
) -> MapAccuracy:
    """Position and heading errors of ``poses`` against ``truth``, each graph aligned on its own.

    Parameters
    ----------
    poses : mapping key -> (x, y, theta)
        Estimates, each in its graph's frame (a gtsam ``Pose2`` too).
    truth : mapping key -> (x, y, theta)
        True poses in one world frame; only keys in both are compared.
    graph_of : mapping key -> graph, optional
        Which graph (frame) each pose is in; all in one when omitted.

    Returns
    -------
    MapAccuracy

    Raises
    ------
    ValueError
        No graph has two poses with true poses to compare (a single map's
        frame fits it exactly), or a compared pose (a key of both ``poses``
        and ``truth``; the others are not read) is not three finite numbers
        on either side, or has no graph in ``graph_of``.

    Examples
    --------
    >>> truth = {"a": (0.0, 0.0, 0.0), "b": (10.0, 0.0, 0.0), "c": (10.0, 10.0, 1.5)}
    >>> seen = {"a": (1.0, 1.0, 0.0), "b": (11.0, 1.0, 0.0), "c": (11.0, 11.4, 1.5)}  # moved by (1, 1); c 0.4 off
    >>> acc = map_accuracy(seen, truth)
    >>> acc.maps, acc.graphs, round(acc.max, 2), acc.heading_rmse < 0.02
    (3, 1, 0.24, True)
    """
    if not any(k in truth for k in poses):
        raise ValueError("map_accuracy: no pose has a true pose to compare with")
    fits = _graph_fits(poses, truth, graph_of, "map_accuracy")
    if not fits:
        raise ValueError("map_accuracy: no graph has two poses with true poses (one map's frame fits it exactly)")
    squared, worst, heading = 0.0, 0.0, 0.0
    for _, est, tru, theta, t in fits:
        c, s = math.cos(theta), math.sin(theta)
        moved = est[:, :2] @ np.array([[c, s], [-s, c]]) + t
        err = np.hypot(*(moved - tru[:, :2]).T)
        dth = np.angle(np.exp(1j * (est[:, 2] + theta - tru[:, 2])))
        squared += float(np.sum(err**2))
        worst = max(worst, float(err.max()))
        heading += float(np.sum(dth**2))
    n = sum(len(members) for members, *_ in fits)
    return MapAccuracy(maps=n, graphs=len(fits), rmse=math.sqrt(squared / n), max=worst,
                       heading_rmse=math.sqrt(heading / n))



def _graph_fits(
    poses: Mapping[Any, Any],
    truth: Mapping[Any, Any],
    graph_of: Mapping[Any, Any] | None,
    where: str,
    truth_label: str = "the pose",
) -> list[tuple[list, np.ndarray, np.ndarray, float, np.ndarray]]:
    """Each graph's rigid fit to the truth, as :func:`map_accuracy` and
    :func:`mrslam.viz.scene.truth_overlay` take it: ``(keys, estimated (n, 3), true (n, 3),
    theta, t)`` per graph holding two or more maps with a true pose (one map's frame fits
    it exactly), ``R(theta) p + t`` the best fit of the estimated positions to the true ones.

    Every compared pose (a key of both ``poses`` and ``truth``) is read and checked, also
    those of graphs left out: ValueError (``WHERE: ...``) for a pose that is not three finite
    numbers (``truth_label`` names the true one) or has no graph in ``graph_of``.
    """
    groups: dict[Hashable, list[Hashable]] = {}
    est_of, true_of = {}, {}
    for k in poses:
        if k not in truth:
            continue
        if graph_of is not None and k not in graph_of:
            raise ValueError(f"{where}: pose {k} has no graph in graph_of")
        groups.setdefault(graph_of[k] if graph_of is not None else None, []).append(k)
        est_of[k] = finite_xyt(poses[k], f"{where}: the pose of {k}")
        true_of[k] = finite_xyt(truth[k], f"{where}: {truth_label} of {k}")
    fits = []
    for members in groups.values():
        if len(members) < 2:
            continue
        est = np.array([est_of[k] for k in members])
        tru = np.array([true_of[k] for k in members])
        theta, t = align_se2(est[:, :2], tru[:, :2])
        fits.append((members, est, tru, theta, t))
    return fits
