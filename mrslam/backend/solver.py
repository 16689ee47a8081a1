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

import math
import numbers
import re
import time
from typing import Any, Callable, Container, Hashable, Iterable, Mapping, NamedTuple, NoReturn, Sequence

import gtsam
import numpy as np

from ..checks import NeedsPickleProtocol2, is_integer, shown
from ..config import _SETTING_RULES, FACTORIZATIONS, factorization_problem
from ..errors import UnknownKeyError, first_paragraph
from .factors import PoseFactor, _symmetric_part

__all__ = [
    "pose2",
    "as_xyt",
    "relative_covariance",
    "IncrementalSolver",
    "SolverSettings",
    "FACTORIZATIONS",
    "batch_solve",
    "gtsam_factor",
]


class SolverSettings(NamedTuple):
    """The settings an :class:`IncrementalSolver` was made with (a frozen value).

    ``factorization`` is the setting (``"auto"`` included); the factorization
    in use is :attr:`IncrementalSolver.factorization`.

    Examples
    --------
    >>> SolverSettings(0.01, 1, 3, "auto").extra_iterations
    3
    """

    relinearize_threshold: float
    relinearize_skip: int
    extra_iterations: int
    factorization: str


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
    >>> import gtsam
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
    >>> import gtsam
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

    gtsam gets the symmetric part of the covariance, the matrix the factor's
    checks judged (they allow a relative 1e-9 of asymmetry).

    Examples
    --------
    >>> from mrslam.backend.factors import PoseFactor
    >>> f = PoseFactor("branch", "a", "b", np.array([1.0, 0, 0]), np.eye(3) * 0.01)
    >>> type(gtsam_factor(f, {"a": 0, "b": 1})).__name__
    'BetweenFactorPose2'
    """
    noise = gtsam.noiseModel.Gaussian.Covariance(_symmetric_part(np.asarray(f.covariance, float)))
    if f.kind == "prior":
        return gtsam.PriorFactorPose2(index[f.a], pose2(f.measured), noise)
    return gtsam.BetweenFactorPose2(index[f.a], index[f.b], pose2(f.measured), noise)


def _new_isam(threshold: float, skip: int, qr: bool) -> gtsam.ISAM2:
    """A new ``gtsam.ISAM2`` with these relinearization settings, factoring by QR or Cholesky."""
    params = gtsam.ISAM2Params()
    params.setRelinearizeThreshold(threshold)
    params.relinearizeSkip = skip
    params.setFactorization("QR" if qr else "CHOLESKY")
    return gtsam.ISAM2(params)


def _solver_setting(value: object, name: str) -> Any:
    """``value`` of :class:`IncrementalSolver`'s argument ``name``, checked by the rule the
    manager applies to ``[solver] name`` (``mrslam.config._SETTING_RULES``)."""
    rule = _SETTING_RULES["solver"][name]
    v = rule.convert(value)
    if v is None:  # a NaN or an inf is a real number of the wrong value; 2.7 for an int is the wrong type
        real = rule.kind is float and isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
        raise (ValueError if real else TypeError)(f"IncrementalSolver: {name} must be {rule.what}, got {shown(value)}")
    if not rule.ok(v):
        raise ValueError(f"IncrementalSolver: {name} {rule.text}, got {value!r}")
    return v


def _check_initial(initial: object, where: str) -> None:
    """``initial`` must map keys to finite ``gtsam.Pose2`` values (TypeError / ValueError naming the key)."""
    if not isinstance(initial, Mapping):
        raise TypeError(f"{where}: initial must be a mapping of keys to gtsam.Pose2, got {shown(initial)}")
    for k, p in initial.items():
        if not isinstance(p, gtsam.Pose2):
            raise TypeError(f"{where}: the initial value of key {k!r} must be a gtsam.Pose2, got {shown(p)}")
        if not (math.isfinite(p.x()) and math.isfinite(p.y()) and math.isfinite(p.theta())):
            raise ValueError(f"{where}: the initial value of key {k!r} is not finite: {as_xyt(p).tolist()}")


def _unanchored(
    factors: Iterable[PoseFactor], keys: Iterable[Hashable], anchored: Container[Hashable] = ()
) -> Hashable | None:
    """A key of ``keys`` whose connected part of the graph of ``factors`` holds no prior
    (nor a key of ``anchored``), or None: iSAM2 cannot fix its pose (a free gauge)."""
    parent: dict[Hashable, Hashable] = {}

    def find(k: Hashable) -> Hashable:
        path = []
        while (p := parent.setdefault(k, k)) != k:
            path.append(k)
            k = p
        for x in path:
            parent[x] = k
        return k

    priors = []
    for f in factors:
        if f.b is None:
            priors.append(f.a)
        else:
            ra, rb = find(f.a), find(f.b)
            if ra != rb:
                parent[ra] = rb
    roots = {find(k) for k in priors}
    roots.update(find(k) for k in list(parent) if k in anchored)
    for k in keys:
        if find(k) not in roots:
            return k
    return None


class IncrementalSolver(NeedsPickleProtocol2):
    """An iSAM2 pose graph over hashable keys, with factors under caller-chosen ids.

    Every part of the graph is anchored by a prior (:meth:`update` refuses a
    change that would leave a key without one).

    Parameters
    ----------
    relinearize_threshold : float
        ``ISAM2Params.relinearizeThreshold``, finite and >= 0.
    relinearize_skip : int
        ``ISAM2Params.relinearizeSkip``, in [1, 2**31 - 1] (0 kills the process
        with SIGFPE inside gtsam). The manager's ``[solver]`` settings of the same
        names follow the same rules.
    extra_iterations : int
        Extra ``update()`` calls (no new factors) after an update that added a
        loop-closing factor, to let iSAM2 converge (one Gauss–Newton step per call); >= 0.
    factorization : {"auto", "cholesky", "qr"}
        How iSAM2 factors the linear system (``ISAM2Params.factorization``).
        Cholesky (gtsam's default) is faster; QR works on the square-root
        system, so it copes with a much larger spread of information. Under
        ``"auto"`` (the default) the solver factors with Cholesky until gtsam
        fails on an update (a plain RuntimeError from iSAM2, typically
        "Indeterminate linear system"), then rebuilds itself with QR
        from its factors, relinearized at its last estimate (one batch
        factorization), applies the update there and keeps QR from then on
        (:attr:`factorization` says which one is in use). With random
        covariances that ``check_conditioning`` accepts, a robot's later map was
        refused at every try in 40 % of the trials under ``"cholesky"`` and in
        none under ``"auto"`` or ``"qr"`` (``scripts/study_covariance_bounds.py``).

    Raises
    ------
    TypeError
        An argument of the wrong type (``extra_iterations=2.7``, a bool, text).
    ValueError
        An argument out of its range, naming it.

    Examples
    --------
    >>> import gtsam
    >>> from mrslam.backend.factors import PoseFactor
    >>> s = IncrementalSolver()
    >>> prior = PoseFactor("prior", "a", None, np.zeros(3), np.eye(3) * 1e-6)
    >>> step = PoseFactor("branch", "a", "b", np.array([1.0, 0, 0]), np.eye(3) * 0.01)
    >>> s.update({0: prior, 1: step}, {"a": gtsam.Pose2(), "b": gtsam.Pose2(0.9, 0, 0)})
    >>> round(s.estimate("b").x(), 6)
    1.0
    >>> s.update(remove=[1])  # b would keep no factor: refused, the solver is unchanged
    Traceback (most recent call last):
    ...
    ValueError: IncrementalSolver.update: key 'b' would be left without any factor (removing factors [1])
    >>> s.factorization
    'cholesky'
    >>> IncrementalSolver(relinearize_skip=0)
    Traceback (most recent call last):
    ...
    ValueError: IncrementalSolver: relinearize_skip must be in [1, 2147483647] (iSAM2 takes a C int), got 0
    """

    def __init__(
        self,
        relinearize_threshold: float = 0.01,
        relinearize_skip: int = 1,
        extra_iterations: int = 3,
        factorization: str = "auto",
    ):
        threshold = _solver_setting(relinearize_threshold, "relinearize_threshold")
        skip = _solver_setting(relinearize_skip, "relinearize_skip")
        if not is_integer(extra_iterations):
            raise TypeError(f"IncrementalSolver: extra_iterations must be an integer, got {shown(extra_iterations)}")
        if extra_iterations < 0:
            raise ValueError(f"IncrementalSolver: extra_iterations must be >= 0, got {extra_iterations!r}")
        if (problem := factorization_problem(factorization)) is not None:
            raise (ValueError if isinstance(factorization, str) else TypeError)(f"IncrementalSolver: factorization {problem}")
        # kept for pickle (iSAM2 cannot be) and for a rebuild with QR
        self._settings = SolverSettings(float(threshold), int(skip), int(extra_iterations), str(factorization))
        self._qr = factorization == "qr"  # the factorization in use ("auto" may switch to QR)
        self._isam = _new_isam(self._settings.relinearize_threshold, self._settings.relinearize_skip, self._qr)
        self._index: dict[Hashable, int] = {}
        self._slot: dict[int, int] = {}  # factor id -> iSAM2 factor index
        self._factors: dict[int, PoseFactor] = {}
        self._estimate: dict[Hashable, gtsam.Pose2] = {}
        self._failure: str | None = None  # why iSAM2 is unusable (an update threw inside it)
        # iSAM2's own count of its updates (it relinearizes at every relinearize_skip-th):
        # a pickle's rebuilt iSAM2 is brought to the same count modulo the skip
        self._isam_updates = 0

    # -- reads -----------------------------------------------------------
    @property
    def settings(self) -> SolverSettings:
        """The settings this solver was made with (``factorization`` may be ``"auto"``).

        Examples
        --------
        >>> IncrementalSolver(extra_iterations=0).settings
        SolverSettings(relinearize_threshold=0.01, relinearize_skip=1, extra_iterations=0, factorization='auto')
        """
        return self._settings

    @property
    def factorization(self) -> str:
        """The factorization iSAM2 uses now: ``"cholesky"`` or ``"qr"`` (``"auto"`` starts
        with Cholesky and switches to QR for good when a Cholesky update fails)."""
        return "qr" if self._qr else "cholesky"

    def __contains__(self, key: Hashable) -> bool:
        return key in self._index

    def keys(self) -> list[Hashable]:
        """The keys (map references) the solver has, in the order they came."""
        return list(self._index)

    @property
    def factors(self) -> Mapping[int, PoseFactor]:
        """The solver's factors by id (a new dict: changing it changes nothing here)."""
        return dict(self._factors)

    def _known(self, method: str, keys: Iterable[Hashable]) -> None:
        """UnknownKeyError naming the method and the first key the solver does not have."""
        for k in keys:
            if k not in self._index:
                raise UnknownKeyError(f"IncrementalSolver.{method}: unknown key {k!r}")

    def estimate(self, key: Hashable) -> gtsam.Pose2:
        """The current estimate of ``key`` (KeyError if the solver has no such key)."""
        try:
            return self._estimate[key]
        except KeyError:
            raise UnknownKeyError(f"IncrementalSolver.estimate: unknown key {key!r}") from None

    def estimates(self) -> dict[Any, gtsam.Pose2]:
        """Every key's current estimate (a new dict)."""
        return dict(self._estimate)

    def marginal_covariance(self, key: Hashable) -> np.ndarray:
        """The 3x3 marginal covariance of ``key`` (iSAM2's, gtsam's tangent order x, y, theta).

        Under ``factorization="auto"`` a Cholesky failure here (an update can
        succeed where the marginal's elimination then fails) rebuilds the solver
        with QR, as a failed update does, and reads again; a failure with QR is
        a RuntimeError naming the method and the key, and leaves the solver as it
        was (a read never makes it unusable).
        """
        self._check_usable("marginal_covariance")
        self._known("marginal_covariance", [key])  # before any work
        return self._read(
            f"marginal_covariance({key!r})", lambda s: np.asarray(s._isam.marginalCovariance(s._index[key]))
        )

    def joint_covariance(self, keys: Sequence[Hashable]) -> np.ndarray:
        """Joint marginal covariance (3k x 3k) of ``keys``, blocks in that order
        (a failure is handled as in :meth:`marginal_covariance`)."""
        self._check_usable("joint_covariance")
        keys = list(keys)
        self._known("joint_covariance", keys)
        ids = [self._index[k] for k in keys]
        if len(set(ids)) != len(ids):
            raise ValueError(f"IncrementalSolver.joint_covariance: repeated key in {keys!r}")
        n = len(ids)

        def read(s: "IncrementalSolver") -> np.ndarray:
            ids = [s._index[k] for k in keys]
            jm = s._isam.jointMarginalCovariance(ids)
            out = np.empty((3 * n, 3 * n))
            for i, ki in enumerate(ids):
                for j, kj in enumerate(ids):
                    out[3 * i : 3 * i + 3, 3 * j : 3 * j + 3] = jm.at(ki, kj)
            return out

        return self._read(f"joint_covariance({keys!r})", read)

    def _read(self, what: str, read: Callable[["IncrementalSolver"], np.ndarray]) -> np.ndarray:
        """``read(self)``; under ``"auto"``, gtsam's failure with Cholesky rebuilds this
        solver with QR (its factors at its estimate; the keys keep their numbers) and reads there."""
        try:
            return read(self)
        except RuntimeError as e:
            if type(e) is not RuntimeError:
                raise
            first = e
        if self._qr or self._settings.factorization != "auto":
            raise RuntimeError(
                f"IncrementalSolver.{what}: iSAM2 failed with {self.factorization}: {first_paragraph(first).rstrip('.')}"
            ) from first
        try:
            qr = self._with_qr(self._index, dict(self._factors), {}, iterate=False)
            value = read(qr)
        except Exception as again:
            raise RuntimeError(
                f"IncrementalSolver.{what}: iSAM2 failed with Cholesky, then with QR after a rebuild:"
                f" {first_paragraph(_gtsam_cause(again)).rstrip('.')} (the solver is unchanged)"
            ) from first
        self._adopt(qr)
        return value

    def relative(self, a: Hashable, b: Hashable) -> tuple[gtsam.Pose2, np.ndarray]:
        """Estimated ``aTb`` and its covariance (from the joint marginal of a and b).

        Raises
        ------
        UnknownKeyError
            ``a`` or ``b`` is not in the solver (a KeyError; the message names it).
        ValueError
            ``a`` and ``b`` are the same key.
        RuntimeError
            As :meth:`joint_covariance`.
        """
        self._known("relative", [a, b])
        if a == b:  # (joint_covariance said "repeated key", naming itself)
            raise ValueError(f"IncrementalSolver.relative: a and b are the same key {a!r}")
        wTa, wTb = self._estimate[a], self._estimate[b]
        return wTa.between(wTb), relative_covariance(wTa, wTb, self.joint_covariance([a, b]))

    def copy(self) -> "IncrementalSolver":
        """An independent copy (iSAM2's copy constructor: Bayes tree, linearisation point, factors).

        The copy behaves exactly as the original would under the same later
        updates; the manager keeps one as the undo of a submission. O(size of
        the Bayes tree).
        """
        self._check_usable("copy")
        new = IncrementalSolver.__new__(IncrementalSolver)
        new._isam = gtsam.ISAM2(self._isam)
        new._settings = self._settings
        new._qr = self._qr
        new._index = dict(self._index)
        new._slot = dict(self._slot)
        new._factors = dict(self._factors)
        new._estimate = dict(self._estimate)
        new._failure = None
        new._isam_updates = self._isam_updates
        return new

    def __reduce__(self):
        """Pickle as settings, factors, estimates and iSAM2's linearization point: gtsam's ISAM2
        cannot be pickled, so the copy rebuilds one from them (one batch factorization at
        that point, no iterations). The copy has the same factors and keys, reads the saved
        estimates exactly and gives the same covariances (to about 1e-12: the same
        linearization); its Bayes tree is built afresh, so later updates can differ from the
        original's in their last digits (iSAM2's partial updates are not a batch solve).
        The rebuilt iSAM2 has counted as many updates as the original, modulo
        ``relinearize_skip``, so it relinearizes at the same later updates (it counted
        afresh once: a pickle's estimates then drifted from the original's, by up to 2.6
        after one update at a skip of 5, 0.15 at 3). ``copy.deepcopy`` uses :meth:`copy`, which is exact."""
        self._check_usable("pickle")
        point = self._isam.getLinearizationPoint()
        linearized = {k: gtsam.Pose2(point.atPose2(i)) for k, i in self._index.items()}
        return (
            _rebuilt_solver,
            (tuple(self._settings), dict(self._factors), dict(self._estimate), linearized, self._qr, self._isam_updates),
        )

    def __deepcopy__(self, memo: dict) -> "IncrementalSolver":
        return self.copy()  # exact (iSAM2's copy constructor), unlike a round trip through pickle

    def __copy__(self) -> "IncrementalSolver":
        """``copy.copy`` is :meth:`copy`: a shallow copy would share the iSAM2 and the tables,
        and an update of either would corrupt the other."""
        return self.copy()

    def _check_usable(self, method: str) -> None:
        if self._failure is not None:
            raise RuntimeError(
                f"IncrementalSolver.{method}: this solver is unusable since an update failed inside iSAM2"
                f" ({self._failure}); use a copy() taken before that update"
            )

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

        Everything below but the RuntimeError is checked before iSAM2 or this
        solver's tables change: a refused update leaves the solver as it was.
        A :class:`~mrslam.backend.factors.PoseFactor` checked itself when built.

        Raises
        ------
        TypeError
            ``factors`` or ``initial`` not a mapping, a factor id not an
            integer, a factor not a ``PoseFactor``, an initial value not a
            ``gtsam.Pose2``, ``iterate`` not None or a bool.
        ValueError
            A new factor id already in the solver, an id twice in ``remove``;
            an initial value not finite, for a key already in the solver, or
            for a key no new factor uses; a key the update would leave without
            a factor, or without a chain of factors to a prior (iSAM2 would
            find the system indeterminate). The message names the factor id or key.
        KeyError
            An id in ``remove`` not in the solver; a new factor's key neither
            in the solver nor in ``initial``.
        RuntimeError
            iSAM2 itself failed, on an update valid by all the checks above
            (e.g. "Indeterminate linear system" from a numerically poor
            system), with the factorization in use; under ``"auto"`` Cholesky's
            failure is not raised but repaired by a rebuild with QR (see the
            class), so this means QR failed too. iSAM2 has then taken part of the update and cannot be
            repaired: the message says so (and which key gtsam named), and this
            solver refuses every later update, copy and covariance (its keys,
            factors and estimates stay those from before the update). A caller
            that needs an undo keeps a :meth:`copy` from before the update, as
            :class:`~mrslam.manager.MapManager` does.
        """
        self._check_usable("update")
        where = "IncrementalSolver.update"
        if not isinstance(factors, Mapping):
            raise TypeError(f"{where}: factors must be a mapping of factor ids to PoseFactor, got {shown(factors)}")
        if iterate is not None and not isinstance(iterate, bool):
            raise TypeError(f"{where}: iterate must be None, True or False, got {shown(iterate)}")
        if isinstance(remove, (str, bytes)) or not isinstance(remove, Iterable):  # remove=5 was "'int' ... not iterable"
            raise TypeError(f"{where}: remove must be an iterable of factor ids, got {shown(remove)}")
        remove = list(remove)
        for fid, f in factors.items():
            if not is_integer(fid):
                raise TypeError(f"{where}: factor ids must be integers, got {shown(fid)}")
            if not isinstance(f, PoseFactor):
                raise TypeError(f"{where}: factor {fid} must be a PoseFactor, got {shown(f)}")
            if fid in self._factors:
                raise ValueError(f"{where}: factor id {fid} already in the solver")
        removed: set[int] = set()
        for fid in remove:
            if not is_integer(fid):
                raise TypeError(f"{where}: remove must hold factor ids (integers), got {shown(fid)}")
            if fid in removed:
                raise ValueError(f"{where}: factor id {fid} is twice in remove")
            if fid not in self._factors:
                raise KeyError(f"{where}: factor id {fid} not in the solver")
            removed.add(fid)
        _check_initial(initial, where)
        for k in initial:
            if k in self._index:
                raise ValueError(f"{where}: initial value for key {k!r}, which is already in the solver (initial values are for new keys)")
        used: set[Hashable] = set()
        closes_loop = False
        for fid, f in factors.items():
            missing = [k for k in f.keys if k not in self._index and k not in initial]
            if missing:
                raise KeyError(f"{where}: factor {fid} ({f.kind}) uses keys neither in the solver nor in initial: {missing}")
            used.update(f.keys)
            if f.b is not None and f.a in self._index and f.b in self._index:
                closes_loop = True
        unused = [k for k in initial if k not in used]
        if unused:
            raise ValueError(f"{where}: initial values for keys no new factor uses: {shown(unused)}")
        if remove:  # the graph may fall apart: look at all of it
            kept = [f for fid, f in self._factors.items() if fid not in removed]
            kept += factors.values()
            with_factor = {k for f in kept for k in f.keys}
            for k in [*self._index, *initial]:
                if k not in with_factor:
                    raise ValueError(f"{where}: key {k!r} would be left without any factor (removing factors {remove})")
            lost = _unanchored(kept, [*self._index, *initial])
            because = f" (removing factors {remove})"
        else:  # new factors only: each part of the graph already holds a prior
            lost = _unanchored(factors.values(), initial, self._index)
            because = ""
        if lost is not None:
            raise ValueError(
                f"{where}: key {lost!r} would have no chain of factors to a prior{because}: iSAM2 cannot fix its pose"
            )

        # checked: build the update, then change iSAM2, then (once it took the update) the tables
        index = dict(self._index)
        for k in initial:
            index[k] = len(index)
        values = gtsam.Values()
        for k in initial:
            values.insert(index[k], initial[k])
        graph = gtsam.NonlinearFactorGraph()
        for f in factors.values():
            graph.add(gtsam_factor(f, index))
        extra = bool(iterate or (iterate is None and (closes_loop or remove)))
        try:
            result = self._isam.update(graph, values, [self._slot[fid] for fid in remove])
            self._isam_updates += 1
        except BaseException as e:  # KeyboardInterrupt too: iSAM2 may be half-way
            staying = {fid: f for fid, f in self._factors.items() if fid not in removed}
            self._rebuild_with_qr(e, index, {**staying, **factors}, initial, extra)
            return
        before = self._index
        gone = {fid: (self._slot[fid], self._factors[fid]) for fid in remove}
        self._index = index
        for fid, slot in zip(factors, result.getNewFactorsIndices()):
            self._slot[fid] = int(slot)
            self._factors[fid] = factors[fid]
        for fid in remove:
            del self._slot[fid]
            del self._factors[fid]
        try:
            if extra:
                for _ in range(self._settings.extra_iterations):
                    self._isam.update()
                    self._isam_updates += 1
            self._refresh()
        except BaseException as e:
            after = dict(self._factors)
            # the tables from before the update again: a solver that stays unusable keeps those
            self._index = before
            for fid in factors:
                del self._slot[fid]
                del self._factors[fid]
            for fid, (slot, f) in gone.items():
                self._slot[fid] = slot
                self._factors[fid] = f
            self._rebuild_with_qr(e, index, after, initial, extra)

    def _rebuild_with_qr(
        self,
        e: BaseException,
        index: Mapping[Hashable, int],
        factors: Mapping[int, PoseFactor],
        initial: Mapping[Any, gtsam.Pose2],
        iterate: bool,
    ) -> None:
        """After iSAM2 threw ``e`` in an update that would leave the solver with ``factors``.

        Under ``factorization="auto"`` with Cholesky, gtsam's failure (any plain
        RuntimeError, typically "Indeterminate linear system") rebuilds this solver with QR: every factor, linearized at
        the last estimate and ``initial`` (the update's new keys), one batch
        factorization, then the update's extra iterations if it had them.
        Otherwise, or when QR fails too, :meth:`_failed`.
        """
        if type(e) is not RuntimeError or self._qr or self._settings.factorization != "auto":
            self._failed(e, index)
        try:
            qr = self._with_qr(index, factors, initial, iterate)
        except BaseException as again:
            self._failed(_gtsam_cause(again), index, "with Cholesky, then with QR after a rebuild")
        self._adopt(qr)

    def _with_qr(
        self,
        index: Mapping[Hashable, int],
        factors: Mapping[int, PoseFactor],
        initial: Mapping[Any, gtsam.Pose2],
        iterate: bool,
    ) -> "IncrementalSolver":
        """A new QR solver holding ``factors``, linearized at this solver's estimate and ``initial``
        (this solver is not changed: :meth:`_adopt` takes the new one's state)."""
        qr = IncrementalSolver(*self._settings._replace(factorization="qr"))
        # given in index order, the keys get the same numbers in the rebuilt solver,
        # so a "variable n" in QR's failure names the same key as in ``index``
        start = {**self._estimate, **initial}
        start = {k: start[k] for k in sorted(index, key=index.__getitem__)}
        qr.update(factors, start, iterate=iterate)
        return qr

    def _adopt(self, qr: "IncrementalSolver") -> None:
        """Take the state of ``qr`` (from :meth:`_with_qr`): this solver factors with QR from now on."""
        self._isam, self._index, self._slot, self._isam_updates = qr._isam, qr._index, qr._slot, qr._isam_updates
        self._factors, self._estimate, self._qr = qr._factors, qr._estimate, True

    def _failed(self, e: BaseException, index: Mapping[Hashable, int], how: str = "") -> NoReturn:
        """Mark this solver unusable after iSAM2 threw ``e`` (during an update), and raise.

        gtsam's failures (a plain RuntimeError) become a RuntimeError that says
        so (and ``how``: which factorizations were tried), names the key gtsam
        means by "variable n" and how to undo; anything else is raised as it is.
        """
        reason = first_paragraph(e)
        self._failure = reason
        if type(e) is not RuntimeError:
            raise e
        m = re.search(r"variable (\d+)", reason)
        names = {i: k for k, i in index.items()}
        text = reason.rstrip(".")
        if m and int(m.group(1)) in names:
            text += f", key {names[int(m.group(1))]!r}"
        raise RuntimeError(
            f"IncrementalSolver.update: iSAM2 failed{' ' + how if how else ''}: {text}; it took part of the update, so this solver"
            " is unusable now (undo with a copy() taken before the update)"
        ) from e

    def _refresh(self) -> None:
        est = self._isam.calculateEstimate()
        self._estimate = {k: est.atPose2(i) for k, i in self._index.items()}


def _gtsam_cause(e: BaseException) -> BaseException:
    """gtsam's own error behind ``e``: a QR solver's failed update wraps it in its RuntimeError."""
    return e.__cause__ if type(e) is RuntimeError and e.__cause__ is not None else e


def _rebuilt_solver(
    settings: tuple,
    factors: Mapping[int, PoseFactor],
    estimates: Mapping[Any, gtsam.Pose2],
    linearized: Mapping[Any, gtsam.Pose2],
    qr: bool = False,
    updates: int | None = None,
) -> IncrementalSolver:
    """An :class:`IncrementalSolver` with these factors, linearized where the pickled one was
    (pickle's way back), factoring as it did (``qr``: it used QR); its reads give the pickled
    estimates. A pickle from before ``factorization`` existed (three settings, no ``qr``) loads
    as ``"auto"`` with Cholesky. ``updates``: how many updates the pickled iSAM2 had counted
    (a pickle from before it was saved counts afresh)."""
    threshold, skip, extra, factorization = (*settings, "auto")[:4]
    solver = IncrementalSolver(threshold, skip, extra, factorization="qr" if qr else factorization)
    solver._settings = SolverSettings(threshold, skip, extra, factorization)
    if factors:
        if updates:
            # empty updates of the still empty iSAM2 (nothing to relinearize) first, so the
            # batch factorization below is its update number `updates` modulo the skip
            for _ in range((updates - 1) % skip):
                solver._isam.update()
        solver.update(factors, linearized, iterate=False)  # one batch factorization at that point
        if updates and solver._qr and not qr:
            # Cholesky failed and the update rebuilt the solver with QR, unpadded: rebuild with
            # QR from the start, padded (else the copy would relinearize out of step again)
            return _rebuilt_solver(settings, factors, estimates, linearized, True, updates)
        solver._estimate = {k: gtsam.Pose2(p) for k, p in estimates.items()}
        if updates:
            solver._isam_updates = updates
    return solver


def batch_solve(
    factors: Iterable[PoseFactor], initial: Mapping[Any, gtsam.Pose2]
) -> tuple[dict[Any, gtsam.Pose2], float]:
    """Solve a pose graph from scratch with Levenberg–Marquardt: (estimates, seconds).

    The reference point for timings: a full batch solve of everything.

    Raises
    ------
    TypeError, ValueError, KeyError
        The checks of :meth:`IncrementalSolver.update`, before gtsam sees
        anything: a factor not a ``PoseFactor`` (``factors[i]``), an initial
        value not a finite ``gtsam.Pose2``, a factor key without an initial
        value (KeyError), an initial value no factor uses, a key without a
        chain of factors to a prior (its pose would be arbitrary: LM returns
        the initial guess).
    RuntimeError
        gtsam failed (e.g. an indeterminate system), or Levenberg-Marquardt did
        not converge within its iterations with Cholesky, then again with QR.

    Examples
    --------
    >>> import gtsam
    >>> from mrslam.backend.factors import PoseFactor
    >>> prior = PoseFactor("prior", "a", None, np.zeros(3), np.eye(3) * 1e-6)
    >>> step = PoseFactor("branch", "a", "b", np.array([1.0, 0, 0]), np.eye(3) * 0.01)
    >>> poses, seconds = batch_solve([prior, step], {"a": gtsam.Pose2(), "b": gtsam.Pose2(0.8, 0.1, 0.0)})
    >>> round(poses["b"].x(), 6), seconds >= 0
    (1.0, True)
    >>> batch_solve([prior, step], {"a": gtsam.Pose2()})
    Traceback (most recent call last):
    ...
    KeyError: "batch_solve: factors[1] (branch) uses keys without an initial value: ['b']"
    """
    t0 = time.perf_counter()
    where = "batch_solve"
    factors = list(factors)
    for i, f in enumerate(factors):
        if not isinstance(f, PoseFactor):
            raise TypeError(f"{where}: factors[{i}] must be a PoseFactor, got {shown(f)}")
    _check_initial(initial, where)
    used: set[Hashable] = set()
    for i, f in enumerate(factors):
        missing = [k for k in f.keys if k not in initial]
        if missing:
            raise KeyError(f"{where}: factors[{i}] ({f.kind}) uses keys without an initial value: {missing}")
        used.update(f.keys)
    unused = [k for k in initial if k not in used]
    if unused:
        raise ValueError(f"{where}: initial values for keys no factor uses: {shown(unused)}")
    lost = _unanchored(factors, initial)
    if lost is not None:
        raise ValueError(f"{where}: key {lost!r} has no chain of factors to a prior: its pose is not determined")
    index = {k: i for i, k in enumerate(initial)}
    graph = gtsam.NonlinearFactorGraph()
    for f in factors:
        graph.add(gtsam_factor(f, index))
    values = gtsam.Values()
    for k, i in index.items():
        values.insert(i, initial[k])
    # Levenberg-Marquardt with Cholesky, then with QR if it did not converge: where Cholesky's
    # steps fail (their cost is inf), LM ran all its iterations and returned a point far from the
    # optimum with no error (helper-73's report; iSAM2 under "auto" solved the same problem)
    for solver in ("MULTIFRONTAL_CHOLESKY", "MULTIFRONTAL_QR"):
        params = gtsam.LevenbergMarquardtParams()
        params.setLinearSolverType(solver)
        optimizer = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
        result = optimizer.optimize()
        if optimizer.iterations() < params.getMaxIterations():
            break
    else:
        raise RuntimeError(
            f"{where}: Levenberg-Marquardt did not converge in {params.getMaxIterations()} iterations, neither with "
            f"Cholesky nor with QR (graph error {graph.error(result):.6g})"
        )
    out = {k: result.atPose2(i) for k, i in index.items()}
    return out, time.perf_counter() - t0
