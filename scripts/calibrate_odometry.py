"""Calibrate ``[local_maps] odometry_sigma_scale`` on same-robot revisits.

For a configuration, builds the local maps for a range of odometry sigma
scales and, for every pair of maps of the same robot that the manager would
test (at least ``fusion.min_shared_trees`` shared trees and
``fusion.min_shared_ratio`` of the smaller map; not consecutive), compares the
tree alignment with the relative pose the chain of ``to_next`` transforms
predicts. The normalised error

    ν = Log(chain⁻¹ · align),   NEES = νᵀ (Σ_chain + k Σ_align)⁻¹ ν

(``k`` shared trees: the manager's default ``alignment_inflation="trees"``) is
χ²(3) when the covariances are right: mean 3, median 2.37, 1 % above the 99 %
bound 11.34. The script prints, per scale, the number of pairs, mean NEES / 3,
the median, and the fraction above the bound.

This is exactly the test the manager makes before the first loop closure of a
robot (the estimate is then the chain), so a consistent scale makes the
manager's χ² test mean what it says.

Usage: python scripts/calibrate_odometry.py [CONFIG] [--scales 1 2 4 6 8 10 12 15]
"""

from __future__ import annotations

import dataclasses
import math

import gtsam
import numpy as np

from mrslam.argtypes import positive_float, run_script, script_parser
from mrslam.backend.alignment import align_trees
from mrslam.backend.chi2 import chi2_quantile
from mrslam.config import SIGMA_SCALE_RANGE, named_config
from mrslam.protocol import load_stream

__all__ = ["chain", "revisit_nees", "main"]


def chain(maps, i, j):
    """``iTj`` composed from the ``to_next`` of maps ``i..j-1``, with its covariance (right tangent)."""
    T = gtsam.Pose2()
    C = np.zeros((3, 3))
    for k in range(i, j):
        A = maps[k].to_next.inverse().AdjointMap()
        C = A @ C @ A.T + np.asarray(maps[k].to_next_covariance)
        T = T.compose(maps[k].to_next)
    return T, C


def revisit_nees(maps_by_robot, min_shared_trees=4, min_shared_ratio=0.3):
    """NEES of every same-robot, non-consecutive overlap: a list of (key_a, key_b, shared, nees)."""
    out = []
    for maps in maps_by_robot.values():
        rows = [{int(t): k for k, t in enumerate(m.tree_ids)} for m in maps]
        for j in range(len(maps)):
            for i in range(j - 1):
                shared = sorted(rows[i].keys() & rows[j].keys())
                if len(shared) < min_shared_trees or len(shared) / max(1, min(len(rows[i]), len(rows[j]))) < min_shared_ratio:
                    continue
                a, b = maps[i], maps[j]
                ia, ib = [rows[i][t] for t in shared], [rows[j][t] for t in shared]
                al = align_trees(a.trees[ia], a.tree_covariances[ia], b.trees[ib], b.tree_covariances[ib])
                T, C = chain(maps, i, j)
                nu = gtsam.Pose2.Logmap(T.between(gtsam.Pose2(*al.pose)))
                S = C + al.covariance * len(shared)
                out.append((a.key, b.key, len(shared), float(nu @ np.linalg.solve(S, nu))))
    return out


def main(argv=None):
    ap = script_parser(__doc__)
    ap.add_argument("config", nargs="?", default="victoria_park", help="a built-in config name or a TOML file (default: %(default)s)")
    ap.add_argument("--scales", type=positive_float, nargs="+", default=[1, 2, 4, 6, 8, 10, 12, 15],
                    help="odometry sigma scales to try (default: %(default)s)")
    a = ap.parse_args(argv)
    low, high = SIGMA_SCALE_RANGE
    for s in a.scales:  # the config's own range: each scale is a config a replay would take
        if not low <= s <= high:
            ap.error(f"--scales: {s:g} is outside [{low:g}, {high:g}], the range of [local_maps] odometry_sigma_scale")
    cfg = named_config(a.config)  # as mrslam replay names it: a file of a built-in's name here wins
    bound = chi2_quantile(cfg.fusion.confidence, 3)
    print(f"{cfg.name}: configured odometry_sigma_scale = {cfg.local_maps.odometry_sigma_scale:g}\n")
    print(f"| odometry sigma scale | pairs | mean NEES / 3 | median NEES (χ²₃: 2.37) | above the {cfg.fusion.confidence:.0%} bound |")
    print("|---|---|---|---|---|")
    rows = []
    for s in a.scales:
        c = dataclasses.replace(cfg, local_maps=dataclasses.replace(cfg.local_maps, odometry_sigma_scale=float(s)))
        res = revisit_nees(load_stream(c).maps_by_robot, cfg.fusion.min_shared_trees, cfg.fusion.min_shared_ratio)
        n = np.array([r[3] for r in res])
        if not len(n):  # no two maps of one robot share enough trees: nothing to measure
            rows.append((s, 0, math.nan, math.nan, math.nan))
            print(f"| {s:g} | 0 | - | - | - |")
            continue
        rows.append((s, len(n), n.mean() / 3, np.median(n), np.mean(n > bound)))
        print(f"| {s:g} | {len(n)} | {n.mean() / 3:.2f} | {np.median(n):.2f} | {np.mean(n > bound):.0%} |")
    if rows and not any(r[1] for r in rows):
        print("\nno revisit pairs: no robot sees the same trees from two of its maps (a longer drive or a "
              "smaller park would)")
    return rows


if __name__ == "__main__":
    run_script(main)
