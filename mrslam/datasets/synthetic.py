"""A synthetic multi-robot park with ground truth.

Victoria Park has no ground truth, so accuracy cannot be measured on it. The
synthetic park is a bounded rectangle of trees in which several robots drive
smooth random runs (steering back inside near the edge, so runs revisit
places and cross each other). Each run is a :class:`~mrslam.datasets.Dataset`
in exactly the form the Victoria Park reader produces: noisy odometry and
noisy bearing/range tree sightings with known data association; the true
poses and tree positions are kept alongside in one world frame.

Noise follows the measurement models the local-map builder uses, so
estimates should be consistent with their covariances: odometry is
``true_step * Exp(n)`` with ``n ~ N(0, diag(odometry_sigmas)^2)`` (gtsam's
``BetweenFactorPose2`` convention), bearing and range get independent
Gaussian noise. Everything is drawn from ``numpy.random.default_rng(seed)``
streams, so a seed fixes the park.
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np

from ..checks import is_integer, is_positive_real
from . import se2
from .dataset import Dataset, make_observations

__all__ = ["SyntheticPark", "synthetic_park", "poses_problem", "MAX_ROBOTS", "MAX_TREES", "MAX_POSES", "MAX_TOTAL_POSES"]

#: Most robots in a park (the built-in configurations have up to 8). All runs are built at
#: once, so their memory adds up: ``robots x`` a run's (see :data:`MAX_POSES`).
MAX_ROBOTS = 1_000
#: Most trees in a park (the built-in configurations have up to 600, the benchmarks 10,000).
#: Every observing pose is tested against every tree: time grows as ``trees x poses``.
MAX_TREES = 1_000_000
#: Most poses in one robot's run, ``max(1, round(distance / step_length)) + 1`` (the built-in
#: configurations give up to 2,001): a run that long takes about a minute and 1.5 GB to
#: generate (default park), and every robot has one.
MAX_POSES = 2_000_000
#: Most poses of all runs together, ``robots x`` a run's poses: the runs are built at once
#: (about 750 bytes a pose, so some 3 GB at the limit); 1,000 robots of 2,000,000 poses would be 1.5 TB.
MAX_TOTAL_POSES = 4_000_000


@dataclass(frozen=True, eq=False)
class SyntheticPark:
    """Runs of several robots in one park, with the ground truth.

    Attributes
    ----------
    runs : tuple[Dataset, ...]
        One run per robot; ``runs[r - 1]`` is robot ``r``'s. Pose ids are
        ``0..n-1`` within each run; tree ids are the park's (shared by all runs).
    true_poses : tuple[numpy.ndarray, ...]
        ``true_poses[r - 1]`` is ``(n, 3)``: robot ``r``'s true poses in the world frame.
    true_trees : numpy.ndarray, shape (T, 2)
        True tree positions in the world frame, row ``i`` for ``tree_ids[i]``.
    tree_ids : numpy.ndarray, shape (T,), int
        Ids of the trees.
    size : tuple[float, float]
        Width and height of the park, metres; the world frame has its origin
        at the park's lower-left corner.
    seed : int
        The seed that generated it.

    Examples
    --------
    >>> park = synthetic_park(robots=2, seed=3, distance=100.0)
    >>> park.robots, park.size, park.true_trees.shape
    (2, (160.0, 120.0), (200, 2))
    >>> [run.num_poses for run in park.runs] == [len(truth) for truth in park.true_poses]
    True
    >>> park.true_poses[1][0].round(2).tolist()  # robot 2's true start (x, y, theta), world frame
    [22.23, 23.51, 2.72]
    """

    runs: tuple[Dataset, ...]
    true_poses: tuple[np.ndarray, ...]
    true_trees: np.ndarray
    tree_ids: np.ndarray
    size: tuple[float, float]
    seed: int

    @property
    def robots(self) -> int:
        """Number of robots (runs)."""
        return len(self.runs)

    def tree_positions(self) -> dict[int, np.ndarray]:
        """``{tree_id: (2,) true position}`` in the world frame."""
        return {int(t): self.true_trees[i] for i, t in enumerate(self.tree_ids)}


def _positive(name: str, v: object) -> float:
    if not is_positive_real(v):
        raise ValueError(f"synthetic_park: {name} must be a finite number > 0, got {v!r}")
    return float(v)


def _positive_tuple(name: str, v: object, n: int, what: str) -> tuple[float, ...]:
    items: tuple | None
    try:
        items = tuple(v) if not isinstance(v, (str, bytes)) else None  # type: ignore[arg-type]
    except TypeError:  # not iterable
        items = None
    if items is None or len(items) != n or not all(is_positive_real(x) for x in items):
        raise ValueError(f"synthetic_park: {name} must be {n} finite numbers > 0 ({what}), got {v!r}")
    return tuple(float(x) for x in items)


def _integer(name: str, v: object, low: int, high: int | None = None) -> int:
    if not is_integer(v) or v < low or (high is not None and v > high):
        if high is not None:
            kind = f"an integer in [{low}, {high}]"
        else:
            kind = "a positive integer" if low == 1 else f"an integer >= {low}"
        raise ValueError(f"synthetic_park: {name} must be {kind}, got {v!r}")
    return int(v)


def poses_problem(distance: float, step_length: float, robots: int = 1) -> str | None:
    """Why ``distance`` and ``step_length`` give runs too long to build, or None.

    A run has ``max(1, round(distance / step_length)) + 1`` poses: at most
    :data:`MAX_POSES` each, and at most :data:`MAX_TOTAL_POSES` for the
    ``robots`` runs together. The message names the settings, says how many
    poses they give and the limit, and what to change.

    Examples
    --------
    >>> poses_problem(620.0, 1.0) is None
    True
    >>> poses_problem(1e13, 1.0)
    'distance = 1e+13 m at step_length = 1 m gives 10,000,000,000,001 poses per robot, more than the 2,000,000 ...'
    >>> poses_problem(1e6, 1.0, robots=6)
    'robots = 6 runs of 1,000,001 poses (distance = 1000000 m at step_length = 1 m) give 6,000,006 poses, ...'
    """
    ratio = float(distance) / float(step_length)  # inf, not an error, when it overflows
    poses = max(1, round(ratio)) + 1 if math.isfinite(ratio) else math.inf
    if poses > MAX_POSES:
        count = f"{poses:,}" if poses < 10**18 else f"about {poses:.3g}" if poses < math.inf else "over 1e+308"
        return (
            f"distance = {distance:.10g} m at step_length = {step_length:.10g} m gives {count} poses per robot, "
            f"more than the {MAX_POSES:,} allowed (MAX_POSES); give a shorter distance or a longer step_length"
        )
    if robots * poses > MAX_TOTAL_POSES:
        return (
            f"robots = {robots} runs of {poses:,} poses (distance = {distance:.10g} m at step_length = "
            f"{step_length:.10g} m) give {robots * poses:,} poses, more than the {MAX_TOTAL_POSES:,} allowed "
            f"in all (MAX_TOTAL_POSES); give fewer robots, a shorter distance or a longer step_length"
        )
    return None


def _drive(rng, start, steps: int, step_length: float, size, margin: float, turn_sigma: float) -> np.ndarray:
    """True relative steps of a smooth random drive that stays inside the park."""
    width, height = size
    centre = np.array([width / 2.0, height / 2.0])
    pose = np.array(start, dtype=float)
    rel = np.empty((steps, 3))
    omega = 0.0
    for i in range(steps):
        omega = 0.9 * omega + rng.normal(0.0, turn_sigma)
        x, y, th = pose
        if x < margin or y < margin or x > width - margin or y > height - margin:
            # Near the edge: turn towards the centre (bounded turn rate).
            to_centre = np.arctan2(centre[1] - y, centre[0] - x)
            omega = float(np.clip(0.3 * se2.wrap_angle(to_centre - th), -0.25, 0.25))
        v = step_length * (1.0 + 0.1 * rng.uniform(-1.0, 1.0))
        rel[i] = (v, 0.0, float(np.clip(omega, -0.3, 0.3)))
        pose = se2.compose(pose, rel[i])
    return rel


#: (observing pose, tree) pairs tested at once by :func:`synthetic_park` (memory: ~40 bytes each).
_PAIRS_PER_CHUNK = 1 << 18


def synthetic_park(
    robots: int = 4,
    seed: int = 0,
    *,
    trees: int = 200,
    size: tuple[float, float] = (160.0, 120.0),
    distance: float = 620.0,
    step_length: float = 1.0,
    sensor_range: float = 20.0,
    field_of_view: float = np.pi,
    observe_every: int = 2,
    detection_probability: float = 0.9,
    odometry_sigmas: tuple[float, float, float] = (0.02, 0.01, 0.004),
    bearing_sigma: float = 0.02,
    range_sigma: float = 0.1,
) -> SyntheticPark:
    """Generate a park of trees and ``robots`` noisy runs through it.

    Parameters
    ----------
    robots : int
        Number of robots, each with its own run from its own (unknown to it)
        start; at most :data:`MAX_ROBOTS` (1,000).
    seed : int
        Seed; the same arguments give the same park, bit for bit.
    trees : int
        Number of trees, uniform in the park; at most :data:`MAX_TREES` (1,000,000).
    size : (float, float)
        Width and height of the park, metres.
    distance : float
        Approximate distance each robot drives, metres.
    step_length : float
        Mean distance between poses, metres (jittered by +-10 %). Each run has
        ``max(1, round(distance / step_length)) + 1`` poses, at most
        :data:`MAX_POSES` (2,000,000), and all runs together at most
        :data:`MAX_TOTAL_POSES` (4,000,000).
    sensor_range, field_of_view : float
        Trees closer than ``sensor_range`` m (and farther than 0.5 m: a trunk
        the robot is on is not a sighting) and within ``+-field_of_view / 2``
        of the heading can be seen.
    observe_every : int
        Sightings are taken at every ``observe_every``-th pose.
    detection_probability : float
        Chance that a visible tree is reported.
    odometry_sigmas : (float, float, float)
        Per-step odometry noise (x m, y m, theta rad), gtsam tangent order.
    bearing_sigma, range_sigma : float
        Sighting noise, radians and metres.

    Returns
    -------
    SyntheticPark

    Raises
    ------
    ValueError
        Naming the argument: ``robots``, ``trees`` and ``observe_every`` must
        be integers >= 1 and ``seed`` an integer >= 0 (Python or numpy
        integers; a bool or a float is refused, not truncated); ``size`` must
        be two and ``odometry_sigmas`` three finite numbers > 0; every other
        argument a finite number > 0 (numpy scalars too, not a bool), and
        ``detection_probability`` at most 1. Sizes beyond the limits above
        (``robots``, ``trees``, and the poses ``distance``, ``step_length``
        and ``robots`` give, see :func:`poses_problem`) are refused too,
        before anything is allocated.

    Examples
    --------
    >>> park = synthetic_park(robots=2, seed=3, distance=100.0)
    >>> park.robots, park.runs[0].num_poses > 90
    (2, True)
    >>> bool(np.allclose(park.runs[0].dead_reckoning()[0], 0.0))
    True
    """
    robots = _integer("robots", robots, 1, MAX_ROBOTS)
    seed = _integer("seed", seed, 0)
    trees = _integer("trees", trees, 1, MAX_TREES)
    observe_every = _integer("observe_every", observe_every, 1)
    width, height = _positive_tuple("size", size, 2, "width and height, metres")
    odometry_sigmas = _positive_tuple("odometry_sigmas", odometry_sigmas, 3, "x m, y m, theta rad")  # type: ignore[assignment]
    distance, step_length, sensor_range, field_of_view, bearing_sigma, range_sigma, detection_probability = (
        _positive(name, value)
        for name, value in (
            ("distance", distance), ("step_length", step_length), ("sensor_range", sensor_range),
            ("field_of_view", field_of_view), ("bearing_sigma", bearing_sigma), ("range_sigma", range_sigma),
            ("detection_probability", detection_probability),
        )
    )
    if detection_probability > 1:
        raise ValueError(f"synthetic_park: detection_probability must be in (0, 1], got {detection_probability!r}")
    too_long = poses_problem(distance, step_length, robots)
    if too_long:  # before anything is allocated: numpy would fail (or fill the memory) on it
        raise ValueError(f"synthetic_park: {too_long}")
    margin = min(15.0, width / 5.0, height / 5.0)
    seeds = np.random.SeedSequence(int(seed)).spawn(int(robots) + 1)

    world_rng = np.random.default_rng(seeds[0])
    tree_xy = world_rng.uniform([0.0, 0.0], [width, height], size=(int(trees), 2))
    tree_ids = np.arange(int(trees), dtype=np.int64)
    odo_sigmas = np.asarray(odometry_sigmas, dtype=float)
    odo_cov = np.diag(odo_sigmas**2)
    steps = max(1, int(round(distance / step_length)))

    runs, truths = [], []
    for r in range(1, int(robots) + 1):
        rng = np.random.default_rng(seeds[r])
        start = (
            rng.uniform(margin, width - margin),
            rng.uniform(margin, height - margin),
            rng.uniform(-np.pi, np.pi),
        )
        rel = _drive(rng, start, steps, step_length, (width, height), margin, turn_sigma=0.03)
        true = se2.dead_reckon(rel, start)
        noise = rng.normal(0.0, 1.0, size=rel.shape) * odo_sigmas
        measured = se2.compose(rel, se2.expmap(noise))

        observing = np.arange(0, len(true), min(int(observe_every), len(true)))  # numpy takes no step beyond int64
        trees_se2 = np.concatenate([tree_xy, np.zeros((len(tree_xy), 1))], axis=1)[None]
        # every (observing pose, tree) pair is tested, in chunks of poses so memory stays
        # O(chunk x trees + sightings); one uniform per pair in row-major order, drawn chunk
        # by chunk: the same numbers as one draw of the whole matrix, so the same park
        chunk = max(1, _PAIRS_PER_CHUNK // max(1, len(tree_xy)))
        parts = []
        for first in range(0, len(observing), chunk):
            rows = observing[first : first + chunk]
            local = se2.between(true[rows, None, :], trees_se2)
            rng_c = np.hypot(local[..., 0], local[..., 1])
            bearing_c = np.arctan2(local[..., 1], local[..., 0])
            visible = (rng_c < sensor_range) & (np.abs(bearing_c) <= field_of_view / 2.0) & (rng_c > 0.5)
            visible &= rng.uniform(size=visible.shape) < detection_probability
            pc, tc = np.nonzero(visible)  # row-major: sorted by pose
            parts.append((pc + first, tc, rng_c[pc, tc], bearing_c[pc, tc]))
        pi, ti, range_seen, bearing_seen = (np.concatenate(col) for col in zip(*parts))
        k = len(pi)
        bearing = se2.wrap_angle(bearing_seen + rng.normal(0.0, bearing_sigma, size=k))
        ranges = range_seen + rng.normal(0.0, range_sigma, size=k)
        bad = ranges <= 0.0  # a range sensor never reports <= 0: redraw (a truncated Gaussian)
        while bad.any():
            ranges[bad] = range_seen[bad] + rng.normal(0.0, range_sigma, size=int(bad.sum()))
            bad = ranges <= 0.0
        obs = make_observations(
            observing[pi], tree_ids[ti], bearing, ranges, np.full(k, float(bearing_sigma)), np.full(k, float(range_sigma))
        )
        runs.append(
            Dataset(
                name=f"synthetic-r{r}",
                source=f"synthetic_park(robots={robots}, seed={seed}), robot {r}",
                pose_ids=np.arange(len(true), dtype=np.int64),
                odometry=measured,
                odometry_covariances=np.broadcast_to(odo_cov, (len(rel), 3, 3)),
                observations=obs,
            )
        )
        true.setflags(write=False)
        truths.append(true)

    tree_xy.setflags(write=False)
    tree_ids.setflags(write=False)
    return SyntheticPark(
        runs=tuple(runs),
        true_poses=tuple(truths),
        true_trees=tree_xy,
        tree_ids=tree_ids,
        size=(width, height),
        seed=int(seed),
    )
