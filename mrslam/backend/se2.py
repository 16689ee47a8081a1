"""Small SE(2) helpers in numpy, in gtsam's Pose2 conventions.

A pose is an array ``(x, y, theta)``. Perturbations are on the right, as in
gtsam: ``T ⊕ δ = T · Exp(δ)`` with ``δ = (vx, vy, omega)``, so covariances
here mean the same thing as gtsam's Pose2 covariances. Used by the pure
alignment code; the gtsam adapter converts to and from ``gtsam.Pose2``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rot", "wrap_angle", "compose", "inverse", "transform_points", "expmap", "world_covariance"]


def wrap_angle(theta: float) -> float:
    """Angle wrapped to (-pi, pi].

    Examples
    --------
    >>> round(wrap_angle(3 * np.pi), 6)
    3.141593
    """
    out = float(np.pi - np.mod(np.pi - theta, 2.0 * np.pi))
    return np.pi if out <= -np.pi else out  # just above pi, the mod rounds to 2 pi: -pi


def rot(theta: float) -> np.ndarray:
    """2x2 rotation matrix.

    Examples
    --------
    >>> rot(np.pi / 2).round(6).tolist()
    [[0.0, -1.0], [1.0, 0.0]]
    """
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a · b`` for poses ``(x, y, theta)``.

    Examples
    --------
    >>> compose(np.array([1.0, 0, np.pi / 2]), np.array([1.0, 0, 0])).round(6).tolist()
    [1.0, 1.0, 1.570796]
    """
    t = a[:2] + rot(a[2]) @ b[:2]
    return np.array([t[0], t[1], wrap_angle(a[2] + b[2])])


def inverse(a: np.ndarray) -> np.ndarray:
    """``a⁻¹``.

    Examples
    --------
    >>> a = np.array([1.0, 2.0, 0.3])
    >>> compose(a, inverse(a)).round(12).tolist()
    [0.0, 0.0, 0.0]
    """
    t = -rot(a[2]).T @ a[:2]
    return np.array([t[0], t[1], wrap_angle(-a[2])])


def transform_points(a: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (k, 2) given in frame ``a`` expressed in ``a``'s parent frame.

    Examples
    --------
    >>> transform_points(np.array([1.0, 0, np.pi / 2]), [[1.0, 0.0]]).round(6).tolist()
    [[1.0, 1.0]]
    """
    return np.asarray(points, float) @ rot(a[2]).T + a[:2]


def expmap(delta: np.ndarray) -> np.ndarray:
    """Exponential map of SE(2) (gtsam ``Pose2.Expmap``).

    Examples
    --------
    >>> expmap(np.array([np.pi / 2, 0.0, np.pi / 2])).round(6).tolist()  # a quarter circle of radius 1
    [1.0, 1.0, 1.570796]
    """
    vx, vy, w = (float(v) for v in delta)
    if abs(w) < 1e-10:
        return np.array([vx, vy, w])
    s, omc = np.sin(w), 2.0 * np.sin(w / 2.0) ** 2  # 1 - cos w, without its cancellation near 0
    V = np.array([[s, -omc], [omc, s]]) / w
    t = V @ np.array([vx, vy])
    return np.array([t[0], t[1], wrap_angle(w)])


def world_covariance(theta: float, covariance: np.ndarray) -> np.ndarray:
    """A pose covariance with x, y along the axes of the frame the pose is given in
    (a graph's, the world's) instead of along the pose's own heading.

    gtsam's (and this module's) Pose2 covariance is of the right perturbation:
    its x, y are along the pose's heading ``theta``. To first order the position
    moves by ``rot(theta) @ (vx, vy)``, so the covariance is ``J C J^T`` with
    ``J = diag(rot(theta), 1)``: the position block rotates, the heading's variance
    stays, and the position-heading covariances rotate as a vector (their norm stays).

    Examples
    --------
    >>> cov = world_covariance(np.pi / 2, np.diag([100.0, 1.0, 0.01]))  # 10 m sd along a heading of +y
    >>> np.sqrt(np.diag(cov)).round(6).tolist()
    [1.0, 10.0, 0.1]
    """
    J = np.eye(3)
    J[:2, :2] = rot(theta)
    cov = np.asarray(covariance, dtype=float)
    return J @ cov @ J.T
