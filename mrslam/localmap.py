"""Local maps: hierarchical SLAM's lower level.

A :class:`LocalMap` is one statistically independent submap, expressed in its
own reference frame (the first pose of its segment, at the origin). Its
``to_next`` transform carries that reference to the next map's reference (the
last pose of the segment), which is what becomes a branch of the map graph.

:func:`build_local_maps` (this module) turns a data set into local maps: it
cuts the run by distance travelled and solves each segment as its own small
SLAM problem with gtsam (this module is gtsam's adapter for the lower level).
The datasets live in :mod:`mrslam.datasets`, the multi-robot dealing in
:mod:`mrslam.protocol`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from .checks import MAX_NUMBER, NeedsPickleProtocol2, check_callback, is_integer, is_positive_real, shown
from .errors import DataError, first_paragraph
from .keys import MapKey

if TYPE_CHECKING:  # pragma: no cover
    from .datasets import Dataset

__all__ = ["LocalMap", "Segment", "segment_run", "build_local_maps", "REFERENCE_PRIOR_SIGMA"]

#: Standard deviation (m, m, rad) of the prior that pins a segment's first pose
#: to the origin: tight, so the map's covariances are relative to its reference.
REFERENCE_PRIOR_SIGMA = 1e-6


@dataclass(frozen=True, eq=False)
class LocalMap(NeedsPickleProtocol2):
    """One local map, in its own reference frame.

    Attributes
    ----------
    robot : int
        The robot (1-based) that built the map.
    index : int
        Position of the map in that robot's run (0-based).
    key : MapKey
        ``MapKey(robot, index)``.
    to_next : gtsam.Pose2
        Pose of the next map's reference in this map's reference (``aTb``).
    to_next_covariance : numpy.ndarray, shape (3, 3)
        Covariance of ``to_next`` in gtsam's Pose2 tangent order (x, y, theta),
        right perturbation ``to_next * Exp(d)``: x and y in the frame of the next
        map's reference (as gtsam's ``Marginals`` give it for the segment's last pose).
    trees : numpy.ndarray, shape (k, 2)
        Tree positions in this map's frame.
    tree_covariances : numpy.ndarray, shape (k, 2, 2)
        Marginal covariance of each tree position, in this map's frame.
    tree_ids : numpy.ndarray, shape (k,), int
        Data-set ids of the trees (known data association).
    trajectory : numpy.ndarray, shape (p, 3)
        The segment's poses (x, y, theta) in this map's frame; row 0 is the origin
        (:meth:`MapManager.submit <mrslam.manager.MapManager.submit>` refuses one
        more than 1e-3 m or rad from it).
    distance : float
        Distance travelled in the segment, metres.
    pose_ids : tuple[int, int]
        Data-set ids of the segment's first and last pose.

    Notes
    -----
    The arrays of the maps :func:`build_local_maps` gives are read-only, and
    so are those of a copy made by ``pickle`` or ``copy.deepcopy``.

    Examples
    --------
    >>> from mrslam.datasets import synthetic_park
    >>> run = synthetic_park(robots=1, seed=1, distance=45.0).runs[0]
    >>> m = build_local_maps(run, keep_remainder=False)[0]
    >>> m.key, m.pose_ids, round(m.distance, 1)
    (MapKey(robot=1, index=0), (0, 41), 40.9)
    >>> m.trees.shape == (len(m.tree_ids), 2), m.tree_covariances.shape[1:]
    (True, (2, 2))
    >>> bool(np.allclose(m.trajectory[-1], [m.to_next.x(), m.to_next.y(), m.to_next.theta()]))
    True
    """

    robot: int
    index: int
    key: MapKey
    to_next: object  # gtsam.Pose2 (typed loosely so this module does not import gtsam)
    to_next_covariance: np.ndarray
    trees: np.ndarray
    tree_covariances: np.ndarray
    tree_ids: np.ndarray
    trajectory: np.ndarray
    distance: float
    pose_ids: tuple[int, int] = field(default=(-1, -1))

    def __repr__(self) -> str:
        # the arrays would print in full (a trajectory of a few hundred rows): their shapes instead.
        # Any field may hold anything (a map that submit() is about to refuse), so nothing here raises.
        def shown(v: Any) -> str:
            try:
                if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
                    return f"{v:.6g}" if isinstance(v, (float, np.floating)) else str(int(v))
                return " ".join(repr(v).split())
            except Exception:
                return f"<{type(v).__name__}>"

        def shape(a: Any) -> str:
            return ("x".join(map(str, a.shape)) or "0-d") if isinstance(a, np.ndarray) else type(a).__name__

        try:
            pose = f"({self.to_next.x():.6g}, {self.to_next.y():.6g}, {self.to_next.theta():.6g})"  # type: ignore[attr-defined]
        except Exception:
            pose = shown(self.to_next)
        try:
            key = str(self.key)
        except Exception:
            key = shown(self.key)
        arrays = ", ".join(f"{name} {shape(getattr(self, name))}" for name in _ARRAY_FIELDS)
        return (
            f"LocalMap({key}, robot={shown(self.robot)}, index={shown(self.index)}, to_next={pose}, "
            f"distance={shown(self.distance)}, pose_ids={shown(self.pose_ids)}; shapes: {arrays})"
        )

    def __reduce__(self):
        # pickle and deepcopy give arrays back writable: rebuild the copy with read-only
        # ones (as the report types do), so a copy is as frozen as the map it copies
        return (_restored, tuple(getattr(self, f.name) for f in fields(self)))


#: The array fields of :class:`LocalMap` (read-only in every map :func:`build_local_maps` gives, and in copies).
_ARRAY_FIELDS = ("to_next_covariance", "trees", "tree_covariances", "tree_ids", "trajectory")


def _restored(*values: Any) -> LocalMap:
    """A :class:`LocalMap` from its field values (pickle's and deepcopy's way back), arrays read-only.

    A writable array is copied before it is frozen: a shallow ``copy.copy`` passes the
    original's own arrays, which must stay as they were.
    """
    m = LocalMap(*values)
    for name in _ARRAY_FIELDS:
        a = getattr(m, name)
        if isinstance(a, np.ndarray) and a.flags.writeable:
            a = a.copy()
            a.setflags(write=False)
            object.__setattr__(m, name, a)
    return m


@dataclass(frozen=True)
class Segment:
    """A stretch of a run: poses ``start..end`` (indices into the data set, inclusive).

    Consecutive segments share their boundary pose (``end`` of one is
    ``start`` of the next). ``full`` is False for the short remainder at the
    end of a run.

    Examples
    --------
    >>> from mrslam.datasets import synthetic_park
    >>> segments = segment_run(synthetic_park(robots=1, distance=100.0).runs[0], 40.0)
    >>> [(s.start, s.end, s.full) for s in segments]
    [(0, 40, True), (40, 81, True), (81, 100, False)]
    >>> [round(s.distance, 1) for s in segments]
    [40.0, 40.9, 18.6]
    """

    start: int
    end: int
    distance: float
    full: bool


def segment_run(data: "Dataset", segment_length: float = 40.0) -> list[Segment]:
    """Cut a run into segments of ``segment_length`` metres of travel.

    A segment ends at the first pose whose distance travelled since the
    segment's first pose is at least ``segment_length`` (paper, section V:
    "the distance travelled by the vehicle is 40 m"). What is left at the end
    (shorter, at least one odometry step) is a last segment with ``full=False``.

    Parameters
    ----------
    data : Dataset
    segment_length : float
        Metres of travel per segment: a finite real number > 0 (numpy scalars
        too; not a bool).

    Returns
    -------
    list[Segment]

    Raises
    ------
    ValueError
        If ``segment_length`` is not a finite real number > 0.

    Examples
    --------
    >>> from mrslam.datasets import Dataset, make_observations
    >>> d = Dataset("line", "doctest", list(range(6)), [[1.0, 0, 0]] * 5,
    ...             np.tile(np.eye(3), (5, 1, 1)), make_observations([], [], [], [], [], []))
    >>> [(s.start, s.end, s.full) for s in segment_run(d, 2.0)]
    [(0, 2, True), (2, 4, True), (4, 5, False)]
    """
    if not is_positive_real(segment_length):
        raise ValueError(f"segment_length must be a positive number of metres, got {segment_length!r}")
    segment_length = float(segment_length)
    cum = data.cumulative_distance()
    n = len(cum)
    segments: list[Segment] = []
    start = 0
    while start < n - 1:
        end = int(np.searchsorted(cum, cum[start] + segment_length, side="left"))
        if end >= n:
            segments.append(Segment(start, n - 1, float(cum[-1] - cum[start]), False))
            break
        end = max(end, start + 1)
        segments.append(Segment(start, end, float(cum[end] - cum[start]), True))
        start = end
    return segments


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


def _symmetric(c: np.ndarray) -> np.ndarray:
    return 0.5 * (c + c.T)


class _NoiseCache:
    """Share noise models between factors with the same sigmas (most of them)."""

    def __init__(self, gtsam: Any) -> None:
        self._gtsam = gtsam
        self._models: dict = {}

    def pose(self, cov: np.ndarray):
        key = cov.tobytes()
        model = self._models.get(key)
        if model is None:
            if np.count_nonzero(cov - np.diag(np.diag(cov))) == 0:
                model = self._gtsam.noiseModel.Diagonal.Variances(np.diag(cov).copy())
            else:
                model = self._gtsam.noiseModel.Gaussian.Covariance(np.array(cov))
            self._models[key] = model
        return model

    def bearing_range(self, bearing_sigma: float, range_sigma: float):
        key = (bearing_sigma, range_sigma)
        model = self._models.get(key)
        if model is None:
            model = self._gtsam.noiseModel.Diagonal.Sigmas(np.array([bearing_sigma, range_sigma]))
            self._models[key] = model
        return model


def _solve_segment(
    gtsam, data: "Dataset", seg: Segment, obs: np.ndarray, noise: _NoiseCache, robot: int, index: int, odo_var: float
):
    """Solve one segment as its own SLAM problem; return its :class:`LocalMap`.

    ``odo_var`` multiplies the data set's odometry covariances (the square of
    ``odometry_sigma_scale``).
    """
    X = lambda i: gtsam.symbol("x", i)  # noqa: E731  (local pose index within the segment)
    L = lambda t: gtsam.symbol("l", t)  # noqa: E731  (data-set tree id)
    p = seg.end - seg.start + 1
    steps = data.odometry[seg.start : seg.end]
    graph = gtsam.NonlinearFactorGraph()
    initial = gtsam.Values()

    graph.add(
        gtsam.PriorFactorPose2(X(0), gtsam.Pose2(), gtsam.noiseModel.Isotropic.Sigma(3, REFERENCE_PRIOR_SIGMA))
    )
    from .datasets import se2  # pure numpy

    guess = se2.dead_reckon(steps)  # a good initial guess: LM converges in a few iterations
    for j in range(p - 1):
        graph.add(
            gtsam.BetweenFactorPose2(
                X(j), X(j + 1), gtsam.Pose2(*steps[j]), noise.pose(data.odometry_covariances[seg.start + j] * odo_var)
            )
        )
    for j in range(p):
        initial.insert(X(j), gtsam.Pose2(*guess[j]))

    seen: dict[int, tuple[float, float]] = {}
    for o in obs:
        j = int(o["pose"]) - seg.start
        tree = int(o["tree"])
        b, r = float(o["bearing"]), float(o["range"])
        graph.add(
            gtsam.BearingRangeFactor2D(
                X(j), L(tree), gtsam.Rot2(b), r, noise.bearing_range(float(o["bearing_sigma"]), float(o["range_sigma"]))
            )
        )
        if tree not in seen:
            x, y, th = guess[j]
            seen[tree] = (x + r * math.cos(th + b), y + r * math.sin(th + b))
    tree_ids = np.array(sorted(seen), dtype=np.int64)
    for t in tree_ids:
        initial.insert(L(int(t)), gtsam.Point2(*seen[int(t)]))

    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(50)
    params.setRelativeErrorTol(1e-10)
    params.setAbsoluteErrorTol(1e-10)
    try:
        result = gtsam.LevenbergMarquardtOptimizer(graph, initial, params).optimize()
        marginals = gtsam.Marginals(graph, result)
        last_cov = marginals.marginalCovariance(X(p - 1))
        tree_covs = [marginals.marginalCovariance(L(int(t))) for t in tree_ids]
    except RuntimeError as exc:  # gtsam reports an indeterminate system this way
        raise DataError(
            f"{data.name} ({data.source}): local map {index} (poses {int(data.pose_ids[seg.start])}.."
            f"{int(data.pose_ids[seg.end])}) cannot be solved: {first_paragraph(exc)}"
        ) from exc

    ref = result.atPose2(X(0))  # at the origin up to the prior's 1e-6
    to_next = ref.between(result.atPose2(X(p - 1)))
    trajectory = np.empty((p, 3))
    for j in range(p):
        q = ref.between(result.atPose2(X(j)))
        trajectory[j] = (q.x(), q.y(), q.theta())
    trees = np.empty((len(tree_ids), 2))
    for i, t in enumerate(tree_ids):
        trees[i] = ref.transformTo(result.atPoint2(L(int(t))))
    tree_ids.setflags(write=False)
    return LocalMap(
        robot=robot,
        index=index,
        key=MapKey(robot, index),
        to_next=to_next,
        to_next_covariance=_readonly(_symmetric(np.asarray(last_cov))),
        trees=_readonly(trees.reshape(-1, 2)),
        tree_covariances=_readonly(np.array([_symmetric(np.asarray(c)) for c in tree_covs]).reshape(-1, 2, 2)),
        tree_ids=tree_ids,
        trajectory=_readonly(trajectory),
        distance=float(seg.distance),
        pose_ids=(int(data.pose_ids[seg.start]), int(data.pose_ids[seg.end])),
    )


def build_local_maps(
    data: "Dataset",
    segment_length: float = 40.0,
    robot: int = 1,
    progress: Callable[[int, int], None] | None = None,
    *,
    keep_remainder: bool = True,
    odometry_sigma_scale: float = 1.0,
    max_maps: int | None = None,
) -> list[LocalMap]:
    """Cut a run into local maps and solve each as its own SLAM problem.

    Each segment (see :func:`segment_run`) becomes a factor graph of its poses
    and the trees sighted from them: a tight prior puts the first pose (the
    map's reference) at the origin, ``BetweenFactorPose2`` odometry links the
    poses and ``BearingRangeFactor2D`` the sightings. Levenberg-Marquardt from
    the dead-reckoned guess solves it; ``gtsam.Marginals`` gives the
    covariances. Segments share their boundary pose but no measurement (the
    sightings taken at a boundary pose belong to the segment it starts), so
    the maps are statistically independent, as hierarchical SLAM requires.

    Parameters
    ----------
    data : Dataset
        One robot's run.
    segment_length : float
        Metres of travel per local map (the paper uses 40 m): a finite real
        number > 0 (numpy scalars too; not a bool).
    robot : int
        Robot number written into each map's ``robot`` and ``key``: an
        integer >= 1 (not a bool).
    progress : callable(done, total), optional
        Called after each map is built; ``total`` is the number of maps this
        call builds.
    keep_remainder : bool
        Whether the short stretch left at the end of the run (less than
        ``segment_length``) becomes a last, shorter map: a bool (numpy's
        too; not ``"no"``, not 0).
    odometry_sigma_scale : float
        Multiplies the standard deviations of the data set's odometry (its
        covariances by the square) in every segment's problem: a finite real
        number > 0 (numpy scalars too; not a bool). 1 uses the data
        set's own noise; Victoria Park's file states noise about ten times
        smaller than the drift its runs show, and its configuration sets 10
        (README, "Data and local maps": calibrated on same-robot revisits).
    max_maps : int, optional
        Build only the first ``max_maps`` maps of the run (a non-negative
        integer; ``None``: all). Each map is solved on its own, so these are
        exactly the first maps a full build gives; the rest are never solved.

    Returns
    -------
    list[LocalMap]
        Maps ``index = 0, 1, ...`` in the order of the run. Arrays are read-only.

    Raises
    ------
    DataError
        If a segment's problem is indeterminate.
    TypeError
        If ``data`` is not a :class:`~mrslam.datasets.Dataset` (a synthetic
        park's runs are, the park is not), or ``progress`` is neither None nor
        a callable of two arguments; before any map is solved.
    ValueError
        If ``segment_length`` or ``odometry_sigma_scale`` is not a finite
        real number > 0 (a bool is not), ``odometry_sigma_scale`` squared is
        not finite and positive, ``robot`` is not an integer in [1, 10**18),
        ``max_maps`` is neither None nor an integer >= 0, or
        ``keep_remainder`` is not a bool.

    Notes
    -----
    Linear in the length of the run: each segment is solved independently,
    in time roughly linear in its poses and sightings. Victoria Park (about
    100 maps of 40 m) takes about a second (see ``scripts/bench_localmaps.py``).

    Examples
    --------
    >>> from mrslam.datasets import synthetic_park
    >>> run = synthetic_park(robots=1, seed=1, distance=85.0).runs[0]
    >>> maps = build_local_maps(run, segment_length=40.0, keep_remainder=False)
    >>> [str(m.key) for m in maps], [round(m.distance) for m in maps]
    (['r1:0', 'r1:1'], [40, 40])
    >>> maps[0].trajectory[0].round(6).tolist()
    [0.0, 0.0, 0.0]
    """
    import gtsam

    scale = odometry_sigma_scale
    if not is_positive_real(scale):
        raise ValueError(f"odometry_sigma_scale must be a positive number, got {scale!r}")
    from .datasets.dataset import Dataset

    if not isinstance(data, Dataset):  # a SyntheticPark failed later: "no attribute 'cumulative_distance'"
        runs = " (one robot's run: take its .runs[i])" if hasattr(data, "runs") else ""
        raise TypeError(f"build_local_maps: data must be a Dataset{runs}, got {type(data).__name__}")
    check_callback("build_local_maps", "progress", progress, "(done, total)")
    if not is_integer(robot) or robot < 1:
        raise ValueError(f"robot must be an integer >= 1, got {robot!r}")
    if robot > MAX_NUMBER:  # what submit takes; it refused the maps only after they were all solved
        raise ValueError(f"robot numbers have at most 18 digits (at most {MAX_NUMBER:,})")
    if max_maps is not None and (not is_integer(max_maps) or max_maps < 0):
        raise ValueError(f"max_maps must be None or an integer >= 0, got {max_maps!r}")
    if not isinstance(keep_remainder, (bool, np.bool_)):  # "no" is truthy: it must not mean yes
        raise ValueError(f"keep_remainder must be a bool, got {shown(keep_remainder)}")
    variance_scale = float(scale) * float(scale)  # not ** 2: that raises OverflowError instead of giving inf
    if not 0.0 < variance_scale < math.inf:
        raise ValueError(f"odometry_sigma_scale {scale!r}: its square (the covariance factor) is not finite, > 0")
    segments = segment_run(data, segment_length)
    obs = data.observations
    # Sightings at pose i go to the segment with start <= i < next start; the run's last pose to the last segment.
    bounds = np.array([s.start for s in segments] + [data.num_poses], dtype=np.int64)
    cut = np.searchsorted(obs["pose"], bounds, side="left")
    parts = [(seg, obs[cut[k] : cut[k + 1]]) for k, seg in enumerate(segments) if keep_remainder or seg.full]
    if max_maps is not None:
        parts = parts[: int(max_maps)]
    noise = _NoiseCache(gtsam)
    maps: list[LocalMap] = []
    total = len(parts)
    for k, (seg, seg_obs) in enumerate(parts):
        maps.append(_solve_segment(gtsam, data, seg, seg_obs, noise, int(robot), k, variance_scale))
        if progress is not None:
            progress(k + 1, total)
    return maps
