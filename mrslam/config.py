"""Configuration: TOML files read once, at the edge, into frozen dataclasses.

A configuration names the data (Victoria Park or the synthetic park), how
runs are cut into local maps, the multi-robot protocol, and the parameters of
graph fusion, regional maps and the iSAM2 solver. Files are read with the
standard library's :mod:`tomllib`; every section and key is checked, so an
unknown key, a wrong type or an out-of-range value is a :class:`ConfigError`
that names the file, the section and the key, and lists the valid keys.

The default configurations (``"victoria_park"`` and ``"synthetic"``) ship
inside the package (``mrslam/configs/*.toml``), so :func:`default_config`
works after a plain ``pip install .`` from any folder; the copies in the
repository's ``configs/`` folder are kept identical by a test.

Example file (every key optional; these are the defaults)::

    name = "victoria_park"

    [data]
    source = "victoria_park"     # or "synthetic"
    path = ""                    # "" = the copy bundled with gtsam; relative: from this file's folder

    [data.synthetic]             # used when source = "synthetic"
    robots = 4
    seed = 0
    ...

    [local_maps]
    segment_length = 40.0
    keep_remainder = false
    odometry_sigma_scale = 10.0  # calibrated for Victoria Park (README); synthetic: 1

    [protocol]
    maps_per_robot = [21, 14, 13, 13, 17, 21]
    remainder = "drop"

    [fusion]
    min_shared_trees = 4
    min_shared_ratio = 0.3
    fuse_overlap = 0.5           # fuse when the nodes share half their trees; else a loop closure
    confidence = 0.99
    min_paired_nodes = 2

    [regional]
    hops = 2

    [solver]
    relinearize_threshold = 0.01
    relinearize_skip = 1
    root_prior_sigmas = [0.001, 0.001, 0.0001]
    factorization = "auto"       # Cholesky, rebuilt with QR where gtsam finds it indeterminate; or "cholesky", "qr"

With ``source = "synthetic"``, the keys that fit one data set only default to
the synthetic park's values when the file leaves them out (``SOURCE_DEFAULTS``):
``[local_maps] segment_length = 30.0`` and ``odometry_sigma_scale = 1.0`` (the
park's own noise is the true one; Victoria Park's 10 would make its odometry
covariances 100 times too large) and ``[protocol] maps_per_robot = []`` (as
many maps as each run gives; Victoria Park's six counts fit no park). Values the
file gives, or an override, win. Only a file or a dict is completed so: a
:class:`Config` built in Python takes the dataclasses' (Victoria Park's) defaults.

``name`` left out is the file's stem (``my_run.toml`` -> ``"my_run"``); in
:func:`config_from_dict` it is the data source. It titles the CLI's summary.

Noise values have sane ranges, so a value that would only break the solver
later (an information of ``1/sigma**2`` that overflows, or an iSAM2 system too
ill-conditioned to factor) is refused when the file is read:

- standard deviations of the synthetic park's noise (``[data.synthetic]``
  ``odometry_sigmas``, ``bearing_sigma``, ``range_sigma``): :data:`SIGMA_RANGE`,
  1e-4 .. 1e3 (at 1e-6 its local maps, or iSAM2's system, are indeterminate);
- ``[solver] root_prior_sigmas``: :data:`ROOT_PRIOR_SIGMA_RANGE`, 1e-9 .. 10
  (it anchors a graph; above about 300 iSAM2 with Cholesky finds Victoria
  Park's system indeterminate);
- ``[local_maps] odometry_sigma_scale``: :data:`SIGMA_SCALE_RANGE`, 0.01 .. 1e3
  (at 1e-3 iSAM2 with Cholesky finds Victoria Park's system indeterminate).

Under ``[solver] factorization = "auto"`` (the default) those two cases run
(measured: root prior sigmas of 1000, and a scale of 1e-3, replay Victoria
Park to the end: a solver Cholesky fails on is rebuilt with QR), but the
ranges stay: beyond them the values mean nothing physical, and
``factorization = "cholesky"`` would fail on them.

Sizes are bounded too, so a park that could only fail (or fill the memory)
while it is generated is refused when the file is read: ``[data.synthetic]
robots`` at most 1,000, ``trees`` at most 1,000,000, and ``distance`` and
``step_length`` must give at most 2,000,000 poses per robot
(``round(distance / step_length) + 1``) and at most 4,000,000 for all
robots together (the constants are in :mod:`mrslam.datasets.synthetic`).

A synthetic park's ``[protocol] maps_per_robot``, when not empty, needs one
count per ``[data.synthetic] robots``.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import math
import os
import tomllib
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

from .checks import is_finite_real, is_integer, is_real
from .datasets.synthetic import MAX_ROBOTS, MAX_TREES, poses_problem
from .errors import ConfigError

__all__ = [
    "Config",
    "DataConfig",
    "SyntheticConfig",
    "LocalMapsConfig",
    "ProtocolConfig",
    "FusionConfig",
    "RegionalConfig",
    "SolverConfig",
    "DEFAULT_CONFIG_NAMES",
    "DATA_SOURCES",
    "SOURCE_DEFAULTS",
    "REMAINDER_POLICIES",
    "FACTORIZATIONS",
    "factorization_problem",
    "dealt_robots",
    "SIGMA_RANGE",
    "ROOT_PRIOR_SIGMA_RANGE",
    "SIGMA_SCALE_RANGE",
    "read_setting",
    "load_config",
    "default_config",
    "default_config_path",
    "named_config",
    "config_from_dict",
    "parse_override",
]

#: Names accepted by :func:`default_config`.
DEFAULT_CONFIG_NAMES = ("victoria_park", "synthetic", "synthetic_large")
#: Values of ``[data] source``.
DATA_SOURCES = ("victoria_park", "synthetic")
#: Values of ``[protocol] remainder``: what happens to maps beyond ``sum(maps_per_robot)``.
#: ``drop`` discards them (the paper uses 99 maps), ``last_robot`` gives them to the
#: last robot, ``extra_robot`` makes them one more robot's run.
REMAINDER_POLICIES = ("drop", "last_robot", "extra_robot")
#: Values of ``[solver] factorization`` (the same as ``mrslam.backend.FACTORIZATIONS``):
#: ``"auto"`` factors with Cholesky and rebuilds a solver with QR when gtsam finds its
#: Cholesky system indeterminate; ``"cholesky"`` and ``"qr"`` keep to one.
FACTORIZATIONS = ("auto", "cholesky", "qr")


def factorization_problem(value: object) -> str | None:
    """Why ``value`` is no ``[solver] factorization``, or None: the one rule the loader, the
    manager and ``IncrementalSolver`` apply (each names where the value came from).

    Examples
    --------
    >>> factorization_problem("qr") is None
    True
    >>> factorization_problem("QR")
    "must be one of ['auto', 'cholesky', 'qr'], got 'QR'"
    """
    if isinstance(value, str) and value in FACTORIZATIONS:
        return None
    return f"must be one of {list(FACTORIZATIONS)}, got {value!r}"


def dealt_robots(protocol: typing.Any) -> int | None:
    """How many robots ``[protocol]`` deals maps to, or None when it gives no counts.

    One per ``maps_per_robot`` count, plus one under ``remainder = "extra_robot"``
    (the maps beyond the counts become one more robot's run).

    Examples
    --------
    >>> dealt_robots(ProtocolConfig(maps_per_robot=(5, 5), remainder="extra_robot"))
    3
    """
    counts = getattr(protocol, "maps_per_robot", None)
    if not isinstance(counts, (list, tuple)) or not counts:
        return None
    return len(counts) + (getattr(protocol, "remainder", None) == "extra_robot")
#: Largest ``[solver] relinearize_skip``: iSAM2 takes a C int.
C_INT_MAX = 2**31 - 1
#: Accepted standard deviations (metres or radians) of the synthetic park's noise.
SIGMA_RANGE = (1e-4, 1e3)
#: Accepted ``[solver] root_prior_sigmas``: beyond 10 a root prior anchors nothing and iSAM2 may not factor.
ROOT_PRIOR_SIGMA_RANGE = (1e-9, 10.0)
#: Accepted ``[local_maps] odometry_sigma_scale``.
SIGMA_SCALE_RANGE = (1e-2, 1e3)


@dataclass(frozen=True)
class _Rule:
    """The type and range of one number the manager reads (see ``_SETTING_RULES``)."""

    kind: type  # int or float
    ok: Callable[[Any], bool]
    text: str  # what ``ok`` asks, as in "must be >= 2"

    @property
    def what(self) -> str:
        """What a value must be before its range is asked: "an integer" or "a finite real number"."""
        return "an integer" if self.kind is int else "a finite real number"

    def convert(self, value: object) -> int | float | None:
        """``value`` as this rule's kind (an integer: not a bool, not 2.7; a float: finite), or None."""
        if self.kind is int:
            return int(value) if is_integer(value) else None
        return float(value) if is_finite_real(value) else None


#: The numbers :class:`mrslam.manager.MapManager` reads, by section: one rule each,
#: checked by the loader (the sections' ``_validate``) and by :func:`read_setting`
#: (for a config built in Python, which the loader never saw).
_SETTING_RULES: dict[str, dict[str, _Rule]] = {
    "fusion": {
        "min_shared_trees": _Rule(int, lambda v: v >= 2, "must be >= 2 (an alignment needs two shared trees)"),
        "min_shared_ratio": _Rule(float, lambda v: 0 <= v <= 1, "must be in [0, 1]"),
        "fuse_overlap": _Rule(float, lambda v: 0 < v <= 1, "must be in (0, 1]"),
        "confidence": _Rule(float, lambda v: 0 < v < 1, "must be in (0, 1)"),
        "min_paired_nodes": _Rule(int, lambda v: v >= 1, "must be >= 1"),
    },
    "regional": {"hops": _Rule(int, lambda v: v >= 0, "must be >= 0")},
    "solver": {
        "relinearize_threshold": _Rule(float, lambda v: v >= 0, "must be >= 0"),
        "relinearize_skip": _Rule(
            int, lambda v: 1 <= v <= C_INT_MAX, f"must be in [1, {C_INT_MAX}] (iSAM2 takes a C int)"
        ),
    },
}


def _check_rules(obj: Any, section: str) -> None:
    """The ``_SETTING_RULES`` of ``section`` on a section dataclass the loader built."""
    for key, rule in _SETTING_RULES[section].items():
        value = getattr(obj, key)
        _require(rule.ok(value), key, f"{rule.text}, got {value!r}")


class _Invalid(Exception):
    """Raised by ``_check`` helpers; the loader adds file and section."""

    def __init__(self, key: str, message: str, section: str | None = None):
        super().__init__(message)
        self.key = key
        self.message = message
        self.section = section  # when a check of one section names a key of another


def _require(cond: bool, key: str, message: str, section: str | None = None) -> None:
    if not cond:
        raise _Invalid(key, message, section)


def _require_within(values: float | tuple[float, ...], bounds: tuple[float, float], key: str, what: str) -> None:
    """Every value in ``bounds`` (inclusive); ``what`` says what the values are."""
    lo, hi = bounds
    many = isinstance(values, tuple)
    seq: tuple[float, ...] = values if isinstance(values, tuple) else (values,)
    if not all(lo <= v <= hi for v in seq):
        got = list(seq) if many else values
        raise _Invalid(key, f"must be {what} in [{lo:g}, {hi:g}], got {got!r}")


@dataclass(frozen=True)
class SyntheticConfig:
    """Parameters of :func:`mrslam.datasets.synthetic_park` (``[data.synthetic]``).

    Distances in metres, angles in radians; see ``synthetic_park`` for each.
    Its size limits hold here too: ``robots`` at most 1,000, ``trees`` at most
    1,000,000, and at most 2,000,000 poses per robot (``round(distance /
    step_length) + 1``), 4,000,000 in all; see
    :data:`mrslam.datasets.synthetic.MAX_POSES` and ``MAX_TOTAL_POSES``.

    Examples
    --------
    >>> import dataclasses
    >>> from mrslam.datasets import synthetic_park
    >>> park_config = default_config("synthetic").data.synthetic
    >>> park_config.robots, park_config.distance
    (4, 620.0)
    >>> small = dataclasses.replace(park_config, robots=2, distance=50.0)
    >>> synthetic_park(**small.park_arguments()).robots
    2
    """

    robots: int = 4
    seed: int = 0
    trees: int = 200
    size: tuple[float, float] = (160.0, 120.0)
    distance: float = 620.0
    step_length: float = 1.0
    sensor_range: float = 20.0
    field_of_view: float = math.pi
    observe_every: int = 2
    detection_probability: float = 0.9
    odometry_sigmas: tuple[float, float, float] = (0.02, 0.01, 0.004)
    bearing_sigma: float = 0.02
    range_sigma: float = 0.1

    def _validate(self) -> None:
        for k in ("robots", "trees", "observe_every"):
            _require(getattr(self, k) >= 1, k, f"must be >= 1, got {getattr(self, k)!r}")
        for k, most in (("robots", MAX_ROBOTS), ("trees", MAX_TREES)):
            _require(getattr(self, k) <= most, k, f"must be in [1, {most}], got {getattr(self, k)!r}")
        _require(self.seed >= 0, "seed", f"must be >= 0, got {self.seed!r}")
        _require(len(self.size) == 2 and min(self.size) > 0, "size", f"must be two positive numbers, got {list(self.size)}")
        _require(
            len(self.odometry_sigmas) == 3 and min(self.odometry_sigmas) > 0,
            "odometry_sigmas",
            f"must be three positive numbers, got {list(self.odometry_sigmas)}",
        )
        for k in ("distance", "step_length", "sensor_range", "field_of_view", "bearing_sigma", "range_sigma"):
            _require(getattr(self, k) > 0, k, f"must be > 0, got {getattr(self, k)!r}")
        # a size refused is named by the setting that grew most from its default
        longer = self.distance / SyntheticConfig.distance >= SyntheticConfig.step_length / self.step_length
        run_setting = "distance" if longer else "step_length"
        too_long = poses_problem(self.distance, self.step_length)
        if too_long:
            raise _Invalid(run_setting, too_long)
        too_many = poses_problem(self.distance, self.step_length, self.robots)
        if too_many:  # each run can be built, not all at once
            more_robots = self.robots / SyntheticConfig.robots
            longer_runs = (self.distance / self.step_length) / (SyntheticConfig.distance / SyntheticConfig.step_length)
            raise _Invalid("robots" if more_robots >= longer_runs else run_setting, too_many)
        _require_within(self.odometry_sigmas, SIGMA_RANGE, "odometry_sigmas", "standard deviations")
        for k in ("bearing_sigma", "range_sigma"):
            _require_within(getattr(self, k), SIGMA_RANGE, k, "a standard deviation")
        _require(
            0 < self.detection_probability <= 1,
            "detection_probability",
            f"must be in (0, 1], got {self.detection_probability!r}",
        )

    def park_arguments(self) -> dict[str, Any]:
        """Keyword arguments for :func:`mrslam.datasets.synthetic_park`."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class DataConfig:
    """``[data]``: where the runs come from.

    Examples
    --------
    >>> data = default_config("synthetic").data
    >>> data.source, data.path, data.synthetic.trees
    ('synthetic', '', 200)
    >>> config_from_dict({"data": {"source": "kitti"}})
    Traceback (most recent call last):
    ...
    mrslam.errors.ConfigError: <dict> [data]: source: must be one of ['victoria_park', 'synthetic'], got 'kitti'
    """

    source: str = "victoria_park"
    #: A Victoria Park format file; "" = gtsam's bundled copy. In a config file a relative
    #: path is taken from the file's folder (``load_config`` makes it so).
    path: str = ""
    synthetic: SyntheticConfig = field(default_factory=SyntheticConfig)

    def _validate(self) -> None:
        _require(self.source in DATA_SOURCES, "source", f"must be one of {list(DATA_SOURCES)}, got {self.source!r}")
        _require("\0" not in self.path, "path", f"must not contain a NUL character, got {self.path!r}")


@dataclass(frozen=True)
class LocalMapsConfig:
    """``[local_maps]``: how runs are cut (see :func:`mrslam.localmap.build_local_maps`).

    Examples
    --------
    >>> default_config("victoria_park").local_maps
    LocalMapsConfig(segment_length=40.0, keep_remainder=False, odometry_sigma_scale=10.0)
    >>> default_config("synthetic").local_maps
    LocalMapsConfig(segment_length=30.0, keep_remainder=False, odometry_sigma_scale=1.0)
    """

    segment_length: float = 40.0
    keep_remainder: bool = False
    #: Multiplies the data set's odometry standard deviations when local maps are solved.
    #: The default is Victoria Park's calibration (README); the synthetic configs set 1.
    odometry_sigma_scale: float = 10.0

    def _validate(self) -> None:
        _require(self.segment_length > 0, "segment_length", f"must be > 0 metres, got {self.segment_length!r}")
        _require(
            self.odometry_sigma_scale > 0,
            "odometry_sigma_scale",
            f"must be > 0, got {self.odometry_sigma_scale!r}",
        )
        _require_within(self.odometry_sigma_scale, SIGMA_SCALE_RANGE, "odometry_sigma_scale", "a factor")


@dataclass(frozen=True)
class ProtocolConfig:
    """``[protocol]``: dealing maps to robots (see :mod:`mrslam.protocol`).

    ``maps_per_robot`` empty means "as many as each run gives" (synthetic
    park) or "all maps to one robot" (Victoria Park).

    Examples
    --------
    >>> default_config("victoria_park").protocol
    ProtocolConfig(maps_per_robot=(21, 14, 13, 13, 17, 21), remainder='drop')
    >>> config_from_dict({"protocol": {"remainder": "keep"}})
    Traceback (most recent call last):
    ...
    mrslam.errors.ConfigError: <dict> [protocol]: remainder: must be one of ['drop', 'last_robot', 'extra_robot'], got 'keep'
    """

    maps_per_robot: tuple[int, ...] = (21, 14, 13, 13, 17, 21)
    remainder: str = "drop"

    def _validate(self) -> None:
        _require(
            all(c >= 1 for c in self.maps_per_robot),
            "maps_per_robot",
            f"must be positive counts, got {list(self.maps_per_robot)}",
        )
        _require(
            self.remainder in REMAINDER_POLICIES,
            "remainder",
            f"must be one of {list(REMAINDER_POLICIES)}, got {self.remainder!r}",
        )


@dataclass(frozen=True)
class FusionConfig:
    """``[fusion]``: when two maps (and two graphs) are fused (paper, section IV).

    Two graphs fuse once ``min_paired_nodes`` cross-graph pairs agree, counted in
    paired nodes as in the paper (two pairs of maps between the same two basis
    nodes count once); until then their pairs wait. Each new pair is tested against every waiting pair of the
    same two graphs, and the agreeing ones pairwise, so the work of a submission
    grows with the square of the waiting pairs: a ``min_paired_nodes`` that the
    maps never reach makes submissions slow (seconds each past a few hundred
    waiting pairs), while the default 2 fuses graphs at their first agreeing pairs.

    Examples
    --------
    >>> from mrslam.backend import chi2_quantile
    >>> fusion = default_config().fusion
    >>> fusion.min_shared_trees, fusion.fuse_overlap, fusion.confidence
    (4, 0.5, 0.99)
    >>> round(chi2_quantile(fusion.confidence, 3), 2)  # the manager's chi2 threshold (3 dof)
    11.34
    """

    min_shared_trees: int = 4
    min_shared_ratio: float = 0.3  # shared / min(trees in a, trees in b): a candidate at all
    fuse_overlap: float = 0.5  # nodes' shared / all trees at or above which maps fuse; below: a loop closure
    confidence: float = 0.99
    min_paired_nodes: int = 2

    def _validate(self) -> None:
        _check_rules(self, "fusion")


@dataclass(frozen=True)
class RegionalConfig:
    """``[regional]``: size of a regional map, in cycle-graph hops.

    Examples
    --------
    >>> config_from_dict({"regional": {"hops": 3}}).regional
    RegionalConfig(hops=3)
    >>> config_from_dict({"regional": {"hops": -1}})
    Traceback (most recent call last):
    ...
    mrslam.errors.ConfigError: <dict> [regional]: hops: must be >= 0, got -1
    """

    hops: int = 2

    def _validate(self) -> None:
        _check_rules(self, "regional")


@dataclass(frozen=True)
class SolverConfig:
    """``[solver]``: iSAM2 parameters and the prior that anchors each graph's root.

    Examples
    --------
    >>> default_config().solver
    SolverConfig(relinearize_threshold=0.01, relinearize_skip=1, root_prior_sigmas=(0.001, 0.001, 0.0001), factorization='auto')
    >>> config_from_dict({"solver": {"factorization": "LU"}})
    Traceback (most recent call last):
    ...
    mrslam.errors.ConfigError: <dict> [solver]: factorization: must be one of ['auto', 'cholesky', 'qr'], got 'LU'
    >>> config_from_dict({"solver": {"root_prior_sigmas": [0.001, 0.001]}})
    Traceback (most recent call last):
    ...
    mrslam.errors.ConfigError: <dict> [solver]: root_prior_sigmas: expected an array of 3 numbers, got 2 items
    """

    relinearize_threshold: float = 0.01
    relinearize_skip: int = 1
    root_prior_sigmas: tuple[float, float, float] = (0.001, 0.001, 0.0001)
    #: iSAM2's factorization (:data:`FACTORIZATIONS`); see ``mrslam.backend.IncrementalSolver``.
    factorization: str = "auto"

    def _validate(self) -> None:
        _check_rules(self, "solver")
        problem = factorization_problem(self.factorization)
        _require(problem is None, "factorization", str(problem))
        _require(
            len(self.root_prior_sigmas) == 3 and min(self.root_prior_sigmas) > 0,
            "root_prior_sigmas",
            f"must be three positive numbers (x m, y m, theta rad), got {list(self.root_prior_sigmas)}",
        )
        _require_within(self.root_prior_sigmas, ROOT_PRIOR_SIGMA_RANGE, "root_prior_sigmas", "standard deviations")


def read_setting(section: Any, name: str, key: str) -> int | float:
    """``section.key`` checked by the rule the loader uses: what the manager reads.

    A config built in Python (a ``SimpleNamespace``, ``dataclasses.replace``)
    never went through the loader, so the manager reads each number it uses
    through here: a missing section or key gives the default of the section's
    dataclass; an ``int`` setting must be an integer (not a bool, not 2.7), a
    ``float`` setting a finite real; both must pass the same range as in a file.

    Parameters
    ----------
    section : object or None
        The section (``config.fusion``, ...), or None for all defaults.
    name : str
        The section's name: ``"fusion"``, ``"regional"`` or ``"solver"``.
    key : str
        A number of that section the manager reads.

    Returns
    -------
    int or float

    Raises
    ------
    ConfigError
        Naming ``[name] key``, the rule and the value.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> read_setting(None, "fusion", "confidence")
    0.99
    >>> read_setting(SimpleNamespace(min_shared_trees=1), "fusion", "min_shared_trees")
    Traceback (most recent call last):
    ...
    mrslam.errors.ConfigError: [fusion] min_shared_trees must be >= 2 (an alignment needs two shared trees), got 1
    """
    rule = _SETTING_RULES[name][key]
    default = _SECTION_DEFAULTS[name][key]
    value = getattr(section, key, default) if section is not None else default
    v = rule.convert(value)
    if v is None:
        raise ConfigError(f"[{name}] {key} must be {rule.what}, got {value!r}")
    if not rule.ok(v):
        raise ConfigError(f"[{name}] {key} {rule.text}, got {value!r}")
    return v


@dataclass(frozen=True)
class Config:
    """A whole configuration; see the module docstring for the file layout.

    Examples
    --------
    >>> cfg = default_config("victoria_park")
    >>> cfg.local_maps.segment_length, cfg.protocol.maps_per_robot
    (40.0, (21, 14, 13, 13, 17, 21))
    >>> default_config("synthetic").data.source
    'synthetic'
    """

    name: str = "victoria_park"
    data: DataConfig = field(default_factory=DataConfig)
    local_maps: LocalMapsConfig = field(default_factory=LocalMapsConfig)
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    regional: RegionalConfig = field(default_factory=RegionalConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)

    def _validate(self) -> None:
        _require(bool(self.name.strip()), "name", "must not be empty")
        counts, robots = self.protocol.maps_per_robot, self.data.synthetic.robots
        _require(
            self.data.source != "synthetic" or not counts or len(counts) == robots,
            "maps_per_robot",
            f"{len(counts)} counts for {robots} synthetic robots ([data.synthetic] robots = {robots}); "
            "give one count per robot, or [] for as many as each run gives",
            section="protocol",
        )


# --- reading ---------------------------------------------------------------------------------


def _type_name(value: Any) -> str:
    return {bool: "boolean", int: "integer", float: "float", str: "string", list: "array", dict: "table"}.get(
        type(value), type(value).__name__
    )


def _convert(value: Any, tp: Any, key: str) -> Any:
    """Check ``value`` (as TOML gives it) against the annotation ``tp``; return the typed value."""
    origin = typing.get_origin(tp)
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise _Invalid(key, f"expected a boolean, got {_type_name(value)} {value!r}")
    if tp is int:
        if is_integer(value):  # a numpy integer from Python overrides too
            value = int(value)
            if not -(2**63) <= value < 2**63:
                raise _Invalid(key, f"expected a 64-bit integer, got one of {len(str(abs(value)))} digits")
            return value
        raise _Invalid(key, f"expected an integer, got {_type_name(value)} {value!r}")
    if tp is float:
        if is_real(value):  # numpy numbers and Fractions from Python overrides too
            try:
                number = float(value)
            except OverflowError:
                raise _Invalid(key, f"expected a finite number, got an integer too large for a float ({len(str(value))} digits)") from None
            if not math.isfinite(number):
                raise _Invalid(key, f"expected a finite number, got {value!r}")
            return number
        raise _Invalid(key, f"expected a number, got {_type_name(value)} {value!r}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise _Invalid(key, f"expected a string, got {_type_name(value)} {value!r}")
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise _Invalid(key, f"expected an array, got {_type_name(value)} {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            item_types = [args[0]] * len(value)
        else:
            if len(value) != len(args):
                raise _Invalid(key, f"expected an array of {len(args)} numbers, got {len(value)} items")
            item_types = list(args)
        return tuple(_convert(v, t, f"{key}[{i}]") for i, (v, t) in enumerate(zip(value, item_types)))
    raise TypeError(f"unsupported config field type {tp!r}")  # a bug in this module, not in the file


def _build(cls: type, table: Mapping[str, Any], source: str, section: str = "") -> Any:
    """Build dataclass ``cls`` from a TOML table, checking every key.

    ``source`` (the file) and ``section`` (``""`` for the top level, else e.g.
    ``"data.synthetic"``) name the place in error messages.
    """
    where = f"{source} [{section}]" if section else str(source)
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: expected a table, got {_type_name(table)} {table!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = [k for k in table if k not in names]
    if unknown:
        bad = unknown[0]
        nested = [n for n in names if dataclasses.is_dataclass(hints[n])]
        if isinstance(table[bad], Mapping) and nested:
            what = f"section [{section + '.' if section else ''}{bad}]"
        else:
            what = f"key {bad!r}"
        valid = "valid sections and keys" if nested else "valid keys"
        raise ConfigError(f"{where}: unknown {what}; {valid}: {', '.join(names)}")
    values: dict[str, Any] = {}
    for name in names:
        if name not in table:
            continue
        tp = hints[name]
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            values[name] = _build(tp, table[name], source, f"{section}.{name}" if section else name)
            continue
        try:
            values[name] = _convert(table[name], tp, name)
        except _Invalid as exc:
            raise ConfigError(f"{where}: {exc.key}: {exc.message}") from None
    obj = cls(**values)
    try:
        obj._validate()
    except _Invalid as exc:
        at = f"{source} [{exc.section}]" if exc.section else where
        raise ConfigError(f"{at}: {exc.key}: {exc.message}") from None
    return obj


#: Defaults that depend on ``[data] source``, taken where a file or dict leaves the key out
#: (the dataclasses' own defaults are Victoria Park's).
SOURCE_DEFAULTS: dict[str, dict[str, dict[str, Any]]] = {
    "synthetic": {
        "local_maps": {"segment_length": 30.0, "odometry_sigma_scale": 1.0},
        "protocol": {"maps_per_robot": []},
    },
}


def _with_source_defaults(table: Mapping[str, Any]) -> Mapping[str, Any]:
    """``table`` with :data:`SOURCE_DEFAULTS` of its data source under the keys it leaves out
    (a section that is not a table is left for the checks to refuse)."""
    data = table.get("data")
    source = data.get("source") if isinstance(data, Mapping) else None
    defaults = SOURCE_DEFAULTS.get(source) if isinstance(source, str) else None
    if not defaults:
        return table
    out = dict(table)
    for section, values in defaults.items():
        given = out.get(section, {})
        if isinstance(given, Mapping):
            out[section] = {**values, **given}
    return out


def config_from_dict(table: Mapping[str, Any], source: str = "<dict>") -> Config:
    """Build a :class:`Config` from a mapping shaped like the TOML file.

    Parameters
    ----------
    table : mapping
        Top-level key ``name`` and the sections; what is left out takes its
        default (``name``: the data source).
    source : str
        What to call the origin in error messages.

    Raises
    ------
    ConfigError
        On an unknown section or key, a wrong type or an out-of-range value.

    Examples
    --------
    >>> config_from_dict({"regional": {"hops": 3}}).regional.hops
    3
    >>> config_from_dict({"regional": {"hopz": 3}})
    Traceback (most recent call last):
    ...
    mrslam.errors.ConfigError: <dict> [regional]: unknown key 'hopz'; valid keys: hops
    >>> config_from_dict({"data": {"source": "synthetic"}, "protocol": {"maps_per_robot": []}}).name
    'synthetic'
    >>> config_from_dict({"data": {"source": "synthetic"}}).local_maps  # the park's defaults
    LocalMapsConfig(segment_length=30.0, keep_remainder=False, odometry_sigma_scale=1.0)
    """
    config = _build(Config, _with_source_defaults(table), str(source))
    if "name" not in table:
        config = dataclasses.replace(config, name=config.data.source)
    return config


def _built_in_hint(path: Path) -> str:
    """The built-in configuration names, the nearest first when ``path`` looks like a mistyped one."""
    import difflib

    near = difflib.get_close_matches(path.stem.lower(), DEFAULT_CONFIG_NAMES, n=1, cutoff=0.6)
    names = f"built-in configurations: {', '.join(DEFAULT_CONFIG_NAMES)}"
    return f"did you mean the built-in {near[0]!r}? ({names})" if near else names


def parse_override(text: str) -> tuple[str, Any]:
    """``"SECTION.KEY=VALUE"`` (a command line's ``--set``) as ``(dotted key, value)``.

    The value is read as a TOML value (``3``, ``0.5``, ``true``, ``[21, 14]``,
    ``"text"``); anything that is not one is taken as text (``synthetic``), and
    a setting that is text takes the value as written (``name=2024`` is the
    name "2024", not a number).

    Raises
    ------
    ConfigError
        No ``=``, or an empty or malformed key.

    Examples
    --------
    >>> parse_override("fusion.confidence=0.99")
    ('fusion.confidence', 0.99)
    >>> parse_override("protocol.maps_per_robot = [10, 10]")
    ('protocol.maps_per_robot', [10, 10])
    >>> parse_override("data.source=synthetic")
    ('data.source', 'synthetic')
    >>> parse_override("name=2024")
    ('name', '2024')
    """
    key, sep, value = str(text).partition("=")
    key, value = key.strip(), value.strip()
    if not sep or not key or not all(part.strip() for part in key.split(".")) or any(c.isspace() for c in key):
        raise ConfigError(f"--set {text!r}: expected SECTION.KEY=VALUE, e.g. fusion.confidence=0.99")
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value  # a bare word: text
    if _setting_type(key) is str and not isinstance(parsed, str):
        parsed = value  # text that reads as a number, a boolean or a date is still text here
    return key, parsed


def _setting_type(dotted: str) -> Any:
    """The type of the setting ``dotted`` names (``"fusion.confidence"`` -> float), or None if there is none."""
    cls: Any = Config
    for part in dotted.split("."):
        if not dataclasses.is_dataclass(cls) or part not in {f.name for f in dataclasses.fields(cls)}:
            return None
        cls = typing.get_type_hints(cls)[part]
    return cls


#: How messages call the overrides: ("overrides", "override") from Python, ("--set", "--set") from
#: the command line, which sets it around its loads (:func:`_overrides_called`).
_OVERRIDE_WORDS: contextvars.ContextVar[tuple[str, str]] = contextvars.ContextVar(
    "_OVERRIDE_WORDS", default=("overrides", "override")
)


def _with_overrides(shown: str, overrides: Mapping[str, Any], many: str = "overrides") -> str:
    """How messages name a config loaded with overrides: ``shown``, then the settings.

    Examples
    --------
    >>> _with_overrides("my.toml", {"data.path": "vp.txt"}, "--set")
    "my.toml (with --set data.path='vp.txt')"
    """
    if not overrides:
        return shown
    return f"{shown} (with {many} {', '.join(f'{k}={v!r}' for k, v in overrides.items())})"


@contextlib.contextmanager
def _overrides_called(many: str, one: str) -> Iterator[None]:
    """Within the block, messages about overrides call them ``many`` / ``one`` (the CLI: ``--set``)."""
    token = _OVERRIDE_WORDS.set((many, one))
    try:
        yield
    finally:
        _OVERRIDE_WORDS.reset(token)


def _apply_overrides(table: dict[str, Any], overrides: Mapping[str, Any], source: str) -> dict[str, Any]:
    """``table`` with each dotted key of ``overrides`` set (a copy; sections made as needed)."""
    import copy

    out = copy.deepcopy(table)
    one = _OVERRIDE_WORDS.get()[1]
    for dotted, value in overrides.items():
        parts = str(dotted).split(".")
        node = out
        for i, part in enumerate(parts[:-1]):
            prefix = ".".join(parts[:i + 1])
            kind = _setting_type(prefix)
            child = node.setdefault(part, {})
            if not isinstance(child, dict) and kind is not None and dataclasses.is_dataclass(kind):
                # the file's own mistake ("regional = 3"): said as without the override
                raise ConfigError(f"{source} [{prefix}]: expected a table, got {_type_name(child)} {child!r}")
            # a setting of the file's or of the schema's: the same answer whatever the file holds
            if not isinstance(child, dict) or (kind is not None and not dataclasses.is_dataclass(kind)):
                raise ConfigError(f"{source} {one} {dotted}: {prefix} is a setting, not a section")
            node = child
        if isinstance(node.get(parts[-1]), dict) or dataclasses.is_dataclass(_setting_type(str(dotted))):
            # a section of the file's or of the schema's: the same answer whatever the file holds
            raise ConfigError(f"{source} {one} {dotted}: {dotted} is a section; set one of its keys")
        node[parts[-1]] = value
    return out


def load_config(path: str | os.PathLike, overrides: Mapping[str, Any] | None = None) -> Config:
    """Read a configuration file.

    Parameters
    ----------
    path : path-like
        A TOML file (UTF-8, as TOML requires); keys it leaves out take their
        defaults, and ``name`` is then the file's stem.
    overrides : mapping of dotted key -> value, optional
        Settings that replace the file's (``{"fusion.confidence": 0.99}``;
        :func:`parse_override` reads them from ``--set`` text), checked like
        the file's own. A relative ``data.path`` given here is taken from the
        current folder, not the file's.

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        If the file is missing, not UTF-8 or not TOML, or on an unknown section or key,
        a wrong type or an out-of-range value (the message names the file,
        the section and the key, and lists the valid keys). A numpy integer or
        float is taken where the setting is an integer or a number.
    TypeError
        ``path`` is not a file name, or ``overrides`` is not a mapping (for
        ``"key=value"`` text, see :func:`parse_override`).

    Examples
    --------
    >>> cfg = load_config(default_config_path("synthetic"))
    >>> cfg.data.synthetic.robots
    4
    >>> load_config(default_config_path("synthetic"), {"data.synthetic.robots": 2}).data.synthetic.robots
    2
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"load_config: path must be a file name (str or path-like), got {type(path).__name__}")
    return _load(Path(path), overrides, str(path))


