"""Weighted least-squares alignment of the trees two local maps share.

Given the same trees seen in map A (``p_a``, covariances ``Σ_a``) and map B
(``p_b``, ``Σ_b``), :func:`align_trees` estimates the pose ``aTb`` of B's
reference in A's by weighted least squares on the residuals

    r_i = p_a,i − (R p_b,i + t),     weights W_i = (Σ_a,i + R Σ_b,i Rᵀ)⁻¹,

starting from a closed-form weighted Kabsch solution and refining with a few
Gauss–Newton steps. Each step re-evaluates the weights at the current
rotation but holds them fixed (it does not differentiate them), so the result
is a fixed point of that iteration, not the exact minimiser of
``Σ_i r_iᵀ W_i(θ) r_i``: the two coincide when the tree covariances of B are
isotropic (``R Σ_b Rᵀ = Σ_b``) and otherwise differ by a small fraction of the
result's standard deviation (on synthetic-park map pairs: median 0.006 σ,
90th percentile 0.03 σ, the worst of 158 pairs 0.45 σ, with 3 trees). Its
covariance is ``(Jᵀ W J)⁻¹`` in gtsam's right tangent convention
(``aTb · Exp(δ)``), ready to become a ``BetweenFactorPose2``. This is the
measurement of a map fusion (paper section IV: "high degree of
overlapping"). Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..checks import is_finite_real, is_integer, real_array, shown
from .factors import check_conditioning, well_conditioned
from .se2 import expmap, rot, wrap_angle

__all__ = ["Alignment", "align_trees"]


@dataclass(frozen=True, eq=False)
class Alignment:
    """Result of :func:`align_trees`.

    Attributes
    ----------
    pose : numpy.ndarray, shape (3,)
        ``aTb`` as ``(x, y, theta)``.
    covariance : numpy.ndarray, shape (3, 3)
        Covariance of ``pose`` (right tangent, order x, y, theta).
    chi2 : float
        Weighted squared residual at the solution (≈ χ² with 2k − 3 dof).
    count : int
        Number of trees used.
    iterations : int
        Gauss–Newton iterations run.

    Examples
    --------
    >>> from mrslam.backend.se2 import rot
    >>> pb = np.array([[1.0, 0.0], [0.0, 2.0], [3.0, 1.0], [2.0, -2.0]])  # four trees in B
    >>> pa = pb @ rot(0.5).T + [2.0, -1.0]  # the same trees seen from A
    >>> cov = np.tile(np.eye(2) * 0.01, (4, 1, 1))  # 10 cm standard deviation each
    >>> a = align_trees(pa, cov, pb, cov)
    >>> a.pose.round(6).tolist(), a.count, 2 * a.count - 3  # aTb, trees used, chi2 dof
    ([2.0, -1.0, 0.5], 4, 5)
    >>> np.sqrt(np.diag(a.covariance)).round(3).tolist()  # sigma of x, y, theta
    [0.071, 0.091, 0.038]
    """

    pose: np.ndarray
    covariance: np.ndarray
    chi2: float
    count: int
    iterations: int


def _kabsch(pa: np.ndarray, pb: np.ndarray, w: np.ndarray) -> np.ndarray:
    ca = (w[:, None] * pa).sum(0) / w.sum()
    cb = (w[:, None] * pb).sum(0) / w.sum()
    qa, qb = pa - ca, pb - cb
    # 2-D Kabsch: the angle maximising Σ w (qa · R qb)
    s = np.sum(w * (qb[:, 0] * qa[:, 1] - qb[:, 1] * qa[:, 0]))
    c = np.sum(w * (qb[:, 0] * qa[:, 0] + qb[:, 1] * qa[:, 1]))
    theta = np.arctan2(s, c)
    t = ca - rot(theta) @ cb
    return np.array([t[0], t[1], theta])


def _normal_equations(pose, pa, ca, pb, cb):
    R = rot(pose[2])
    pred = pb @ R.T + pose[:2]
    r = pa - pred  # (k, 2)
    S = ca + R @ cb @ R.T  # (k, 2, 2), broadcasting over k
    W = np.linalg.inv(S)
    # d r / d δ for T·Exp(δ): [-R, -R (-p_y, p_x)]
    J = np.empty((len(pa), 2, 3))
    J[:, :, :2] = -R
    perp = np.stack([-pb[:, 1], pb[:, 0]], axis=1)
    J[:, :, 2] = -(perp @ R.T)
    H = np.einsum("kia,kij,kjb->ab", J, W, J)
    g = np.einsum("kia,kij,kj->a", J, W, r)
    chi2 = float(np.einsum("ki,kij,kj->", r, W, r))
    return H, g, chi2


def align_trees(
    points_a: np.ndarray,
    cov_a: np.ndarray,
    points_b: np.ndarray,
    cov_b: np.ndarray,
    *,
    max_iterations: int = 10,
    tolerance: float = 1e-10,
) -> Alignment:
    """Align map B's trees onto map A's: the pose ``aTb`` and its covariance.

    Parameters
    ----------
    points_a, points_b : numpy.ndarray, shape (k, 2)
        The same k trees (row i is the same tree) in A's and B's frames.
    cov_a, cov_b : numpy.ndarray, shape (k, 2, 2)
        Their marginal covariances: symmetric positive definite and well
        conditioned (:func:`mrslam.backend.factors.well_conditioned`).
    max_iterations : int
        Gauss–Newton iterations after the closed-form start.
    tolerance : float
        Stop when the step's squared norm is below this.

    Returns
    -------
    Alignment

    Raises
    ------
    ValueError
        Fewer than 2 trees, mismatched shapes, non-finite input, a covariance
        that is not symmetric positive definite and well conditioned (naming
        it, e.g. ``cov_b[3]``), or a degenerate configuration that does not
        fix the pose (all trees at one point in either map's frame, or
        normal equations that are singular). The manager counts any of
        these as a failed alignment.

    Examples
    --------
    >>> from mrslam.backend.se2 import rot
    >>> pb = np.array([[1.0, 0.0], [0.0, 2.0], [3.0, 1.0]])
    >>> aTb = np.array([2.0, -1.0, 0.5])
    >>> pa = pb @ rot(0.5).T + aTb[:2]
    >>> cov = np.tile(np.eye(2) * 0.01, (3, 1, 1))
    >>> res = align_trees(pa, cov, pb, cov)
    >>> np.allclose(res.pose, aTb)
    True

    Notes
    -----
    O(k) per iteration. The weights depend on the rotation and are
    recomputed at every step, but each Gauss–Newton step treats them as
    constants: the iteration converges to where the weighted residuals'
    gradient with the weights frozen vanishes, close to (not exactly at)
    the minimum of the weighted squared residuals (see the module docstring).
    """
    # text, bools and complex numbers were read as numbers (dtype=float), 10**400 an OverflowError
    pa, ca, pb, cb = (real_array(v, f"align_trees: {name}") for v, name in (
        (points_a, "points_a"), (cov_a, "cov_a"), (points_b, "points_b"), (cov_b, "cov_b")))
    if not is_integer(max_iterations) or max_iterations < 0:  # -1 ran no iteration, 2.5 failed inside
        raise ValueError(f"align_trees: max_iterations must be an integer >= 0, got {shown(max_iterations)}")
    if not is_finite_real(tolerance) or tolerance < 0:
        raise ValueError(f"align_trees: tolerance must be a finite number >= 0, got {shown(tolerance)}")
    k = len(pa)
    if pa.shape != (k, 2) or pb.shape != (k, 2) or ca.shape != (k, 2, 2) or cb.shape != (k, 2, 2):
        raise ValueError(
            "align_trees: expected points (k, 2) and covariances (k, 2, 2) for both maps, got "
            f"{pa.shape}, {ca.shape}, {pb.shape}, {cb.shape}"
        )
    if k < 2:
        raise ValueError(f"align_trees: need at least 2 shared trees, got {k}")
    if not all(np.isfinite(x).all() for x in (pa, pb, ca, cb)):
        raise ValueError("align_trees: non-finite tree positions or covariances")
    for name, c in (("cov_a", ca), ("cov_b", cb)):
        bad = np.flatnonzero(~well_conditioned(c))
        for i in bad:  # check_conditioning says what is wrong with it
            check_conditioning(c[i], (2, 2), f"align_trees: {name}[{i}]")
        if len(bad):  # the vectorised test refused one the scalar test passes (at its tolerance's edge)
            raise ValueError(f"align_trees: {name}[{bad[0]}] is not a well-conditioned covariance: {c[bad[0]]}")
    for name, p in (("A", pa), ("B", pb)):
        if not np.ptp(p, axis=0).any():
            raise ValueError(
                f"align_trees: degenerate geometry: the {k} trees are all at one point {p[0].tolist()} "
                f"in map {name}'s frame, which does not fix the rotation"
            )
    w = 1.0 / (np.trace(ca, axis1=1, axis2=2) + np.trace(cb, axis1=1, axis2=2))
    pose = _kabsch(pa, pb, w)
    it = 0
    try:
        for it in range(1, max_iterations + 1):
            H, g, _ = _normal_equations(pose, pa, ca, pb, cb)
            delta = -np.linalg.solve(H, g)
            step = expmap(delta)
            R = rot(pose[2])
            pose = np.array([*(pose[:2] + R @ step[:2]), wrap_angle(pose[2] + step[2])])
            if float(delta @ delta) < tolerance:
                break
        H, _, chi2 = _normal_equations(pose, pa, ca, pb, cb)
        cov = np.linalg.inv(H)
    except np.linalg.LinAlgError as exc:
        raise ValueError(
            f"align_trees: degenerate geometry: the normal equations of the {k} trees are singular "
            f"({exc}); the trees (nearly) coincide and do not fix the pose"
        ) from None
    cov = 0.5 * (cov + cov.T)
    if not (np.isfinite(pose).all() and np.isfinite(cov).all() and np.isfinite(chi2)):
        raise ValueError(
            f"align_trees: degenerate geometry: the solution of the {k} trees is not finite "
            "(the trees nearly coincide and do not fix the pose)"
        )
    return Alignment(pose=pose, covariance=cov, chi2=chi2, count=k, iterations=it)
