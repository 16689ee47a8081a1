"""The in-memory form of a SLAM run: odometry chain plus tree observations.

Both the Victoria Park reader (:mod:`mrslam.datasets.victoria`) and the
synthetic park (:mod:`mrslam.datasets.synthetic`) produce a :class:`Dataset`;
:func:`mrslam.localmap.build_local_maps` consumes one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..errors import DataError
from . import se2

__all__ = ["Dataset", "MAX_ID", "OBSERVATION_DTYPE", "make_observations"]

#: Largest tree (and, in the file format, pose) id: gtsam's ``Symbol`` keeps 56 bits for the index.
MAX_ID = 2**56 - 1

#: Record type of one tree observation. ``pose`` is the index of the observing
#: pose in :attr:`Dataset.pose_ids` (0-based, not the data-set id); bearing is
#: in radians in the robot frame, range in metres; the sigmas are the standard
#: deviations the measurement model uses.
OBSERVATION_DTYPE = np.dtype(
    [
        ("pose", np.int64),
        ("tree", np.int64),
        ("bearing", np.float64),
        ("range", np.float64),
        ("bearing_sigma", np.float64),
        ("range_sigma", np.float64),
    ]
)


def _frozen(a, dtype=None) -> np.ndarray:
    a = np.array(a, dtype=dtype, copy=True)
    a.setflags(write=False)
    return a


def make_observations(
    pose: npt.ArrayLike,
    tree: npt.ArrayLike,
    bearing: npt.ArrayLike,
    range_: npt.ArrayLike,
    bearing_sigma: npt.ArrayLike,
    range_sigma: npt.ArrayLike,
) -> np.ndarray:
    """Build an :data:`OBSERVATION_DTYPE` record array from equal-length columns.

    Examples
    --------
    >>> obs = make_observations([0], [7], [0.1], [10.0], [0.01], [0.1])
    >>> int(obs["tree"][0]), float(obs["range"][0])
    (7, 10.0)
    """
    cols = [np.asarray(c).reshape(-1) for c in (pose, tree, bearing, range_, bearing_sigma, range_sigma)]
    n = len(cols[0])
    if any(len(c) != n for c in cols):
        raise ValueError(f"observation columns differ in length: {[len(c) for c in cols]}")
    out = np.empty(n, dtype=OBSERVATION_DTYPE)
    for name, col in zip(OBSERVATION_DTYPE.names, cols):  # type: ignore[arg-type]  # a structured dtype: names is set
        out[name] = col
    return out


@dataclass(frozen=True, eq=False)
class Dataset:
    """One robot's run: a chain of poses linked by odometry, and tree sightings.

    Arrays are read-only. Pose ``i`` and pose ``i + 1`` are linked by
    ``odometry[i]`` (the pose of ``i + 1`` in the frame of ``i``, as in a
    ``BetweenFactorPose2``), with covariance ``odometry_covariances[i]`` in
    gtsam's Pose2 tangent order (x, y, theta).

    Attributes
    ----------
    name : str
        Short name, e.g. ``"victoria_park"`` or ``"synthetic-r2"``.
    source : str
        Where the data came from (a file path, or the generator's parameters).
    pose_ids : numpy.ndarray, shape (n,), int
        Data-set ids of the poses, in the order of the run.
    odometry : numpy.ndarray, shape (n - 1, 3)
        Relative poses ``(x, y, theta)``.
    odometry_covariances : numpy.ndarray, shape (n - 1, 3, 3)
        Covariance of each odometry step.
    observations : numpy.ndarray, shape (m,), dtype :data:`OBSERVATION_DTYPE`
        Tree observations sorted by pose index (known data association).

    Examples
    --------
    >>> d = Dataset(
    ...     name="toy", source="doctest", pose_ids=[0, 1, 2],
    ...     odometry=[[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
    ...     odometry_covariances=np.tile(np.eye(3) * 1e-4, (2, 1, 1)),
    ...     observations=make_observations([1], [9], [0.0], [5.0], [0.01], [0.1]),
    ... )
    >>> d.num_poses, d.distance, d.tree_ids.tolist()
    (3, 2.0, [9])
    >>> d.dead_reckoning()[-1].tolist()
    [2.0, 0.0, 0.0]
    """

    name: str
    source: str
    pose_ids: np.ndarray
    odometry: np.ndarray
    odometry_covariances: np.ndarray
    observations: np.ndarray

    def __post_init__(self) -> None:
        pose_ids = _frozen(self.pose_ids, np.int64).reshape(-1)
        odometry = _frozen(np.asarray(self.odometry, dtype=float).reshape(-1, 3))
        covs = _frozen(np.asarray(self.odometry_covariances, dtype=float).reshape(-1, 3, 3))
        obs = np.asarray(self.observations)
        if obs.dtype != OBSERVATION_DTYPE:
            raise DataError(f"{self.name}: observations must have dtype OBSERVATION_DTYPE, got {obs.dtype}")
        n = len(pose_ids)
        where = f"data set {self.name!r} ({self.source})"
        if n < 2:
            raise DataError(f"{where}: needs at least 2 poses, got {n}")
        if len(odometry) != n - 1 or len(covs) != n - 1:
            raise DataError(
                f"{where}: {n} poses need {n - 1} odometry steps and covariances, "
                f"got {len(odometry)} and {len(covs)}"
            )
        if len(np.unique(pose_ids)) != n:
            raise DataError(f"{where}: pose ids are not unique")
        if len(obs) and (obs["pose"].min() < 0 or obs["pose"].max() >= n):
            raise DataError(f"{where}: an observation refers to a pose index outside 0..{n - 1}")
        if len(obs) and (obs["tree"].min() < 0 or obs["tree"].max() > MAX_ID):
            bad = obs["tree"][(obs["tree"] < 0) | (obs["tree"] > MAX_ID)][0]
            raise DataError(f"{where}: tree ids must be in [0, 2**56) (gtsam Symbol indices), got {int(bad)}")
        if not np.all(np.isfinite(odometry)) or not np.all(np.isfinite(covs)):
            raise DataError(f"{where}: odometry and its covariances must be finite")
        if n > 1 and np.linalg.eigvalsh(0.5 * (covs + covs.transpose(0, 2, 1)))[:, 0].min() <= 0.0:
            bad = int(np.flatnonzero(np.linalg.eigvalsh(0.5 * (covs + covs.transpose(0, 2, 1)))[:, 0] <= 0.0)[0])
            raise DataError(f"{where}: odometry covariance {bad} is not positive definite")
        if len(obs):
            for col in ("bearing", "range", "bearing_sigma", "range_sigma"):
                if not np.all(np.isfinite(obs[col])):
                    raise DataError(f"{where}: observation {col} must be finite")
            for col in ("range", "bearing_sigma", "range_sigma"):
                if np.any(obs[col] <= 0.0):
                    raise DataError(f"{where}: observation {col} must be positive")
        if len(obs) and np.any(np.diff(obs["pose"]) < 0):
            order = np.argsort(obs["pose"], kind="stable")
            obs = obs[order]
        obs = _frozen(obs)
        object.__setattr__(self, "pose_ids", pose_ids)
        object.__setattr__(self, "odometry", odometry)
        object.__setattr__(self, "odometry_covariances", covs)
        object.__setattr__(self, "observations", obs)

    @property
    def num_poses(self) -> int:
        """Number of poses in the run."""
        return int(len(self.pose_ids))

    @property
    def tree_ids(self) -> np.ndarray:
        """Sorted ids of the trees observed at least once."""
        return np.unique(self.observations["tree"])

    @property
    def distance(self) -> float:
        """Total distance travelled, metres (sum of odometry translation lengths)."""
        return float(self.cumulative_distance()[-1])

    def cumulative_distance(self) -> np.ndarray:
        """Distance travelled up to each pose, shape ``(n,)``, starting at 0."""
        steps = np.hypot(self.odometry[:, 0], self.odometry[:, 1])
        return np.concatenate([[0.0], np.cumsum(steps)])

    def dead_reckoning(self, start: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
        """Poses ``(n, 3)`` obtained by chaining the odometry from ``start``."""
        return se2.dead_reckon(self.odometry, start)

    def observed_points(self, poses: np.ndarray | None = None) -> np.ndarray:
        """Where each observation puts its tree, ``(m, 2)``, given the observing poses.

        ``poses`` defaults to :meth:`dead_reckoning`.
        """
        poses = self.dead_reckoning() if poses is None else np.asarray(poses, dtype=float)
        obs = self.observations
        local = np.stack([obs["range"] * np.cos(obs["bearing"]), obs["range"] * np.sin(obs["bearing"])], axis=-1)
        return se2.transform_from(poses[obs["pose"]], local)

    def __repr__(self) -> str:
        return (
            f"Dataset(name={self.name!r}, poses={self.num_poses}, trees={len(self.tree_ids)}, "
            f"observations={len(self.observations)}, distance={self.distance:.1f} m)"
        )
