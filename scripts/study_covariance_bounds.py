"""How often does an accepted covariance still break iSAM2 later? (a study, not a target)

``MapManager.submit`` accepts a ``to_next_covariance`` whose eigenvalues lie in
[``MIN_VARIANCE``, ``MAX_VARIANCE``] with a condition number of at most
``MAX_CONDITION`` (``mrslam.backend.factors.check_conditioning``). Within those
bounds iSAM2 can still find the system indeterminate once the branch that
covariance belongs to is joined by the robot's next branches, when it factors
the system with Cholesky. This script measures how often, for the current
bounds and for narrower ones, with each of iSAM2's factorizations
(``[solver] factorization``: ``cholesky``, ``qr``, or ``auto``, the default,
which rebuilds a solver with QR where Cholesky fails).

Each trial: a one-robot synthetic park cut into three 40 m local maps; the
to_next covariance of map 0 or map 1 (at random) is replaced by a random one
(eigenvalues log-uniform in [LOW, HIGH] with a condition number of at most COND,
rotated at random in 70 % of the trials), and the three maps are submitted to a
new manager. "accepted" counts trials where all three were; "refused" those
where the modified map itself was refused (the bounds caught it); "stuck" those
where a later, untouched map was refused (its robot can go no further).
Each factorization sees the same covariances.

usage: python scripts/study_covariance_bounds.py [--bounds 1e-12 1e12 1e10 --bounds 1e-8 1e3 1e6]
       [--factorizations cholesky auto] [--seconds 60]
"""

from __future__ import annotations

import dataclasses
import sys
import time
from types import SimpleNamespace

import numpy as np

from mrslam.argtypes import int_at_least, positive_float, run_script, script_parser
from mrslam.backend.factors import MAX_CONDITION, MAX_VARIANCE, MIN_VARIANCE
from mrslam.config import FACTORIZATIONS
from mrslam.datasets import synthetic_park
from mrslam.localmap import build_local_maps
from mrslam.manager import MapManager


def _maps():
    return build_local_maps(synthetic_park(robots=1, seed=1, distance=130.0).runs[0], 40.0, keep_remainder=False)


def _trial(maps, cov: np.ndarray, where: int, factorization: str) -> str:
    """'accepted', 'refused' (the modified map) or 'stuck' (a later map refused)."""
    mgr = MapManager(SimpleNamespace(solver=SimpleNamespace(factorization=factorization)))
    for i, m in enumerate(maps):
        if i == where:
            m = dataclasses.replace(m, to_next_covariance=cov)
        try:
            mgr.submit(m)
        except (ValueError, RuntimeError):  # SubmitError, a covariance check, gtsam: not a bug of the study
            return "refused" if i == where else "stuck"
    return "accepted"


def study(low: float, high: float, cond: float, factorizations: list[str], seconds: float,
          seed: int) -> dict[str, dict[str, int]]:
    """Counts of each outcome per factorization, every factorization on the same covariances."""
    rng = np.random.default_rng(seed)
    maps = _maps()
    counts = {f: {"accepted": 0, "refused": 0, "stuck": 0} for f in factorizations}
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        e = np.exp(rng.uniform(np.log(low), np.log(high), 3))
        if e.max() / e.min() > cond:
            continue
        q, r = np.linalg.qr(rng.normal(size=(3, 3)))
        rot = q * np.sign(np.diag(r)) if rng.random() < 0.7 else np.eye(3)
        cov = rot @ np.diag(e) @ rot.T
        where = int(rng.integers(0, 2))
        for f in factorizations:
            counts[f][_trial(maps, (cov + cov.T) / 2, where, f)] += 1
    return counts


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--bounds", type=positive_float, nargs=3, action="append", metavar=("LOW", "HIGH", "COND"),
                    help="eigenvalue range and largest condition number to sample (repeatable; default: the "
                         f"current bounds {MIN_VARIANCE:g} {MAX_VARIANCE:g} {MAX_CONDITION:g}, then 1e-8 1e3 1e6)")
    ap.add_argument("--factorizations", nargs="+", choices=FACTORIZATIONS, default=["cholesky", "auto"],
                    help="[solver] factorization values to compare on the same covariances (default: cholesky auto)")
    ap.add_argument("--seconds", type=positive_float, default=60.0,
                    help="time spent on each set of bounds (default: %(default)s)")
    ap.add_argument("--seed", type=int_at_least(0), default=0, help="seed of the random covariances (default: %(default)s)")
    args = ap.parse_args()
    args.factorizations = list(dict.fromkeys(args.factorizations))  # each once: a repeat would count twice
    for low, high, cond in args.bounds or ():
        if not low < high:
            ap.error(f"--bounds {low:g} {high:g} {cond:g}: LOW must be below HIGH")
        if cond <= 1:  # only equal eigenvalues have condition 1, and random ones never are: nothing would be drawn
            ap.error(f"--bounds {low:g} {high:g} {cond:g}: COND must be above 1")
    bounds = args.bounds or [[MIN_VARIANCE, MAX_VARIANCE, MAX_CONDITION], [1e-8, 1e3, 1e6]]
    print(f"{'low':>8} {'high':>8} {'cond':>8} {'factorization':>13} | {'trials':>7} {'accepted':>9} {'refused':>8} "
          f"{'stuck':>7} {'stuck %':>8}")
    for low, high, cond in bounds:
        for f, c in study(low, high, cond, args.factorizations, args.seconds, args.seed).items():
            n = sum(c.values())
            share = f"{100 * c['stuck'] / n:>7.2f}%" if n else f"{'-':>8}"  # nothing drawn: no share to give
            print(f"{low:>8g} {high:>8g} {cond:>8g} {f:>13} | {n:>7} {c['accepted']:>9} {c['refused']:>8} "
                  f"{c['stuck']:>7} {share}", flush=True)
            if not n:
                print(f"study_covariance_bounds.py: no covariance within --bounds {low:g} {high:g} {cond:g} was "
                      f"drawn in {args.seconds:g} s (a COND this close to 1 needs nearly equal eigenvalues)",
                      file=sys.stderr)


if __name__ == "__main__":
    run_script(main)