def _load(path: Path, overrides: Mapping[str, Any] | None, shown: str) -> Config:
    """:func:`load_config` of ``path``, its messages naming it ``shown`` (a built-in config: its name)."""
    try:
        with path.open("rb") as f:
            table = tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{path}: configuration file not found; {_built_in_hint(path)}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read configuration: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:  # tomllib decodes the bytes itself, before parsing
        raise ConfigError(
            f"{path}: not a text file (TOML must be UTF-8): byte 0x{exc.object[exc.start]:02x} at offset {exc.start}"
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except ValueError as exc:  # a NUL in the path: "embedded null byte", naming no file
        raise ConfigError(f"{str(path)!r}: not a file path ({exc})") from None
    source, hint = shown, None
    if overrides is not None and not isinstance(overrides, Mapping):
        raise TypeError(
            f"{shown}: overrides must be a mapping of dotted key -> value such as "
            f"{{'regional.hops': 3}}, got {type(overrides).__name__} (parse_override reads 'key=value' text)"
        )
    if overrides:
        many, one = _OVERRIDE_WORDS.get()
        overrides = dict(overrides)
        given = overrides.get("data.path")
        if isinstance(given, str) and given:  # as the user typed it: from the current folder
            overrides["data.path"] = _resolved_path(given, Path.cwd(), f"{shown} {one} data.path")
        file_table, file_source = table, _source_of(table)  # for the hint below
        table = _apply_overrides(table, overrides, source)
        source = _with_overrides(shown, overrides, many)
        new_source = _source_of(table)
        if new_source != file_source and new_source in DEFAULT_CONFIG_NAMES:
            rest = {k: v for k, v in overrides.items() if k != "data.source"}
            hint = (
                f"data.source={new_source!r} keeps the rest of {shown}, written for "
                f"{file_source!r}: start from the built-in {new_source!r} config instead"
            )
    try:
        config = config_from_dict({"name": path.stem, **table}, source)
    except ConfigError as exc:
        if hint is None or not _fits(file_table, rest):
            raise
        # the rest was fine for the file's own source: the switch of source is what broke it
        raise ConfigError(f"{exc} ({hint})") from None
    return _data_path_from(config, path)


def _fits(table: dict[str, Any], overrides: Mapping[str, Any]) -> bool:
    """Whether ``table`` with ``overrides`` makes a valid configuration."""
    try:
        config_from_dict(_apply_overrides(table, overrides, ""))
    except ConfigError:
        return False
    return True


def _source_of(table: Mapping[str, Any]) -> object:
    """The ``[data] source`` a raw TOML table gives (the default's when it says nothing)."""
    data = table.get("data", {})
    return data.get("source", DataConfig.source) if isinstance(data, dict) else None


def _data_path_from(config: Config, config_path: Path) -> Config:
    """``[data] path`` relative to the config file's folder (``~`` expanded), as a user writes it;
    the result is absolute.

    The two are joined, not normalised: ``link/../x`` means what the OS makes of it.
    """
    given = config.data.path
    if not given:
        return config
    # from the folder as it is now: the path stays right after a chdir (joined, not resolved)
    data_path = _resolved_path(given, config_path.absolute().parent, f"{config_path} [data]: path")
    return dataclasses.replace(config, data=dataclasses.replace(config.data, path=data_path))


def _resolved_path(given: str, folder: Path, where: str) -> str:
    """``given`` with ``~`` expanded, taken from ``folder`` when relative (joined, not normalised)."""
    try:
        path = Path(given).expanduser()
    except RuntimeError as exc:  # ~nosuchuser
        raise ConfigError(f"{where}: cannot expand {given!r} ({exc})") from None
    return str(path if path.is_absolute() else folder / path)


def default_config_path(name: str = "victoria_park"):
    """The built-in configuration file ``name`` (a :mod:`importlib.resources` traversable).

    Examples
    --------
    >>> default_config_path("synthetic").name
    'synthetic.toml'
    """
    if name not in DEFAULT_CONFIG_NAMES:
        raise ConfigError(f"no built-in configuration {name!r}; choose one of {list(DEFAULT_CONFIG_NAMES)}")
    return resources.files("mrslam.configs").joinpath(f"{name}.toml")


def default_config(name: str = "victoria_park", overrides: Mapping[str, Any] | None = None) -> Config:
    """The built-in configuration ``name``: ``"victoria_park"``, ``"synthetic"`` or ``"synthetic_large"``.

    ``overrides`` replace some of its settings, as in :func:`load_config`.

    ``synthetic_large`` is the benchmark scale (8 robots, 520 local maps).

    Read from the package's own copy, so it works from any folder after
    ``pip install .``.

    Examples
    --------
    >>> default_config().fusion.min_shared_trees
    4
    """
    resource = default_config_path(name)
    with resources.as_file(resource) as path:
        return _load(Path(path), overrides, name)


def named_config(spec: str | os.PathLike, overrides: Mapping[str, Any] | None = None) -> Config:
    """A config as the command line names one: a built-in name or a TOML file.

    A built-in name (:data:`DEFAULT_CONFIG_NAMES`, as a ``str``) is read from a file of
    that name when the current folder has one (a folder of that name does not count);
    anything else, and any ``Path``, is a path. ``overrides`` as in :func:`load_config`.

    Raises
    ------
    ConfigError
        As :func:`load_config`; for a file named like a built-in that is not a valid
        config by itself, the message adds that it shadows the built-in (it may be an
        output left there: ``--json synthetic``).

    Examples
    --------
    >>> named_config("synthetic").name  # no file named synthetic here
    'synthetic'
    """
    text = os.fspath(spec)
    builtin = isinstance(spec, str) and text in DEFAULT_CONFIG_NAMES  # a Path is always a file
    if builtin and not Path(text).is_file():
        return default_config(text, overrides)
    try:
        return load_config(text, overrides)
    except ConfigError as e:
        if not builtin or (overrides and _loads(text)):
            raise  # not the file's fault: an override's (renaming the file would not help)
        raise ConfigError(
            f"{e} (the file {text} in this folder shadows the built-in config {text!r}: "
            "rename it, or run from another folder)"
        ) from None


def _loads(path: str) -> bool:
    """Whether the file at ``path`` is a valid config by itself."""
    try:
        load_config(path)
    except ConfigError:
        return False
    return True


#: The defaults :func:`read_setting` gives for a missing section or key: the dataclasses' own.
_SECTION_DEFAULTS: dict[str, dict[str, Any]] = {
    name: {f.name: f.default for f in dataclasses.fields(cls)}
    for name, cls in (("fusion", FusionConfig), ("regional", RegionalConfig), ("solver", SolverConfig))
}
