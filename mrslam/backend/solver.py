"""The gtsam adapter: pose-graph factors in, iSAM2 estimates and marginals out.

This is the only module (with :mod:`mrslam.manager`) that imports gtsam. One
:class:`IncrementalSolver` wraps one ``gtsam.ISAM2``: the manager keeps one per
robot graph (one frame each) and one per cached regional map. Variables are
local-map references (any hashable key, e.g. :class:`mrslam.keys.MapKey`),
numbered internally; factors are :class:`~mrslam.backend.factors.PoseFactor`
records under integer ids chosen by the caller, so a factor can later be
removed (``removeFactorIndices``) by id.
"""

from __future__ import annotations

import time
from typing import Any, Hashable, Iterable, Mapping, Sequence

import gtsam
import numpy as np

from .factors import PoseFactor

__all__ = [
    "pose2",
    "as_xyt",
    "relative_covariance",
    "IncrementalSolver",
    "batch_solve",
    "gtsam_factor",
]


def pose2(xyt: Sequence[float] | np.ndarray) -> gtsam.Pose2:
    """``gtsam.Pose2`` from ``(x, y, theta)``.

    Examples
    --------
    >>> pose2((1.0, 2.0, 0.5)).y()
    2.0
    """
    return gtsam.Pose2(float(xyt[0]), float(xyt[1]), float(xyt[2]))


def as_xyt(pose: gtsam.Pose2) -> np.ndarray:
    """``(x, y, theta)`` of a ``gtsam.Pose2``.

    Examples
    --------
    >>> as_xyt(gtsam.Pose2(1.0, 2.0, 0.5)).tolist()
    [1.0, 2.0, 0.5]
    """
    return np.array([pose.x(), pose.y(), pose.theta()])


def relative_covariance(wTa: gtsam.Pose2, wTb: gtsam.Pose2, joint: np.ndarray) -> np.ndarray:
    """Covariance of ``aTb = wTa⁻¹ wTb`` from the 6x6 joint covariance of (a, b).

    With right perturbations ``a·Exp(δa)``, ``b·Exp(δb)``:
    ``aTb·Exp(−Ad(bTa) δa + δb)``, so ``J = [−Ad(bTa), I]``.

    Examples
    --------
    >>> c = relative_covariance(gtsam.Pose2(), gtsam.Pose2(1, 0, 0), np.diag([0, 0, 0, 1, 1, 1.0]))
    >>> np.allclose(c, np.eye(3))
    True
    """
    bTa = wTb.between(wTa)
    J = np.hstack([-bTa.AdjointMap(), np.eye(3)])
    c = J @ np.asarray(joint) @ J.T
    return 0.5 * (c + c.T)


def gtsam_factor(f: PoseFactor, index: Mapping[Any, int]) -> gtsam.NonlinearFactor:
    """The gtsam factor of a :class:`PoseFactor`, with keys numbered by ``index``.

    Examples
    --------
    >>> f = PoseFactor("branch", "a", "b", np.array([1.0, 0, 0]), np.eye(3) * 0.01)
    >>> type(gtsam_factor(f, {"a": 0, "b": 1})).__name__
    'BetweenFactorPose2'
    """
    noise = gtsam.noiseModel.Gaussian.Covariance(np.asarray(f.covariance, float))
    if f.kind == "prior":
        return gtsam.PriorFactorPose2(index[f.a], pose2(f.measured), noise)
    return gtsam.BetweenFactorPose2(index[f.a], index[f.b], pose2(f.measured), noise)


