"""Local maps: hierarchical SLAM's lower level.

A :class:`LocalMap` is one statistically independent submap, expressed in its
own reference frame (the first pose of its segment, at the origin). Its
``to_next`` transform carries that reference to the next map's reference (the
last pose of the segment), which is what becomes a branch of the map graph.

``build_local_maps`` (this module) turns a data set into local maps; the
datasets live in :mod:`mrslam.datasets`, the multi-robot dealing in
:mod:`mrslam.protocol`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .keys import MapKey

__all__ = ["LocalMap"]


@dataclass(frozen=True, eq=False)
class LocalMap:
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
        Covariance of ``to_next`` in gtsam's Pose2 tangent order (x, y, theta).
    trees : numpy.ndarray, shape (k, 2)
        Tree positions in this map's frame.
    tree_covariances : numpy.ndarray, shape (k, 2, 2)
        Marginal covariance of each tree position.
    tree_ids : numpy.ndarray, shape (k,), int
        Data-set ids of the trees (known data association).
    trajectory : numpy.ndarray, shape (p, 3)
        The segment's poses (x, y, theta) in this map's frame; row 0 is the origin.
    distance : float
        Distance travelled in the segment, metres.
    pose_ids : tuple[int, int]
        Data-set ids of the segment's first and last pose.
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
