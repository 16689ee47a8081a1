"""The GTSAM back end of the central manager.

Pure parts (numpy / networkx): :mod:`~mrslam.backend.alignment` (weighted
least-squares tree alignment), :mod:`~mrslam.backend.chi2` (χ² quantiles),
:mod:`~mrslam.backend.factors` (factor records), :mod:`~mrslam.backend.regions`
(which basis cycles a regional map uses), :mod:`~mrslam.backend.g2o` (the pose
graph in g2o's text format). The gtsam adapter is
:mod:`~mrslam.backend.solver` (iSAM2 over hashable keys); it is imported only
when one of its names is used, so the pure parts load without gtsam.
"""

from __future__ import annotations

from ..config import FACTORIZATIONS
from .alignment import Alignment, align_trees
from .chi2 import chi2_cdf, chi2_quantile
from .factors import PoseFactor, check_conditioning, check_covariance
from .regions import Region, fundamental_cycles, fundamental_cycles_within, region_nodes, select_region

__all__ = [
    "Alignment",
    "align_trees",
    "chi2_cdf",
    "chi2_quantile",
    "PoseFactor",
    "check_covariance",
    "check_conditioning",
    "Region",
    "region_nodes",
    "select_region",
    "fundamental_cycles",
    "fundamental_cycles_within",
    "IncrementalSolver",
    "SolverSettings",
    "FACTORIZATIONS",
    "batch_solve",
    "pose2",
    "as_xyt",
    "relative_covariance",
]

_SOLVER_NAMES = {"IncrementalSolver", "SolverSettings", "batch_solve", "pose2", "as_xyt", "relative_covariance"}


def __getattr__(name: str):
    if name in _SOLVER_NAMES:
        from . import solver

        return getattr(solver, name)
    raise AttributeError(f"module 'mrslam.backend' has no attribute {name!r}")