class IncrementalSolver:
    """An iSAM2 pose graph over hashable keys, with factors under caller-chosen ids.

    Parameters
    ----------
    relinearize_threshold : float
        ``ISAM2Params.relinearizeThreshold``.
    relinearize_skip : int
        ``ISAM2Params.relinearizeSkip``.
    extra_iterations : int
        Extra ``update()`` calls (no new factors) after an update that added a
        loop-closing factor, to let iSAM2 converge (one Gauss–Newton step per call).

    Examples
    --------
    >>> from mrslam.backend.factors import PoseFactor
    >>> s = IncrementalSolver()
    >>> prior = PoseFactor("prior", "a", None, np.zeros(3), np.eye(3) * 1e-6)
    >>> step = PoseFactor("branch", "a", "b", np.array([1.0, 0, 0]), np.eye(3) * 0.01)
    >>> s.update({0: prior, 1: step}, {"a": gtsam.Pose2(), "b": gtsam.Pose2(0.9, 0, 0)})
    >>> round(s.estimate("b").x(), 6)
    1.0
    """

    def __init__(self, relinearize_threshold: float = 0.01, relinearize_skip: int = 1, extra_iterations: int = 3):
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(float(relinearize_threshold))
        params.relinearizeSkip = int(relinearize_skip)
        self._isam = gtsam.ISAM2(params)
        self._extra = int(extra_iterations)
        self._index: dict[Hashable, int] = {}
        self._slot: dict[int, int] = {}  # factor id -> iSAM2 factor index
        self._factors: dict[int, PoseFactor] = {}
        self._estimate: dict[Hashable, gtsam.Pose2] = {}

    # -- reads -----------------------------------------------------------
    def __contains__(self, key: Hashable) -> bool:
        return key in self._index

    def keys(self) -> list[Hashable]:
        return list(self._index)

    @property
    def factors(self) -> Mapping[int, PoseFactor]:
        return dict(self._factors)

    def estimate(self, key: Hashable) -> gtsam.Pose2:
        return self._estimate[key]

    def estimates(self) -> dict[Any, gtsam.Pose2]:
        return dict(self._estimate)

    def marginal_covariance(self, key: Hashable) -> np.ndarray:
        return np.asarray(self._isam.marginalCovariance(self._index[key]))

    def joint_covariance(self, keys: Sequence[Hashable]) -> np.ndarray:
        """Joint marginal covariance (3k x 3k) of ``keys``, blocks in that order."""
        ids = [self._index[k] for k in keys]
        if len(set(ids)) != len(ids):
            raise ValueError("joint_covariance: repeated key")
        jm = self._isam.jointMarginalCovariance(ids)
        n = len(ids)
        out = np.empty((3 * n, 3 * n))
        for i, ki in enumerate(ids):
            for j, kj in enumerate(ids):
                out[3 * i : 3 * i + 3, 3 * j : 3 * j + 3] = jm.at(ki, kj)
        return out

    def relative(self, a: Hashable, b: Hashable) -> tuple[gtsam.Pose2, np.ndarray]:
        """Estimated ``aTb`` and its covariance (from the joint marginal of a and b)."""
        wTa, wTb = self._estimate[a], self._estimate[b]
        return wTa.between(wTb), relative_covariance(wTa, wTb, self.joint_covariance([a, b]))

    def copy(self) -> "IncrementalSolver":
        """An independent copy (iSAM2's copy constructor: Bayes tree, linearisation point, factors).

        The copy behaves exactly as the original would under the same later
        updates; the manager keeps one as the undo of a submission. O(size of
        the Bayes tree).
        """
        new = IncrementalSolver.__new__(IncrementalSolver)
        new._isam = gtsam.ISAM2(self._isam)
        new._extra = self._extra
        new._index = dict(self._index)
        new._slot = dict(self._slot)
        new._factors = dict(self._factors)
        new._estimate = dict(self._estimate)
        return new

    # -- writes ----------------------------------------------------------
    def update(
        self,
        factors: Mapping[int, PoseFactor] = {},
        initial: Mapping[Any, gtsam.Pose2] = {},
        remove: Iterable[int] = (),
        *,
        iterate: bool | None = None,
    ) -> None:
        """Add factors (and initial values of their new keys), remove factors by id, re-solve.

        ``iterate`` forces (True) or skips (False) the extra iterations; by
        default they run when a new factor joins two keys already in the graph,
        or when factors are removed (the rest of the graph springs back).
        """
        remove = list(remove)
        for fid in factors:
            if fid in self._factors:
                raise ValueError(f"factor id {fid} already in the solver")
        for fid in remove:
            if fid not in self._factors:
                raise KeyError(f"factor id {fid} not in the solver")
        new_keys = [k for k in initial if k not in self._index]
        graph = gtsam.NonlinearFactorGraph()
        index = dict(self._index)
        for k in new_keys:
            index[k] = len(index)
        values = gtsam.Values()
        for k in new_keys:
            values.insert(index[k], initial[k])
        closes_loop = False
        for fid, f in factors.items():
            missing = [k for k in f.keys if k not in index]
            if missing:
                raise KeyError(f"factor {fid} ({f.kind}) uses keys without values: {missing}")
            if f.b is not None and f.a in self._index and f.b in self._index:
                closes_loop = True
            graph.add(gtsam_factor(f, index))
        result = self._isam.update(graph, values, [self._slot[fid] for fid in remove])
        self._index = index
        for fid, slot in zip(factors, result.getNewFactorsIndices()):
            self._slot[fid] = int(slot)
            self._factors[fid] = factors[fid]
        for fid in remove:
            del self._slot[fid]
            del self._factors[fid]
        if iterate or (iterate is None and (closes_loop or remove)):
            for _ in range(self._extra):
                self._isam.update()
        self._refresh()

    def _refresh(self) -> None:
        est = self._isam.calculateEstimate()
        self._estimate = {k: est.atPose2(i) for k, i in self._index.items()}


def batch_solve(
    factors: Iterable[PoseFactor], initial: Mapping[Any, gtsam.Pose2]
) -> tuple[dict[Any, gtsam.Pose2], float]:
    """Solve a pose graph from scratch with Levenberg–Marquardt: (estimates, seconds).

    The reference point for timings: a full batch solve of everything.

    Examples
    --------
    >>> prior = PoseFactor("prior", "a", None, np.zeros(3), np.eye(3) * 1e-6)
    >>> step = PoseFactor("branch", "a", "b", np.array([1.0, 0, 0]), np.eye(3) * 0.01)
    >>> poses, seconds = batch_solve([prior, step], {"a": gtsam.Pose2(), "b": gtsam.Pose2(0.8, 0.1, 0.0)})
    >>> round(poses["b"].x(), 6), seconds >= 0
    (1.0, True)
    """
    t0 = time.perf_counter()
    index = {k: i for i, k in enumerate(initial)}
    graph = gtsam.NonlinearFactorGraph()
    for f in factors:
        graph.add(gtsam_factor(f, index))
    values = gtsam.Values()
    for k, i in index.items():
        values.insert(i, initial[k])
    result = gtsam.LevenbergMarquardtOptimizer(graph, values, gtsam.LevenbergMarquardtParams()).optimize()
    out = {k: result.atPose2(i) for k, i in index.items()}
    return out, time.perf_counter() - t0
