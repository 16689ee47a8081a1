"""The in-memory form of a SLAM run: odometry chain plus tree observations.

Both the Victoria Park reader (:mod:`mrslam.datasets.victoria`) and the
synthetic park (:mod:`mrslam.datasets.synthetic`) produce a :class:`Dataset`;
:func:`mrslam.localmap.build_local_maps` consumes one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..checks import holds_bool, is_integer, shown, symmetric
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


_INT64_MAX = int(np.iinfo(np.int64).max)


def _frozen(a, dtype=None) -> np.ndarray:
    a = np.array(a, dtype=dtype, copy=True)
    a.setflags(write=False)
    return a


def _as_array(values: object, where: str, what: str) -> np.ndarray:
    """``values`` as an array; a ragged or otherwise unreadable one is a DataError naming ``what``."""
    try:
        a = np.asarray(values)
    except (ValueError, TypeError) as exc:  # ragged nested lists, ...
        raise DataError(f"{where}: {what} is not an array of numbers: {exc}") from None
    if a.dtype.kind != "b" and holds_bool(values):  # numpy reads [True, 2] as ints, (True, 0.5) as floats
        raise DataError(f"{where}: {what} holds a bool among its numbers (True is not 1 here)")
    return a


def _integer_column(values: object, where: str, what: str) -> np.ndarray:
    """A 1-D column of integer ids as int64: an integer dtype (not bool, not float), or Python ints.

    Nothing is rounded or wrapped: ``0.7`` is no id (numpy would make it 0), NaN is
    none (numpy would make it -2**63), ``2**70`` does not fit int64. An empty column
    of any numeric dtype (``np.asarray([])`` is float) is an empty int64 column.
    """
    a = _as_array(values, where, what)
    if a.ndim != 1:
        raise DataError(f"{where}: {what} must be a 1-D array, got shape {a.shape}")
    if a.size == 0 and a.dtype.kind in "iuf":
        return np.zeros(0, dtype=np.int64)
    if a.dtype.kind == "O":  # Python ints beyond int64 (or anything else) make an object array
        for v in a:
            if not is_integer(v):
                raise DataError(f"{where}: {what} must be integers, got {shown(v)}")
            if not -_INT64_MAX - 1 <= v <= _INT64_MAX:
                raise DataError(f"{where}: {what} must fit a 64-bit integer, got {int(v)}")
        return a.astype(np.int64)
    if a.dtype.kind not in "iu":
        fractional = a[~(np.isfinite(a) & (a == np.floor(a)))] if a.dtype.kind == "f" else a  # 1.0 is refused too
        if not a.size:  # an empty column of another dtype: no example to show
            raise DataError(f"{where}: {what} must be integers (an integer dtype), got dtype {a.dtype}")
        bad = fractional[0] if len(fractional) else a[0]
        raise DataError(
            f"{where}: {what} must be integers (an integer dtype), got dtype {a.dtype} (e.g. {shown(bad.item())})"
        )
    if a.dtype.kind == "u" and a.size and int(a.max()) > _INT64_MAX:
        raise DataError(f"{where}: {what} must fit a 64-bit integer, got {int(a.max())}")
    return a.astype(np.int64)


def _real_array(values: object, where: str, what: str, shape: tuple[int, ...], why: str = "") -> np.ndarray:
    """``values`` as a float array of exactly ``shape`` (-1: any length): real numbers, not bools or text.

    Nothing is reshaped: a ``(3, 2)`` array is not read as two rows of three numbers.
    """
    a = _as_array(values, where, what)
    if a.ndim != len(shape) or any(want not in (-1, got) for want, got in zip(shape, a.shape)):
        expected = "(" + ", ".join("m" if d == -1 else str(d) for d in shape) + ("," if len(shape) == 1 else "") + ")"
        raise DataError(f"{where}: {what} must have shape {expected}{why}, got {a.shape}")
    if a.dtype.kind not in "iuf":
        raise DataError(f"{where}: {what} must be real numbers, got dtype {a.dtype}")
    return a.astype(float)


def make_observations(
    pose: npt.ArrayLike,
    tree: npt.ArrayLike,
    bearing: npt.ArrayLike,
    range_: npt.ArrayLike,
    bearing_sigma: npt.ArrayLike,
    range_sigma: npt.ArrayLike,
) -> np.ndarray:
    """Build an :data:`OBSERVATION_DTYPE` record array from equal-length columns.

    Parameters
    ----------
    pose, tree : array_like of int, shape (m,)
        Pose indices and tree ids: integers (an integer dtype or Python ints;
        not bools, not floats: ``0.7`` is no index). An empty column may be
        ``[]`` (a float array to numpy).
    bearing, range_, bearing_sigma, range_sigma : array_like of float, shape (m,)
        Real numbers (their values are checked by :class:`Dataset`).

    Raises
    ------
    DataError
        (a ValueError) A column that is not 1-D, an id column that is not
        integers (or does not fit int64), a value column that is not real
        numbers, or columns of different lengths; the message names the column.

    Examples
    --------
    >>> obs = make_observations([0], [7], [0.1], [10.0], [0.01], [0.1])
    >>> int(obs["tree"][0]), float(obs["range"][0])
    (7, 10.0)
    >>> make_observations([0.7], [9], [0.0], [5.0], [0.01], [0.1])
    Traceback (most recent call last):
    ...
    mrslam.errors.DataError: make_observations: pose must be integers (an integer dtype), got dtype float64 (e.g. 0.7 ...)
    """
    where = "make_observations"
    names = ("pose", "tree", "bearing", "range", "bearing_sigma", "range_sigma")
    given = (pose, tree, bearing, range_, bearing_sigma, range_sigma)
    cols = [_integer_column(c, where, name) for name, c in zip(names[:2], given[:2])]
    cols += [_real_array(c, where, name, (-1,)) for name, c in zip(names[2:], given[2:])]
    n = len(cols[0])
    if any(len(c) != n for c in cols):
        raise DataError(f"{where}: observation columns differ in length: {dict(zip(names, map(len, cols)))}")
    out = np.empty(n, dtype=OBSERVATION_DTYPE)
    for name, col in zip(OBSERVATION_DTYPE.names, cols):  # type: ignore[arg-type]  # a structured dtype: names is set
        out[name] = col
    return out


@dataclass(frozen=True, eq=False)
class Dataset:
    """One robot's run: a chain of poses linked by odometry, and tree sightings.

    Arrays are read-only (in a copy made by ``pickle`` or ``copy.deepcopy``
    too: one is rebuilt, and checked, by the constructor). Pose ``i`` and pose ``i + 1`` are linked by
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

    Raises
    ------
    DataError
        (a ValueError) Naming the data set and the field at fault: an array
        of the wrong shape (nothing is reshaped), pose ids that are not
        unique integers (an integer dtype: not floats, not bools) fitting
        int64, fewer than 2 poses, non-finite odometry, an odometry
        covariance that is not symmetric (to a relative 1e-9: gtsam reads
        the raw matrix) or not positive definite (naming the step), or
        observations with an index outside the run, a tree id outside
        [0, 2**56), or non-finite or non-positive values.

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
        where = f"data set {self.name!r} ({self.source})"
        pose_ids = _integer_column(self.pose_ids, where, "pose_ids")
        n = len(pose_ids)
        if n < 2:
            raise DataError(f"{where}: needs at least 2 poses, got {n}")
        why = f" ({n} poses: {n - 1} odometry steps)"
        odometry = _real_array(self.odometry, where, "odometry", (n - 1, 3), why)
        covs = _real_array(self.odometry_covariances, where, "odometry_covariances", (n - 1, 3, 3), why)
        obs = np.asarray(self.observations)
        if obs.dtype != OBSERVATION_DTYPE:
            raise DataError(f"{where}: observations must have dtype OBSERVATION_DTYPE, got {obs.dtype}")
        if obs.ndim != 1:
            raise DataError(f"{where}: observations must be a 1-D record array, got shape {obs.shape}")
        if len(np.unique(pose_ids)) != n:
            raise DataError(f"{where}: pose ids are not unique")
        if len(obs) and (obs["pose"].min() < 0 or obs["pose"].max() >= n):
            raise DataError(f"{where}: an observation refers to a pose index outside 0..{n - 1}")
        if len(obs) and (obs["tree"].min() < 0 or obs["tree"].max() > MAX_ID):
            bad = obs["tree"][(obs["tree"] < 0) | (obs["tree"] > MAX_ID)][0]
            raise DataError(f"{where}: tree ids must be in [0, 2**56) (gtsam Symbol indices), got {int(bad)}")
        if not np.all(np.isfinite(odometry)) or not np.all(np.isfinite(covs)):
            raise DataError(f"{where}: odometry and its covariances must be finite")
        with np.errstate(over="ignore", invalid="ignore"):  # finite steps whose sums are not: the distance
            # travelled was inf, a segment's nan, the dead reckoning nan (a solver then said "Indeterminate")
            travelled = float(np.sum(np.hypot(odometry[:, 0], odometry[:, 1])))
            turned = float(np.sum(np.abs(odometry[:, 2])))
        if not (np.isfinite(travelled) and np.isfinite(turned)):
            raise DataError(
                f"{where}: the odometry's sums overflow (distance travelled {travelled:g} m, turned {turned:g} rad)"
            )
        covs_t = covs.transpose(0, 2, 1)
        # gtsam reads the raw matrix (not its symmetric part): refuse one that is not symmetric,
        # by the rule of mrslam.backend.factors.check_covariance
        asymmetric = ~symmetric(covs)
        if asymmetric.any():
            bad = int(np.flatnonzero(asymmetric)[0])
            raise DataError(
                f"{where}: odometry covariance {bad} (the step from pose id {int(pose_ids[bad])} to "
                f"{int(pose_ids[bad + 1])}) is not symmetric: {covs[bad].tolist()}"
            )
        smallest = np.linalg.eigvalsh(0.5 * (covs + covs_t))[:, 0]
        if smallest.min() <= 0.0:
            bad = int(np.flatnonzero(smallest <= 0.0)[0])
            raise DataError(
                f"{where}: odometry covariance {bad} (the step from pose id {int(pose_ids[bad])} to "
                f"{int(pose_ids[bad + 1])}) is not positive definite"
            )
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
        object.__setattr__(self, "pose_ids", _frozen(pose_ids))
        object.__setattr__(self, "odometry", _frozen(odometry))
        object.__setattr__(self, "odometry_covariances", _frozen(covs))
        object.__setattr__(self, "observations", _frozen(obs))

    def __reduce__(self):
        # pickle and deepcopy rebuild through the constructor, so the copy's arrays are
        # read-only too (the arrays pickle gives back are writable), as the report types do
        return (type(self), (self.name, self.source, self.pose_ids, self.odometry, self.odometry_covariances,
                             self.observations))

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
