"""Data sets: Victoria Park (bundled with gtsam) and a synthetic multi-robot park.

Both give :class:`Dataset` runs (odometry chain plus tree sightings with known
data association); :func:`mrslam.localmap.build_local_maps` cuts a run into
local maps, and :mod:`mrslam.protocol` deals them to robots. This package is
plain numpy: gtsam is asked only where its wheel keeps ``victoria_park.txt``.
"""

from __future__ import annotations

from .dataset import OBSERVATION_DTYPE, Dataset, make_observations
from .synthetic import SyntheticPark, synthetic_park
from .victoria import read_dataset, victoria_park, victoria_park_path

__all__ = [
    "Dataset",
    "OBSERVATION_DTYPE",
    "make_observations",
    "read_dataset",
    "victoria_park",
    "victoria_park_path",
    "SyntheticPark",
    "synthetic_park",
]
