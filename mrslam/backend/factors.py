"""Pure records of the pose-graph factors the manager keeps.

The manager owns the *what* (which factors exist, between which local-map
references, with which measurement and covariance) as plain frozen records;
:mod:`mrslam.backend.solver` owns the *how* (turning them into gtsam factors
and solving). Keeping the records pure lets the manager re-route factors when
graphs fuse and select the subset a regional map needs without touching gtsam.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Hashable, Literal

import numpy as np

from ..checks import apart, holds_bool, real_array, shown, symmetric

__all__ = [
    "PoseFactor",
    "check_covariance",
    "check_conditioning",
    "well_conditioned",
    "MIN_VARIANCE",
    "MIN_PRIOR_VARIANCE",
    "MAX_VARIANCE",
    "MAX_CONDITION",
]

FactorKind = Literal["branch", "fusion", "loop", "prior"]
#: The values of :attr:`PoseFactor.kind`.
FACTOR_KINDS: tuple[FactorKind, ...] = ("branch", "fusion", "loop", "prior")

#: Smallest eigenvalue a submitted covariance may have (m² or rad²: σ ≥ 1 µm, 1 µrad).
#: Below it iSAM2's Cholesky elimination meets "Indeterminate linear system" beside the
#: root prior (σ 1 mm, 0.1 mrad); QR (``[solver] factorization``) copes, but no sensor
#: is that sure; real local maps stay above 1e-5. The bounds refuse what is surely
#: unusable; they do not make everything above them safe for Cholesky: a chain of
#: ``diag(1e-10, 1e-10, 1e-2)`` links (condition 1e8, accepted) still breaks it, and
#: ``"auto"`` then rebuilds with QR (``scripts/study_covariance_bounds.py`` measures how often).
MIN_VARIANCE = 1e-12
#: Largest eigenvalue (σ ≤ 1,000 km): beyond it the covariance says nothing.
MAX_VARIANCE = 1e12
#: Largest condition number (largest / smallest eigenvalue). ``diag(1, 1, 1e-16)``
#: (1e16) breaks the next iSAM2 update with Cholesky (QR copes), and so can smaller ones
#: (above); real local maps stay below 1e4.
MAX_CONDITION = 1e10
#: Smallest eigenvalue of a prior's covariance (σ ≥ 1e-20): a prior need not pass the bounds
#: above (a root prior σ may be 1e-9), but gtsam's QR loses it below about 1e-50 (1e-56: 5e-5
#: off; 1e-100: estimates metres off, with no error; helper-73's report), and ``"auto"`` turns to
#: QR after any Cholesky failure.
MIN_PRIOR_VARIANCE = 1e-40


def _symmetric_part(c: np.ndarray) -> np.ndarray:
    """``(c + cᵀ) / 2`` of a matrix or a stack, without overflow near the float range.

    What the checks judge and what the solver gives gtsam: the symmetry test
    allows ``c`` and ``cᵀ`` to differ by a relative 1e-9, and a test of one
    triangle (Cholesky reads the lower one) could then disagree with one of the
    eigenvalues.
    """
    return 0.5 * c + 0.5 * np.swapaxes(c, -1, -2)


def _checked_matrix(cov: object, shape: tuple[int, int], what: str) -> np.ndarray:
    """``cov`` as a float array of ``shape``, finite and symmetric (to a relative 1e-9)."""
    c = real_array(cov, what)  # text and bools were read as numbers, a complex part dropped
    if c.shape != shape:
        raise ValueError(f"{what} has shape {c.shape}, expected {shape}")
    if not np.isfinite(c).all():
        raise ValueError(f"{what} has non-finite entries")
    if not symmetric(c[None])[0]:
        raise ValueError(f"{what} is not symmetric")
    return c


def check_covariance(cov: object, shape: tuple[int, int] = (3, 3), what: str = "covariance") -> np.ndarray:
    """Return ``cov`` as a float array if it is finite, symmetric and positive definite.

    Symmetric means to a relative 1e-9; positive definite is then asked of the
    symmetric part ``(c + cᵀ) / 2`` (what the solver gives gtsam).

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
    c = _checked_matrix(cov, shape, what)
    try:
        np.linalg.cholesky(_symmetric_part(c))
    except np.linalg.LinAlgError:
        raise ValueError(f"{what} is not positive definite") from None
    return c


