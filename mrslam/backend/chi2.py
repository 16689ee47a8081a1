"""The χ² distribution without scipy: CDF and quantile for consistency tests.

The manager's consistency tests (a fusion against the current estimate, two
cross-graph pairs against each other) compare a Mahalanobis distance with the
χ² quantile at the configured confidence. scipy is not a dependency, so the
regularised lower incomplete gamma function is computed here (series and
continued fraction, as in Numerical Recipes §6.2) and inverted by bisection.
Pure Python; no gtsam.
"""

from __future__ import annotations

import math
import numbers
from functools import lru_cache

from ..checks import is_finite_real, is_integer, shown

__all__ = ["chi2_cdf", "chi2_quantile", "MAX_DOF"]

_EPS = 1e-15
_MAX_TERMS = 10_000


def _gamma_p(a: float, x: float) -> float:
    """Regularised lower incomplete gamma P(a, x)."""
    if x <= 0.0:
        return 0.0
    log_prefactor = -x + a * math.log(x) - math.lgamma(a)
    if x < a + 1.0:  # series
        term = total = 1.0 / a
        ap = a
        for _ in range(_MAX_TERMS):
            ap += 1.0
            term *= x / ap
            total += term
            if abs(term) < abs(total) * _EPS:
                break
        return min(1.0, total * math.exp(log_prefactor))
    # continued fraction for Q(a, x) (modified Lentz)
    tiny = 1e-300
    b = x + 1.0 - a
    c = 1.0 / tiny
    d = 1.0 / b
    h = d
    for i in range(1, _MAX_TERMS):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = tiny if abs(d) < tiny else d
        c = b + an / c
        c = tiny if abs(c) < tiny else c
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < _EPS:
            break
    return max(0.0, 1.0 - math.exp(log_prefactor) * h)


#: Largest number of degrees of freedom taken: up to it the series and the continued
#: fraction converge within their term limit (the CDF agrees with the Wilson–Hilferty
#: approximation to 1e-8 at 10**6 dof; at 10**7 it is off by 4e-6, at 10**8 by 0.08).
MAX_DOF = 10**6


def _check_dof(dof: object, where: str) -> int:
    """``dof`` as an int if it is an integer in [1, :data:`MAX_DOF`] (not a bool, not a float)."""
    if not is_integer(dof) or not 1 <= dof <= MAX_DOF:
        raise ValueError(f"{where}: dof must be a positive integer (at most {MAX_DOF:,}; not a bool), got {shown(dof)}")
    return int(dof)


def chi2_cdf(x: float, dof: int) -> float:
    """Probability that a χ² variable with ``dof`` degrees of freedom is at most ``x``.

    Parameters
    ----------
    x : float
        A real number (Python or numpy; not a bool, not NaN): ``inf`` gives
        1, anything <= 0 (``-inf`` too) gives 0.
    dof : int
        Degrees of freedom: an integer in [1, :data:`MAX_DOF`] (numpy
        integers too; not a bool, not a float such as ``3.0``).

    Returns
    -------
    float

    Raises
    ------
    ValueError
        ``x`` is NaN or not a real number, or ``dof`` is not a positive
        integer (NaN has no probability: it is refused, not returned).

    Examples
    --------
    >>> round(chi2_cdf(11.344866730144373, 3), 6)
    0.99
    >>> chi2_cdf(float("inf"), 3), chi2_cdf(-1.0, 3)
    (1.0, 0.0)
    >>> chi2_cdf(float("nan"), 3)
    Traceback (most recent call last):
    ...
    ValueError: chi2_cdf: x must be a real number (not NaN), got nan (float)
    """
    dof = _check_dof(dof, "chi2_cdf")
    xf = math.nan
    if isinstance(x, numbers.Real) and not isinstance(x, bool):  # numpy's bool is no numbers.Real
        try:
            xf = float(x)
        except OverflowError:  # an int beyond float range
            xf = math.inf if x > 0 else -math.inf
    if math.isnan(xf):
        raise ValueError(f"chi2_cdf: x must be a real number (not NaN), got {shown(x)}")
    if xf == math.inf:
        return 1.0
    return _gamma_p(dof / 2.0, max(0.0, xf) / 2.0)


def chi2_quantile(confidence: float, dof: int) -> float:
    """The χ² bound ``x`` with ``P(X <= x) = confidence`` for ``dof`` degrees of freedom.

    Parameters
    ----------
    confidence : float
        In (0, 1), e.g. 0.99: a real number (not a bool).
    dof : int
        Degrees of freedom (3 for a Pose2 innovation): an integer in
        [1, :data:`MAX_DOF`] (numpy integers too; not a bool, not a float).

    Returns
    -------
    float

    Raises
    ------
    ValueError
        ``confidence`` is not a real number in (0, 1), or ``dof`` is not a
        positive integer.

    Examples
    --------
    >>> round(chi2_quantile(0.99, 3), 4)
    11.3449
    >>> round(chi2_quantile(0.95, 2), 4)
    5.9915
    >>> chi2_quantile(0.9, True)
    Traceback (most recent call last):
    ...
    ValueError: chi2_quantile: dof must be a positive integer (at most 1,000,000; not a bool), got True (bool)

    Notes
    -----
    Bisection to 1e-12 relative width on the CDF, about 60 CDF evaluations
    (more for a bound below ``2 dof / 2**100``, bracketed by halving first; below the
    smallest positive float, e.g. dof 1 and a confidence under about 1e-161, the
    float nearest zero comes back);
    results are cached (after the arguments are checked: the cache takes
    ``True`` for ``1`` and ``3.0`` for ``3``).
    """
    if not is_finite_real(confidence) or not 0.0 < confidence < 1.0:
        raise ValueError(f"chi2_quantile: confidence must be in (0, 1), got {shown(confidence)}")
    return _quantile(float(confidence), _check_dof(dof, "chi2_quantile"))


@lru_cache(maxsize=256)
def _quantile(confidence: float, dof: int) -> float:
    # checked by chi2_quantile: the CDF of finite x >= 0 straight from _gamma_p (chi2_cdf would check again)
    a = dof / 2.0
    lo, hi = 0.0, max(1.0, 2.0 * dof)
    while _gamma_p(a, hi / 2.0) < confidence:
        hi *= 2.0
    # a bound below hi / 2**100 (a tiny confidence): bracket it from below too, by halving, so that
    # the bisection's relative stop can fire; from lo = 0 it ran out of its 200 halvings above the
    # bound (1e-31 at dof 1: 6x off). Every other confidence bisects exactly as before.
    top = hi * 2.0**-100
    if _gamma_p(a, top / 2.0) >= confidence:
        hi, lo = top, top / 2.0
        while lo > 0.0 and _gamma_p(a, lo / 2.0) >= confidence:
            hi, lo = lo, lo / 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _gamma_p(a, mid / 2.0) < confidence:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * hi:
            break
    return 0.5 * (lo + hi)
