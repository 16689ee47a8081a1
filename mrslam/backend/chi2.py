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
from functools import lru_cache

__all__ = ["chi2_cdf", "chi2_quantile"]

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


def chi2_cdf(x: float, dof: int) -> float:
    """Probability that a χ² variable with ``dof`` degrees of freedom is at most ``x``.

    Examples
    --------
    >>> round(chi2_cdf(11.344866730144373, 3), 6)
    0.99
    """
    if dof < 1:
        raise ValueError(f"chi2_cdf: dof must be a positive integer, got {dof}")
    return _gamma_p(dof / 2.0, max(0.0, float(x)) / 2.0)


@lru_cache(maxsize=256)
def chi2_quantile(confidence: float, dof: int) -> float:
    """The χ² bound ``x`` with ``P(X <= x) = confidence`` for ``dof`` degrees of freedom.

    Parameters
    ----------
    confidence : float
        In (0, 1), e.g. 0.99.
    dof : int
        Degrees of freedom (3 for a Pose2 innovation).

    Returns
    -------
    float

    Examples
    --------
    >>> round(chi2_quantile(0.99, 3), 4)
    11.3449
    >>> round(chi2_quantile(0.95, 2), 4)
    5.9915

    Notes
    -----
    Bisection to 1e-12 relative width on the CDF, about 60 CDF evaluations;
    results are cached.
    """
    if not (0.0 < confidence < 1.0):
        raise ValueError(f"chi2_quantile: confidence must be in (0, 1), got {confidence}")
    if int(dof) != dof or dof < 1:
        raise ValueError(f"chi2_quantile: dof must be a positive integer, got {dof}")
    lo, hi = 0.0, max(1.0, 2.0 * dof)
    while chi2_cdf(hi, dof) < confidence:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if chi2_cdf(mid, dof) < confidence:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * hi:
            break
    return 0.5 * (lo + hi)