def check_conditioning(cov: object, shape: tuple[int, int] = (3, 3), what: str = "covariance") -> np.ndarray:
    """:func:`check_covariance`, and eigenvalues iSAM2 can work with.

    The eigenvalues (of the symmetric part) must lie in [:data:`MIN_VARIANCE`,
    :data:`MAX_VARIANCE`] and their ratio must not exceed :data:`MAX_CONDITION`:
    a covariance that is positive definite but nearly singular passes Cholesky
    yet makes a later Cholesky iSAM2 update throw, long after the map that
    carried it was accepted (under ``[solver] factorization = "auto"`` the
    solver then rebuilds itself with QR; the bounds stay, as no real local map
    comes near them). :func:`well_conditioned` gives the same verdict, vectorised.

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
    c = _checked_matrix(cov, shape, what)
    # the eigenvalues decide (as in well_conditioned); those bounds passed, Cholesky
    # cannot fail (a condition number far below 1/eps), so it is not asked
    eig = np.linalg.eigvalsh(_symmetric_part(c))
    lo, hi = float(eig[0]), float(eig[-1])
    if not lo > 0:
        raise ValueError(f"{what} is not positive definite")
    if lo < MIN_VARIANCE:
        raise ValueError(f"{what} is ill-conditioned: smallest eigenvalue {apart(lo, MIN_VARIANCE)} < {MIN_VARIANCE:.3g}")
    if hi > MAX_VARIANCE:
        raise ValueError(f"{what} is implausibly large: largest eigenvalue {apart(hi, MAX_VARIANCE)} > {MAX_VARIANCE:.3g}")
    if hi > MAX_CONDITION * lo:
        raise ValueError(f"{what} is ill-conditioned: condition number {apart(hi / lo, MAX_CONDITION)} > {MAX_CONDITION:.3g}")
    return c


def well_conditioned(covs: object) -> np.ndarray:
    """Vectorised :func:`check_conditioning`: the same verdict for each matrix of a stack.

    The fast path for the many tree covariances of a local map; a False entry
    is then passed to :func:`check_conditioning` for its message.

    Parameters
    ----------
    covs : array_like, shape (k, n, n) or (n, n)
        A stack of ``k`` square matrices (``k`` may be 0), or one matrix.

    Returns
    -------
    numpy.ndarray of bool, shape (k,) or ()
        One verdict per matrix of the stack; for one ``(n, n)`` matrix a 0-d
        array (``bool(...)`` of it is the verdict).

    Raises
    ------
    ValueError
        ``covs`` is not of one of those shapes (or ``n`` is 0), or not numbers.

    Examples
    --------
    >>> well_conditioned(np.stack([np.eye(2), np.diag([1.0, 1e-13]), -np.eye(2)])).tolist()
    [True, False, False]
    >>> well_conditioned(np.eye(2)).tolist(), well_conditioned(np.zeros((0, 3, 3))).shape
    (True, (0,))
    """
    c = real_array(covs, "well_conditioned: covs")
    if c.ndim not in (2, 3) or c.shape[-1] != c.shape[-2] or c.shape[-1] == 0:
        raise ValueError(f"well_conditioned: expected a stack (k, n, n) of square matrices or one (n, n), got shape {c.shape}")
    if c.ndim == 2:
        return well_conditioned(c[None]).reshape(())
    k, n = len(c), c.shape[-1]
    flat = c.reshape(k, n * n)
    finite = np.isfinite(flat).all(axis=1)
    c = np.where(finite[:, None, None], c, 1.0)
    eig = np.linalg.eigvalsh(_symmetric_part(c))
    lo, hi = eig[:, 0], eig[:, -1]
    with np.errstate(over="ignore"):  # MAX_CONDITION * lo may be inf, as in check_conditioning's floats
        bounded = (lo > 0) & (lo >= MIN_VARIANCE) & (hi <= MAX_VARIANCE) & (hi <= MAX_CONDITION * lo)
    return finite & symmetric(c) & bounded


def _frozen(value: object, shape: tuple[int, ...], name: str, where: Any) -> np.ndarray:
    """A read-only float copy of ``value``, an array of real numbers of ``shape``."""
    try:
        arr = np.array(value)  # a copy: the caller keeps its own buffer
    except (TypeError, ValueError):  # ragged nesting
        arr = None
    # not bools (also one among numbers: numpy reads [True, 0, 0] as ints), text, complex or objects
    if arr is None or arr.dtype.kind not in "iuf" or holds_bool(value):
        raise TypeError(f"{where()}: {name} must be an array {shape} of real numbers, got {shown(value)}")
    if arr.shape != shape:
        raise ValueError(f"{where()}: {name} has shape {arr.shape}, expected {shape}")
    if arr.dtype != np.float64:
        arr = arr.astype(float)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class PoseFactor:
    """One pose-graph factor between local-map references (or a prior on one).

    Checked when built (so an invalid factor cannot exist, in the solver or in
    the manager's tables), see Raises.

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
        Map keys; the factor measures ``aTb``. Two different keys, except for a
        prior (``b`` None).
    measured : numpy.ndarray, shape (3,)
        ``(x, y, theta)`` of ``aTb`` (or of the prior pose), finite.
        A read-only copy of what was given (so is ``covariance``; a pickled or
        copied factor is checked again and gets read-only copies too).
    covariance : numpy.ndarray, shape (3, 3)
        In gtsam's right-tangent convention. It must pass
        :func:`check_conditioning`; a prior's only :func:`check_covariance`
        and a smallest eigenvalue of at least :data:`MIN_PRIOR_VARIANCE`, 1e-40
        (iSAM2 takes a tight prior: a root prior σ may be 1e-9).

    Raises
    ------
    ValueError
        An unknown ``kind``; ``a`` None; a prior with a ``b``, another factor
        without one or with ``a == b``; ``measured`` not of shape (3,) or not
        finite; ``covariance`` not (3, 3) or failing its check. The message
        names the factor (kind and keys) and the field.
    TypeError
        An unhashable key, or arrays that are not real numbers (text, bools,
        complex, objects).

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
    >>> PoseFactor("loop", "a", "b", np.array([np.nan, 0, 0]), cov)
    Traceback (most recent call last):
    ...
    ValueError: PoseFactor('loop', 'a', 'b'): measured is not finite: [nan, 0.0, 0.0]
    """

    kind: FactorKind
    a: Hashable
    b: Hashable | None
    measured: np.ndarray
    covariance: np.ndarray

    def __post_init__(self) -> None:
        # built for every factor: about 30 µs, most of it check_conditioning's
        kind, a, b = self.kind, self.a, self.b
        where = self._where
        if kind not in FACTOR_KINDS:  # a tuple: an unhashable kind compares unequal, no TypeError
            raise ValueError(f"{where()}: kind must be one of {', '.join(map(repr, FACTOR_KINDS))}, got {shown(kind)}")
        for name, key in (("a", a), ("b", b)):
            try:
                hash(key)
            except TypeError:
                raise TypeError(f"{where()}: {name} must be a hashable map key, got {shown(key)}") from None
        if a is None:
            raise ValueError(f"{where()}: a must be a map key, got None")
        if kind == "prior":
            if b is not None:
                raise ValueError(f"{where()}: a prior has no second key, b must be None")
        elif b is None:
            raise ValueError(f"{where()}: a {kind} factor needs a second key b, got None")
        elif a == b:
            raise ValueError(f"{where()}: a {kind} factor must join two different keys, got a == b")
        # the factor owns read-only copies: a caller reusing its buffers (or writing
        # into what ``MapManager.factors`` returns) cannot change a stored factor
        measured = _frozen(self.measured, (3,), "measured", where)
        z = measured.tolist()
        if not (math.isfinite(z[0]) and math.isfinite(z[1]) and math.isfinite(z[2])):
            raise ValueError(f"{where()}: measured is not finite: {z}")
        cov = _frozen(self.covariance, (3, 3), "covariance", where)
        (check_covariance if kind == "prior" else check_conditioning)(cov, (3, 3), f"{where()}: covariance")
        if kind == "prior":
            lo = float(np.linalg.eigvalsh(_symmetric_part(cov))[0])  # cov: _frozen's float array
            if lo < MIN_PRIOR_VARIANCE:
                raise ValueError(
                    f"{where()}: covariance of a prior has smallest eigenvalue {lo:.3g} < {MIN_PRIOR_VARIANCE:g} "
                    "(sigma 1e-20): gtsam's QR solves a tighter prior wrongly"
                )
        object.__setattr__(self, "measured", measured)
        object.__setattr__(self, "covariance", cov)

    def _where(self) -> str:
        return f"PoseFactor({self.kind!r}, {self.a!r}, {self.b!r})"

    def __reduce__(self) -> tuple[Any, ...]:
        # pickle, copy and deepcopy rebuild the factor through __init__: checked,
        # with read-only copies of the arrays (the default would restore writable ones)
        return (type(self), (self.kind, self.a, self.b, self.measured, self.covariance))

    @property
    def keys(self) -> tuple[Hashable, ...]:
        """The keys the factor constrains: ``(a,)`` for a prior, else ``(a, b)``."""
        return (self.a,) if self.b is None else (self.a, self.b)
