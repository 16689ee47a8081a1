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

__all__ = ["PoseFactor", "check_covariance"]

FactorKind = Literal["branch", "fusion", "loop", "prior"]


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
    """

    kind: FactorKind
    a: Hashable
    b: Hashable | None
    measured: np.ndarray
    covariance: np.ndarray

    @property
    def keys(self) -> tuple[Hashable, ...]:
        return (self.a,) if self.b is None else (self.a, self.b)
