"""Pure records of the pose-graph factors the manager keeps.

The manager owns the *what* (which factors exist, between which local-map
references, with which measurement and covariance) as plain frozen records;
:mod:`mrslam.backend.solver` owns the *how* (turning them into gtsam factors
and solving). Keeping the records pure lets the manager re-route factors when
graphs fuse and select the subset a regional map needs without touching gtsam.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Hashable, Literal

import numpy as np

__all__ = [
    "PoseFactor",
    "check_covariance",
    "check_conditioning",
    "well_conditioned",
    "MIN_VARIANCE",
    "MAX_VARIANCE",
    "MAX_CONDITION",
]

FactorKind = Literal["branch", "fusion", "loop", "prior"]

#: Smallest eigenvalue a submitted covariance may have (m² or rad²: σ ≥ 1 µm, 1 µrad).
#: Below it iSAM2's elimination meets "Indeterminate linear system" beside the
#: root prior (σ 1 mm, 0.1 mrad); real local maps stay above 1e-5.
MIN_VARIANCE = 1e-12
#: Largest eigenvalue (σ ≤ 1,000 km): beyond it the covariance says nothing.
MAX_VARIANCE = 1e12
#: Largest condition number (largest / smallest eigenvalue). ``diag(1, 1, 1e-16)``
#: (1e16) breaks the next iSAM2 update; real local maps stay below 1e4.
MAX_CONDITION = 1e10


def check_covariance(cov: object, shape: tuple[int, int] = (3, 3), what: str = "covariance") -> np.ndarray:
    """Return ``cov`` as a float array if it is finite, symmetric and positive definite.

    Raises
    ------
    ValueError
        Saying which property fails, and naming ``what``.

    Examples
    --------
    >>> check_covariance(np.eye(3)).shape
    (3, 3)
    >>> check_covariance(-np.eye(3), what="to_next_covariance")
    Traceback (most recent call last):
    ...
    ValueError: to_next_covariance is not positive definite
    """
    c = np.asarray(cov, dtype=float)
    if c.shape != shape:
        raise ValueError(f"{what} has shape {c.shape}, expected {shape}")
    if not np.isfinite(c).all():
        raise ValueError(f"{what} has non-finite entries")
    scale = max(1e-300, float(np.abs(c).max()))
    if not np.allclose(c, c.T, rtol=1e-9, atol=1e-12 * scale):
        raise ValueError(f"{what} is not symmetric")
    try:
        np.linalg.cholesky(c)
    except np.linalg.LinAlgError:
        raise ValueError(f"{what} is not positive definite") from None
    return c


def check_conditioning(cov: object, shape: tuple[int, int] = (3, 3), what: str = "covariance") -> np.ndarray:
    """:func:`check_covariance`, and eigenvalues iSAM2 can work with.

    The eigenvalues must lie in [:data:`MIN_VARIANCE`, :data:`MAX_VARIANCE`]
    and their ratio must not exceed :data:`MAX_CONDITION`: a covariance that is
    positive definite but nearly singular passes Cholesky yet makes a later
    iSAM2 update throw, long after the map that carried it was accepted.

    Raises
    ------
    ValueError
        Naming ``what`` and the eigenvalue or condition number at fault.

    Examples
    --------
    >>> check_conditioning(np.eye(3) * 0.01).shape
    (3, 3)
    >>> check_conditioning(np.diag([1, 1, 1e-16]), what="to_next_covariance")
    Traceback (most recent call last):
    ...
    ValueError: to_next_covariance is ill-conditioned: smallest eigenvalue 1e-16 < 1e-12
    """
    c = check_covariance(cov, shape, what)
    eig = np.linalg.eigvalsh(0.5 * (c + c.T))
    lo, hi = float(eig[0]), float(eig[-1])
    if lo < MIN_VARIANCE:
        raise ValueError(f"{what} is ill-conditioned: smallest eigenvalue {lo:.3g} < {MIN_VARIANCE:.3g}")
    if hi > MAX_VARIANCE:
        raise ValueError(f"{what} is implausibly large: largest eigenvalue {hi:.3g} > {MAX_VARIANCE:.3g}")
    if hi > MAX_CONDITION * lo:
        raise ValueError(f"{what} is ill-conditioned: condition number {hi / lo:.3g} > {MAX_CONDITION:.3g}")
    return c


def well_conditioned(covs: np.ndarray) -> np.ndarray:
    """Vectorised :func:`check_conditioning` over a stack ``(k, d, d)``: one bool per matrix.

    The fast path for the many tree covariances of a local map; a False entry
    is then passed to :func:`check_conditioning` for its message.

    Examples
    --------
    >>> well_conditioned(np.stack([np.eye(2), np.diag([1.0, 1e-13]), -np.eye(2)])).tolist()
    [True, False, False]
    """
    c = np.asarray(covs, dtype=float)
    k = len(c)
    finite = np.isfinite(c).reshape(k, -1).all(axis=1)
    c = np.where(finite[:, None, None], c, 1.0)
    cT = np.swapaxes(c, 1, 2)
    scale = np.maximum(1e-300, np.abs(c).reshape(k, -1).max(axis=1))[:, None, None]
    symmetric = (np.abs(c - cT) <= 1e-12 * scale + 1e-9 * np.abs(cT)).reshape(k, -1).all(axis=1)
    eig = np.linalg.eigvalsh(0.5 * (c + cT))
    lo, hi = eig[:, 0], eig[:, -1]
    return finite & symmetric & (lo >= MIN_VARIANCE) & (hi <= MAX_VARIANCE) & (hi <= MAX_CONDITION * lo)


@dataclass(frozen=True, eq=False)
class PoseFactor:
    """One pose-graph factor between local-map references (or a prior on one).

    Attributes
    ----------
    kind : {"branch", "fusion", "loop", "prior"}
        ``branch``: a map's ``to_next`` (``a`` = the map, ``b`` = the next map);
        ``fusion``: an accepted tree alignment between two strongly overlapping
        maps, which share one basis node;
        ``loop``: an accepted tree alignment between two partially overlapping
        maps, which stay distinct nodes (a loop-closure chord of the basis);
        ``prior``: anchors a graph's root (``b`` is None, ``measured`` is the pose).
    a, b : Hashable
        Map keys; the factor measures ``aTb``.
    measured : numpy.ndarray, shape (3,)
        ``(x, y, theta)`` of ``aTb`` (or of the prior pose).
    covariance : numpy.ndarray, shape (3, 3)
        In gtsam's right-tangent convention.

    Examples
    --------
    >>> from mrslam.keys import MapKey
    >>> cov = check_conditioning(np.diag([0.01, 0.01, 0.001]))
    >>> loop = PoseFactor("loop", MapKey(1, 0), MapKey(1, 7), np.array([2.0, -1.0, 0.5]), cov)
    >>> loop.keys
    (MapKey(robot=1, index=0), MapKey(robot=1, index=7))
    >>> loop.measured.flags.writeable  # a read-only copy of what it was given
    False
    >>> PoseFactor("prior", MapKey(2, 0), None, np.zeros(3), np.diag([1e-6, 1e-6, 1e-8])).keys
    (MapKey(robot=2, index=0),)
    """

    kind: FactorKind
    a: Hashable
    b: Hashable | None
    measured: np.ndarray
    covariance: np.ndarray

    def __post_init__(self) -> None:
        # the factor owns read-only copies: a caller reusing its buffers (or writing
        # into what ``MapManager.factors`` returns) cannot change a stored factor
        for name in ("measured", "covariance"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def keys(self) -> tuple[Hashable, ...]:
        return (self.a,) if self.b is None else (self.a, self.b)
