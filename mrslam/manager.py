"""The central manager (paper section IV): local maps in, fused graphs, a minimum cycle basis and maps out.

:class:`MapManager` collects the robots' local maps one at a time
(:meth:`MapManager.submit`). For each map it

1. adds a node (and the branch from the robot's previous map) to the robot's
   graph and to the incremental minimum cycle basis (:class:`mrslam.mcb.CycleBasis`);
2. finds fusion candidates: earlier maps sharing enough trees (by tree id);
3. aligns the shared trees (:func:`mrslam.backend.align_trees`) and tests the
   alignment with a χ² test against the current estimate (same graph) or
   against the other pairs waiting between the same two graphs (across graphs,
   section IV-A, ``min_paired_nodes``);
4. applies what passes: maps whose nodes overlap strongly (``fusion.fuse_overlap``,
   shared / all trees of the two nodes) fuse (a fusion factor in gtsam,
   ``CycleBasis.fuse`` in the basis); a partial overlap is a loop closure (a
   ``BetweenFactorPose2`` and a basis chord, ``CycleBasis.add_edge``, between
   nodes that stay distinct); two graphs fuse when enough pairs agree, the
   lower-priority graph being re-expressed in the frame of the higher-priority one;
5. updates iSAM2 incrementally.

A submission is all or nothing: input iSAM2 could not use is refused up front
(ill-conditioned covariances, absurd magnitudes), and if anything still fails
while the map is added, the manager is restored to its state before the call
(:meth:`MapManager.submit`, Notes) and a ``SubmitError`` names the map and the cause.

Mapping between the basis and gtsam (README, "Central manager and regional maps"):
every local map is one ``Pose2`` variable, never removed. A basis node stands
for the set of maps fused into it (its *members*); its key is the surviving
map's key, whose variable is the node's reference. A basis edge stands for the
branch and loop-closure factors between members of its two nodes (several
after parallel edges collapse); fusion factors are internal to a node. Each robot graph has
one iSAM2 with a prior on its root; fusing graphs moves the absorbed graph's
factors (without its prior) into the kept graph's iSAM2.

gtsam is used here and in :mod:`mrslam.backend` only.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import numbers
import os
import time
import types
from collections import Counter, OrderedDict
from dataclasses import dataclass, field
from typing import Any, Hashable, Iterable, Iterator, Literal, Mapping, cast

import gtsam
import networkx as nx
import numpy as np

from .backend.alignment import align_trees
from .backend.chi2 import chi2_quantile
from .backend.factors import PoseFactor, check_conditioning, well_conditioned
from .backend.regions import check_region_arguments, fundamental_cycles_within, region_nodes, select_region
from .backend.se2 import wrap_angle
from .backend.solver import IncrementalSolver, as_xyt, pose2
from .checks import MAX_NUMBER, NeedsPickleProtocol2, apart, holds_bool, is_finite_real, is_integer, robot_numbers, shown
from .config import (
    ROOT_PRIOR_SIGMA_RANGE,
    Config,
    FusionConfig,
    ProtocolConfig,
    RegionalConfig,
    SolverConfig,
    dealt_robots,
    factorization_problem,
    read_setting,
)
from .errors import ConfigError, GraphError, SubmitError, UnknownKeyError, first_paragraph
from .keys import MapKey
from .localmap import LocalMap
from .mcb import CycleBasis
from .reports import FusionCandidate, GlobalMap, GraphFusion, RegionalMap, StepReport

__all__ = ["MapManager", "MIN_EDGE_WEIGHT", "MAX_COORDINATE", "ROTATION_TOL", "REGION_CACHE_SIZE", "CYCLE_BASES"]

#: Floor of basis edge weights (metres): fused maps can sit on the same spot.
MIN_EDGE_WEIGHT = 1e-3
#: Largest ``to_next`` translation and tree distance from a map's reference
#: (metres) a submission may carry: local maps are tens of metres across.
MAX_COORDINATE = 1e6
#: How far from 1 the norm of a submitted ``to_next``'s rotation (cos, sin) may be. gtsam's poses
#: drift from 1 by about 1e-15 per composition (3e-13 after 10,000) and float32 storage by 1e-8;
#: one read back by ``Pose2.deserialize`` can hold any pair, and one of (0, 0) or (1e200, 1e200)
#: made every later map of its robot unsolvable.
ROTATION_TOL = 1e-6
#: How far (m, rad) a submitted trajectory's row 0 may lie from the origin it must be.
_ORIGIN_TOL = 1e-3
#: How many regional iSAM2 problems :meth:`MapManager.regional_map` keeps (least recently used dropped).
REGION_CACHE_SIZE = 32

#: ``MapManager.regional_map(cycle_basis=...)``: the incremental MCB (the default), the
#: fundamental basis of the same tree, or every basis edge among the region's nodes.
CYCLE_BASES = ("minimum", "fundamental", "all")

# manager tables whose values a submission replaces but never changes in place:
# a shallow copy is their undo (see MapManager._transaction)
_SHALLOW_TABLES = (
    "_maps", "_to_next", "_next_index", "_node_of", "_members", "_graph_of", "_solvers", "_factors",
    "_trees", "_tree_sets", "_node_trees",
)


def _cause(e: BaseException) -> str:
    """``Type: first paragraph of the message`` on one line (gtsam's messages start
    with a newline, break the sentence before the variable and append advice)."""
    text = first_paragraph(e)
    return type(e).__name__ if text == type(e).__name__ else f"{type(e).__name__}: {text}"


@dataclass(frozen=True, eq=False)
class _Pair:
    """A cross-graph fusion candidate waiting for partners: ``a`` (older map), ``b`` (new map), ``aTb``."""

    a: MapKey
    b: MapKey
    measured: np.ndarray
    covariance: np.ndarray
    shared: int = 0
    ratio: float = 1.0

    def flipped(self, covariance: np.ndarray) -> "_Pair":
        """The same pair seen from ``b`` (``covariance`` is that of ``bTa``)."""
        return _Pair(self.b, self.a, as_xyt(pose2(self.measured).inverse()), covariance, self.shared, self.ratio)


_Kind = Literal["same-graph", "cross-graph"]


@contextlib.contextmanager
def _blamed_on(a: MapKey, b: MapKey) -> Iterator[None]:
    """gtsam failing in the block rejects candidate a–b: it becomes :class:`_Unsolvable`.

    gtsam's C++ exceptions arrive as plain RuntimeError; a subclass (RecursionError,
    ...) is a bug and goes on as it is.
    """
    try:
        yield
    except RuntimeError as e:
        if type(e) is not RuntimeError:
            raise
        raise _Unsolvable((a, b), _cause(e)) from e


@contextlib.contextmanager
def _timed(timings: dict[str, float], phase: str) -> Iterator[None]:
    """Add the block's wall time to ``timings[phase]``, also when it raises (a round of a
    submission undone by _Unsolvable reports its time in the redone round's report)."""
    t = time.perf_counter()
    try:
        yield
    finally:
        timings[phase] += time.perf_counter() - t


class _Unsolvable(Exception):
    """gtsam could not apply candidate ``pair`` (e.g. an indeterminate system): submit redoes
    the submission without it, as a rejected candidate."""

    def __init__(self, pair: tuple[MapKey, MapKey], reason: str):
        super().__init__(f"the solver could not apply {pair[0]}–{pair[1]}: {reason}")
        self.pair, self.reason = pair, reason


@dataclass(eq=False)
class _Step:
    """What one submission (or proposal) did so far; filled by the decision helpers."""

    candidates: list = field(default_factory=list)
    fusions: list = field(default_factory=list)
    graph_fusions: list = field(default_factory=list)
    loops: list = field(default_factory=list)
    chords: int = 0
    stats: Counter = field(default_factory=Counter)
    timings: dict[str, float] = field(default_factory=lambda: {"match": 0.0, "basis": 0.0, "solve": 0.0})
    unsolvable: dict[tuple[MapKey, MapKey], str] = field(default_factory=dict)  # candidates to reject, why


@dataclass(eq=False)
class _RegionCache:
    solver: IncrementalSolver
    factor_ids: set
    anchor: MapKey


def _cfg(section: Any, name: str, default: Any) -> Any:
    return getattr(section, name, default) if section is not None else default


def _unknown(names: list[str], what: str) -> str:
    return f"unknown {what} {names[0]!r}" if len(names) == 1 else f"unknown {what}s {', '.join(map(repr, names))}"


_READ_SECTIONS = {"fusion": FusionConfig, "regional": RegionalConfig, "solver": SolverConfig}


def _attribute_names(obj: Any) -> list[str] | None:
    """The names an object built in Python gives its settings (a dataclass's fields, a
    namedtuple's, an instance's ``__dict__``), or None where they cannot be listed."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return [f.name for f in dataclasses.fields(obj)]
    if isinstance(obj, tuple) and hasattr(obj, "_fields"):
        return [str(name) for name in obj._fields]
    if isinstance(obj, (type, types.ModuleType)) or not hasattr(obj, "__dict__"):
        return None  # a class or a module lists every dunder; a slotted object nothing
    return [str(name) for name in vars(obj) if not str(name).startswith("_")]


def _not_settings(value: Any) -> bool:
    return isinstance(value, (Mapping, str, bytes, os.PathLike, numbers.Number))


def _sections(config: Any) -> tuple[Any, Any, Any]:
    """``config``'s fusion, regional and solver sections (None where it has none), refusing
    shapes whose settings would be ignored without a word: a dict or text for the config or a
    section (attributes are read, not keys), or a name that a config built in Python (a
    ``SimpleNamespace``, a dataclass, a namedtuple) misspells."""
    where = "MapManager: config"
    if config is None:  # every default
        return None, None, None
    if _not_settings(config):
        hint = " (a dict: mrslam.config.config_from_dict(...))" if isinstance(config, Mapping) else (
            " (a name or path: mrslam.default_config(...) / mrslam.load_config(...))"
            if isinstance(config, (str, os.PathLike)) else "")
        raise TypeError(f"{where} must be a mrslam Config{hint}, got {type(config).__name__}")
    if not isinstance(config, Config):
        known = [f.name for f in dataclasses.fields(Config)]
        unknown = [k for k in _attribute_names(config) or () if k not in known]
        if unknown:
            valid = ", ".join(k for k in known if k != "name")
            raise ConfigError(f"{where} has {_unknown(unknown, 'section')}; valid sections: {valid}")
    # protocol: robots may be an int or a list of them (what a Stream-like protocol says)
    checked = {**_READ_SECTIONS, "protocol": ProtocolConfig}
    extra = {"protocol": ["robots"]}
    for name, kind in checked.items():
        section = getattr(config, name, None)
        if section is None or isinstance(section, kind):
            continue
        if _not_settings(section):
            raise TypeError(
                f"{where}.{name} must be a {kind.__name__} (or an object with its settings as attributes), "
                f"got {type(section).__name__}"
            )
        known = [f.name for f in dataclasses.fields(kind)] + extra.get(name, [])
        unknown = [k for k in _attribute_names(section) or () if k not in known]
        if unknown:
            raise ConfigError(f"{where}.{name}: {_unknown(unknown, 'key')}; valid keys: {', '.join(known)}")
    fusion, regional, solver = (getattr(config, name, None) for name in _READ_SECTIONS)
    return fusion, regional, solver


def _robots_from_config(config: Any) -> frozenset[int] | None:
    protocol = getattr(config, "protocol", None)
    for name in ("robots", "maps_per_robot"):
        value = getattr(protocol, name, None)
        if isinstance(value, int) and not isinstance(value, bool):
            return frozenset(range(1, value + 1))
        if isinstance(value, (list, tuple)) and value:
            count = len(value) if name == "robots" else (dealt_robots(protocol) or 0)
            return frozenset(range(1, count + 1))
    return None


def _real_array(value: Any) -> np.ndarray | None:
    """``value`` as a new float array, or None unless it holds real numbers only (no text, complex, bools)."""
    try:
        a = np.array(value)
    except (TypeError, ValueError):  # ragged nesting
        return None
    # numpy reads [True, 0, 0] as ints: the dtype alone does not show a bool among numbers
    return a.astype(float) if a.dtype.kind in "iuf" and not holds_bool(value) else None


def _shown(value: Any) -> str:
    """A short one-line description of a refused argument: an array's shape and dtype, else its repr."""
    if hasattr(value, "shape") and hasattr(value, "dtype"):
        return f"shape {tuple(value.shape)} {value.dtype}"
    text = " ".join(repr(value).split())
    return text if len(text) <= 60 else text[:57] + "..."


def _mahalanobis(innovation: np.ndarray, covariance: np.ndarray) -> float:
    """``νᵀ Σ⁻¹ ν``; LinAlgError unless ``Σ`` is positive definite (an indefinite one could
    give a negative χ², which would pass any test)."""
    np.linalg.cholesky(covariance)
    return float(innovation @ np.linalg.solve(covariance, innovation))


class MapManager(NeedsPickleProtocol2):
    """The central manager of section IV: fuses local maps and graphs, keeps the MCB and the GTSAM map.

    Parameters
    ----------
    config : Config or None
        None takes every default. Reads ``config.fusion`` (``min_shared_trees``, ``min_shared_ratio``,
        ``fuse_overlap``, ``confidence``, ``min_paired_nodes``), ``config.regional.hops`` and
        ``config.solver`` (``relinearize_threshold``, ``relinearize_skip``,
        ``root_prior_sigmas``, ``factorization``). Missing keys take the paper's defaults.
    robots : iterable of int, optional
        The robots allowed to submit (default: robots 1 to k of ``config.protocol``,
        k from its ``maps_per_robot``, or on an object built in Python from a
        ``robots`` attribute, a count or a sequence of one entry per robot;
        if the config does not say, any robot).

    Raises
    ------
    TypeError
        ``config`` or one of the sections read is a dict or text (the
        manager reads attributes, so their settings would be ignored; build a
        Config with ``config_from_dict``, ``default_config`` or ``load_config``),
        or a bad ``robots``.
    ConfigError
        A setting out of its range, or, in a config built in Python, a section
        or key that a Config does not have (a misspelled name would be ignored).
    ValueError
        A bad ``alignment_inflation`` or robot number, or robots (given, or from the
        config) that admit no robot at all: every map would be refused.

    Attributes
    ----------
    counters : collections.Counter
        Running totals over the submissions and proposals (one that raises
        adds nothing: its transaction restores them): ``maps``, ``fusions_accepted`` (node fusions
        applied), ``loop_closures``, ``chords`` (loop closures that became new
        basis chords), ``fusions_rejected``, ``fusions_redundant``,
        ``graph_fusions`` and ``pairs_queued`` (cross-graph pairs that were
        put on the waiting list, ever; :attr:`pending` holds those still
        waiting, which is the replay summary's ``pairs_pending``).

    Examples
    --------
    >>> import numpy as np, gtsam
    >>> from types import SimpleNamespace
    >>> from mrslam.keys import MapKey
    >>> from mrslam.localmap import LocalMap
    >>> m = LocalMap(1, 0, MapKey(1, 0), gtsam.Pose2(10, 0, 0), np.eye(3) * 0.01,
    ...              np.zeros((0, 2)), np.zeros((0, 2, 2)), np.zeros(0, int), np.zeros((1, 3)), 10.0)
    >>> mgr = MapManager(SimpleNamespace(), robots=[1])
    >>> mgr.submit(m).node
    MapKey(robot=1, index=0)
    >>> len(mgr.global_map().poses)
    1
    """

    #: ``[solver] factorization`` of the solvers this manager creates; the class value is the default a
    #: manager pickled before the setting existed reads (``__init__`` sets its own)
    factorization: str = SolverConfig.factorization

    def __copy__(self) -> "MapManager":
        """``copy.copy`` is ``copy.deepcopy`` (exact: each iSAM2 by its copy constructor). A
        shallow copy shared every table, the basis and the solvers: a submission to it
        changed the original, which then refused its own next map ("factor id ... already in
        the solver")."""
        import copy

        return copy.deepcopy(self)

    def __init__(
        self, config: Any, *, robots: Iterable[int] | None = None, alignment_inflation: float | str = "trees"
    ):
        fusion, regional, solver = _sections(config)
        self.config = config
        # load_config checks these too; a config built in Python (a SimpleNamespace,
        # dataclasses.replace) reaches the manager as is: check what is read here
        # (relinearize_skip = 0 killed the process with SIGFPE inside gtsam)
        self.min_shared_trees = read_setting(fusion, "fusion", "min_shared_trees")
        self.min_shared_ratio = read_setting(fusion, "fusion", "min_shared_ratio")
        self.fuse_overlap = read_setting(fusion, "fusion", "fuse_overlap")
        self.confidence = read_setting(fusion, "fusion", "confidence")
        self.min_paired_nodes = read_setting(fusion, "fusion", "min_paired_nodes")
        self.regional_hops = read_setting(regional, "regional", "hops")
        self.relinearize_threshold = read_setting(solver, "solver", "relinearize_threshold")
        self.relinearize_skip = read_setting(solver, "solver", "relinearize_skip")
        raw = _cfg(solver, "root_prior_sigmas", SolverConfig.root_prior_sigmas)
        lo, hi = ROOT_PRIOR_SIGMA_RANGE
        items = list(raw) if isinstance(raw, (tuple, list, np.ndarray)) else []
        if len(items) != 3 or not all(is_finite_real(x) and lo <= x <= hi for x in items):
            raise ConfigError(
                f"[solver] root_prior_sigmas must be three numbers in [{lo:g}, {hi:g}] (x m, y m, theta rad), got {raw!r}"
            )
        sig = np.array(items, dtype=float)
        self.root_prior_covariance = np.diag(sig**2)
        factorization = _cfg(solver, "factorization", SolverConfig.factorization)
        if (problem := factorization_problem(factorization)) is not None:
            raise ConfigError(f"[solver] factorization {problem}")
        self.factorization = str(factorization)  # the setting ("auto" too); factorizations() gives the ones in use
        self.threshold = chi2_quantile(self.confidence, 3)
        if not (alignment_inflation == "trees" if isinstance(alignment_inflation, str)
                else is_finite_real(alignment_inflation) and alignment_inflation >= 1.0):
            raise ValueError(
                f"MapManager: alignment_inflation must be 'trees' or a finite number >= 1, got {alignment_inflation!r}"
            )
        self.alignment_inflation = alignment_inflation
        self.robots = robot_numbers(robots, "MapManager") if robots is not None else _robots_from_config(config)
        if self.robots is not None and not self.robots:  # every submit would be refused as an unknown robot
            given = f"robots={shown(robots)}" if robots is not None else "the config's [protocol] (robots, maps_per_robot)"
            raise ValueError(f"MapManager: {given} admits no robot; give robot numbers >= 1 (or None: any robot)")

        self._basis = CycleBasis()
        self._maps: dict[MapKey, LocalMap] = {}
        self._to_next: dict[MapKey, gtsam.Pose2] = {}  # each map's to_next, never handed out
        self._next_index: dict[int, int] = {}
        self._node_of: dict[MapKey, MapKey] = {}
        self._members: dict[MapKey, list[MapKey]] = {}
        self._graph_of: dict[MapKey, MapKey] = {}  # map key -> root key of its graph
        self._solvers: dict[MapKey, IncrementalSolver] = {}  # root -> iSAM2 of that graph
        self._factors: dict[int, PoseFactor] = {}
        self._adjacent: dict[MapKey, dict[MapKey, set[int]]] = {}  # node -> neighbour -> branch factor ids
        self._internal: dict[MapKey, set[int]] = {}  # node -> factor ids between its members
        self._trees: dict[int, frozenset[MapKey]] = {}  # tree id -> maps that saw it
        self._tree_sets: dict[MapKey, dict[int, int]] = {}  # map -> tree id -> row
        self._node_trees: dict[MapKey, frozenset[int]] = {}  # basis node -> trees of its members
        self._tree_cache: tuple | None = None  # (maps counted, rows, positions, covariances, ids)
        self._pending: list[_Pair] = []
        self._regions: OrderedDict[tuple, _RegionCache] = OrderedDict()  # LRU, REGION_CACHE_SIZE entries
        self._undo_solvers: dict[MapKey, IncrementalSolver] | None = None  # inside a transaction: iSAM2 copies
        self._submissions = 0
        self._fid_counter = 0
        self.counters: Counter = Counter()

    # ------------------------------------------------------------------ reads
    @property
    def basis(self) -> CycleBasis:
        """The incremental minimum cycle basis (:class:`mrslam.mcb.CycleBasis`), live.

        Read it (``cycles()``, ``weight()``, ``graph()``, ``stats``); do not change it:
        an ``add_node``, ``add_edge`` or ``fuse`` here puts it out of step with the
        manager's maps and factors (a later ``submit`` of that map is then refused).
        Take ``basis.copy()`` for what-if updates.
        """
        return self._basis

    @property
    def submissions(self) -> int:
        """How many maps :meth:`submit` has accepted (a refused submission does not count)."""
        return self._submissions

    @property
    def maps(self) -> Mapping[MapKey, LocalMap]:
        """Every accepted map by key, in submission order: the manager's copies (read-only arrays).

        A new dict at each call; fused maps are still listed under their own key
        (:meth:`node_of` gives the node that holds them).
        """
        return dict(self._maps)

    @property
    def factors(self) -> Mapping[int, PoseFactor]:
        """Every factor of the GTSAM map, by id: branches, fusions, loop closures and root priors.

        A new dict at each call (``PoseFactor.kind`` says which is which); an
        absorbed graph's root prior is gone once its graph fuses into another.
        """
        return dict(self._factors)

    @property
    def pending(self) -> tuple[tuple[MapKey, MapKey], ...]:
        """Cross-graph pairs waiting for ``min_paired_nodes`` agreeing partners."""
        return tuple((p.a, p.b) for p in self._pending)

    def node_of(self, key: MapKey | str) -> MapKey:
        """The basis node a map was fused into (the map's own key if never fused)."""
        return self._node_of[self._known(key)]

    def members(self, node: MapKey | str) -> tuple[MapKey, ...]:
        """The maps a basis node stands for (its gtsam variables)."""
        node = self._as_key(node)
        if node not in self._members:
            raise UnknownKeyError(f"{node} is not a basis node")
        return tuple(self._members[node])

    def node_overlap(self, a: MapKey | str, b: MapKey | str) -> float:
        """Overlap of the basis nodes of maps a and b: shared trees / all their trees (Jaccard).

        Parameters
        ----------
        a, b : MapKey or str
            Submitted maps (``"r1:5"`` names ``MapKey(1, 5)``).

        Returns
        -------
        float
            In [0, 1]: 1.0 when ``a`` and ``b`` are in one node (whatever its
            trees) or their two nodes saw exactly the same trees; 0.0 when the
            two nodes share no tree (two distinct nodes without trees too).

        Raises
        ------
        UnknownKeyError
            ``a`` or ``b`` was not submitted.

        Notes
        -----
        A node's trees are those of every map fused into it. An accepted
        same-graph candidate fuses the two nodes when this reaches
        ``fuse_overlap``; below it, it becomes a loop closure. O(trees of the
        two nodes).
        """
        na, nb = self.node_of(a), self.node_of(b)
        if na == nb:
            return 1.0
        ta, tb = self._node_trees[na], self._node_trees[nb]
        return len(ta & tb) / len(ta | tb) if ta or tb else 0.0

    def root_of(self, key: MapKey | str) -> MapKey:
        """Root key of the graph a map belongs to."""
        return self._graph_of[self._known(key)]

    def graphs(self) -> tuple[MapKey, ...]:
        """Roots of the current graphs, highest priority first."""
        return tuple(sorted(self._solvers, key=lambda r: (r.robot, r.index)))

    def factorizations(self) -> dict[MapKey, str]:
        """The factorization each graph's iSAM2 uses now, by root (``graphs()`` order):
        ``"cholesky"`` or ``"qr"``. Under ``[solver] factorization = "auto"`` a graph's
        solver is ``"qr"`` once Cholesky failed on it (``IncrementalSolver.factorization``);
        a graph fusion keeps the higher-priority graph's solver, and its factorization."""
        return {root: self._solvers[root].factorization for root in self.graphs()}

    def estimate(self, key: MapKey | str) -> gtsam.Pose2:
        """Current iSAM2 estimate of a map's reference, in its graph's frame (a copy)."""
        key = self._known(key)
        return gtsam.Pose2(self._solvers[self._graph_of[key]].estimate(key))

    def covariance(self, key: MapKey | str) -> np.ndarray:
        """Marginal 3x3 covariance of a map's reference pose from its graph's iSAM2 (a read-only copy).

        gtsam's convention for a ``Pose2``: x, y, theta in the tangent space at the
        estimate (x, y along the local map's own axes, i.e. its reference pose's heading,
        not the graph's frame the pose is given in: :func:`mrslam.backend.se2.world_covariance`
        rotates them there), as :attr:`RegionalMap.covariances
        <mrslam.reports.RegionalMap.covariances>`; a graph's root is fixed by its prior
        (``[solver] root_prior_sigmas``), so uncertainty grows away from it.

        Raises
        ------
        UnknownKeyError
            A key that was never submitted.

        Examples
        --------
        >>> import numpy as np
        >>> from mrslam.runner import demo_run
        >>> manager, _ = demo_run()
        >>> root, far = manager.covariance("r1:0"), manager.covariance("r2:2")
        >>> root.shape, bool(np.all(np.linalg.eigvalsh(far) > 0)), bool(far[0, 0] > root[0, 0])
        ((3, 3), True, True)
        """
        key = self._known(key)
        out = np.array(self._solvers[self._graph_of[key]].marginal_covariance(key), dtype=float)
        out.flags.writeable = False
        return out

    def factors_of_edge(self, u: MapKey | str, v: MapKey | str) -> tuple[PoseFactor, ...]:
        """The gtsam factors a basis edge stands for."""
        u, v = self._as_key(u), self._as_key(v)
        if u not in self._adjacent or v not in self._adjacent[u]:
            raise UnknownKeyError(f"no basis edge {u}–{v}")
        return tuple(self._factors[i] for i in sorted(self._adjacent[u][v]))

    def export_g2o(self, path: str | os.PathLike) -> tuple[int, int]:
        """Write the pose graph to ``path`` in g2o's format; returns ``(vertices, edges)``.

        One ``VERTEX_SE2`` per map (its current estimate, in its graph's frame;
        id ``robot * 1,000,000 + index``, :func:`mrslam.backend.g2o.vertex_id`)
        and one ``EDGE_SE2`` per factor but the graphs' priors (branches,
        fusions, loop closures, with their covariances as information
        matrices), then one ``FIX`` line naming each graph's root (what its prior
        does here: it fixes the graph's frame). ``gtsam.readG2o`` and g2o's tools
        read it. Graphs that have not fused are in their own frames, with no edge
        between them.

        Raises
        ------
        TypeError
            ``path`` is not a file name (an int would be a file descriptor).
        OSError
            The file cannot be written.

        Examples
        --------
        >>> import os, tempfile
        >>> from mrslam.runner import demo_run
        >>> manager, _ = demo_run()
        >>> manager.export_g2o(os.path.join(tempfile.mkdtemp(), "demo.g2o"))  # 6 maps, 15 factors but the prior
        (6, 14)
        """
        from .backend.g2o import write_g2o

        poses = {k: self.estimate(k) for k in self._maps}
        edges = [(f.a, f.b, f.measured, f.covariance) for f in self._factors.values() if f.kind != "prior"]
        return write_g2o(path, poses, edges, fixed=self.graphs())

    def global_map(self) -> GlobalMap:
        """Every reference pose (frame of its graph's root) and every tree (information-weighted mean).

        Examples
        --------
        See :class:`MapManager`.
        """
        poses: dict[MapKey, gtsam.Pose2] = {}
        for root, solver in self._solvers.items():
            poses.update(solver.estimates())
        landmarks, landmark_graph = self._landmarks(self._maps, poses, self._graph_of.__getitem__)
        # copies of the solver's Pose2 objects (gtsam's are not immutable: deserialize writes into one)
        poses = {k: gtsam.Pose2(p) for k, p in poses.items()}
        return GlobalMap(poses=poses, landmarks=landmarks, graph_of=self._graph_of, landmark_graph=landmark_graph)

    # --------------------------------------------------------------- validation
    @staticmethod
    def _as_key(key: Any) -> Any:
        """A ``"r1:5"`` string as the MapKey it names (every read takes both); a MapKey of
        numpy integers as one of ints. A key of other fields is refused: ``MapKey(True, 0.0)``
        equals ``MapKey(1, 0)``, and kept as given it would reach the factors and the g2o ids."""
        if isinstance(key, str):
            return MapKey.parse(key)
        if not isinstance(key, MapKey):
            raise UnknownKeyError(f"{key!r} is not a map key (a MapKey, or a string such as 'r1:5')")
        if type(key.robot) is int and type(key.index) is int:
            return key
        if not (is_integer(key.robot) and is_integer(key.index)):
            raise UnknownKeyError(f"{key!r} is not a map key: its robot and index must be integers")
        return MapKey(int(key.robot), int(key.index))

    def _known(self, key: Any) -> MapKey:
        key = self._as_key(key)
        if key not in self._node_of:
            raise UnknownKeyError(f"map {key} has not been submitted")
        return key

    def _validate(self, m: Any) -> LocalMap:
        """Check a submission; return the copy the manager keeps (read-only arrays, a fresh ``Pose2``).

        The checks run on the copy, so what was checked is what is stored,
        whatever the caller does with its arrays afterwards.
        """
        if not isinstance(m, LocalMap):
            raise SubmitError(f"submit expects a LocalMap, got {type(m).__name__}")
        where = f"local map {MapKey(m.robot, m.index)}"  # 'r1:5'; a repr for a non-integer, a huge one
        if isinstance(m.robot, bool) or isinstance(m.index, bool) or \
                not isinstance(m.robot, (int, np.integer)) or not isinstance(m.index, (int, np.integer)):
            raise SubmitError(f"{where}: robot and index must be integers")
        if m.robot > MAX_NUMBER or m.index > MAX_NUMBER:  # (a number's own str() fails beyond 4300 digits)
            raise SubmitError(f"{where}: robot and index numbers have at most 18 digits (at most {MAX_NUMBER:,})")
        if m.robot < 1:
            raise SubmitError(f"{where}: robots are numbered from 1, got robot {m.robot}")
        if self.robots is not None and m.robot not in self.robots:
            raise SubmitError(f"{where}: unknown robot {m.robot} (known: {sorted(self.robots)})")
        if not isinstance(m.key, MapKey) or m.key != MapKey(int(m.robot), int(m.index)):
            raise SubmitError(f"{where}: key {m.key!r} does not match robot/index")
        if not (is_integer(m.key.robot) and is_integer(m.key.index)):  # MapKey(True, 0.0) == MapKey(1, 0)
            raise SubmitError(f"{where}: key fields must be integers, got {m.key!r}")
        expected = self._next_index.get(int(m.robot), 0)
        if m.index < 0:
            raise SubmitError(f"{where}: map indices are numbered from 0, got index {m.index}")
        if m.index != expected:
            kind = "repeated" if m.index < expected else "out-of-order"
            raise SubmitError(f"{where}: {kind} index {m.index}, expected index {expected} of robot {m.robot}")
        if not isinstance(m.to_next, gtsam.Pose2):
            raise SubmitError(f"{where}: to_next must be a gtsam.Pose2, got {type(m.to_next).__name__}")
        t = np.array([m.to_next.x(), m.to_next.y(), m.to_next.theta()], dtype=np.float64)
        rot = m.to_next.rotation()
        cs = (float(rot.c()), float(rot.s()))
        if not np.isfinite(t).all():
            raise SubmitError(f"{where}: to_next has non-finite values {t.tolist()}")
        norm = math.hypot(*cs)
        if not abs(norm - 1.0) <= ROTATION_TOL:  # a Pose2 read back by deserialize() can hold any c, s
            raise SubmitError(
                f"{where}: to_next is not a rigid motion: its rotation has cos, sin = {cs[0]:.6g}, {cs[1]:.6g} "
                f"(norm {apart(norm, 1.0)}, not within {ROTATION_TOL:g} of 1)"
            )
        if math.hypot(t[0], t[1]) > MAX_COORDINATE:
            raise SubmitError(
                f"{where}: to_next translation {apart(math.hypot(t[0], t[1]), MAX_COORDINATE)} m exceeds {MAX_COORDINATE:.0e} m"
            )
        fields: dict[str, Any] = {}
        for name in ("to_next_covariance", "trees", "tree_covariances", "tree_ids", "trajectory"):
            raw = getattr(m, name)
            try:
                a = np.array(raw)  # a copy: the caller keeps its own arrays
            except (TypeError, ValueError) as e:
                raise SubmitError(f"{where}: {name} is not an array ({e})") from None
            if a.dtype.kind != "b" and holds_bool(raw):  # numpy read [[True, 0, 0], ...] as numbers
                raise SubmitError(f"{where}: {name} holds a bool among its numbers (True is not 1 here)")
            a.setflags(write=False)
            fields[name] = a
        for name, shape in (("to_next_covariance", "(3, 3)"), ("tree_covariances", "(k, 2, 2)")):
            a = fields[name]
            if a.dtype.kind not in "iuf":  # complex, text, bool, objects: astype(float) would drop or fail
                raise SubmitError(f"{where}: {name} must be a {shape} array of real numbers, got shape {a.shape} {a.dtype}")
        try:
            check_conditioning(fields["to_next_covariance"].astype(float), (3, 3), "to_next_covariance")
        except (TypeError, ValueError) as e:
            raise SubmitError(f"{where}: {e}") from None
        trees = fields["trees"]
        if trees.dtype.kind not in "iuf" or trees.ndim != 2 or trees.shape[1] != 2:
            raise SubmitError(f"{where}: trees must be a (k, 2) array of numbers, got shape {trees.shape} {trees.dtype}")
        k = len(trees)
        bad = ~np.isfinite(trees).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            n = int(bad.sum())
            raise SubmitError(f"{where}: trees are not finite ({n} row{'s' * (n != 1)}, first row {i}: {trees[i].tolist()})")
        if k and float(np.hypot(trees[:, 0], trees[:, 1]).max()) > MAX_COORDINATE:
            raise SubmitError(f"{where}: a tree lies more than {MAX_COORDINATE:.0e} m from the map's reference")
        ids = fields["tree_ids"]
        if ids.shape != (k,) or (k and not np.issubdtype(ids.dtype, np.integer)):
            raise SubmitError(f"{where}: tree_ids must be k={k} integers, got shape {ids.shape} {ids.dtype}")
        if k and (int(ids.min()) < 0 or int(ids.max()) > np.iinfo(np.int64).max):
            raise SubmitError(f"{where}: tree ids must be non-negative 64-bit integers, got {int(ids.min())}..{int(ids.max())}")
        if len(set(ids.tolist())) != k:
            raise SubmitError(f"{where}: repeated tree ids")
        covs = fields["tree_covariances"]
        if covs.shape != (k, 2, 2):
            raise SubmitError(f"{where}: tree_covariances must be (k, 2, 2) with k={k}, got {covs.shape}")
        try:
            suspects = np.flatnonzero(~well_conditioned(covs)) if k else ()
            for i in map(int, suspects):  # the vectorised test flagged them; check_conditioning says why
                check_conditioning(covs[i].astype(float), (2, 2), f"tree_covariances[{i}] (tree {ids[i]})")
        except (TypeError, ValueError) as e:
            raise SubmitError(f"{where}: {e}") from None
        traj = fields["trajectory"]
        if traj.dtype.kind not in "iuf" or traj.ndim != 2 or traj.shape[1] != 3 or not len(traj):
            raise SubmitError(f"{where}: trajectory must be a (p, 3) array of poses (x, y, theta), got shape {traj.shape} {traj.dtype}")
        if not np.isfinite(traj).all():
            i = int(np.flatnonzero(~np.isfinite(traj).all(axis=1))[0])
            raise SubmitError(f"{where}: trajectory is not finite (first row {i}: {traj[i].tolist()})")
        if float(np.abs(traj[:, :2]).max()) > MAX_COORDINATE:
            raise SubmitError(f"{where}: a trajectory pose lies more than {MAX_COORDINATE:.0e} m from the map's reference")
        first = (float(traj[0, 0]), float(traj[0, 1]), float(wrap_angle(traj[0, 2])))
        if max(abs(v) for v in first) > _ORIGIN_TOL:  # the map's frame is its first pose
            raise SubmitError(
                f"{where}: trajectory row 0 must be the map's reference, the origin (0, 0, 0) within "
                f"{_ORIGIN_TOL:g}; got {traj[0].tolist()} (poses in another frame?)"
            )
        d = m.distance
        try:
            ok = not isinstance(d, (bool, np.bool_)) and isinstance(d, (int, float, np.integer, np.floating)) \
                and math.isfinite(d) and d >= 0
        except OverflowError:  # an int beyond float range
            ok = False
        if not ok:
            shown = f"an integer of {len(str(d))} digits" if isinstance(d, int) and d.bit_length() > 64 else repr(d)
            raise SubmitError(f"{where}: distance must be a finite number of metres >= 0, got {shown}")
        ids_of_poses = m.pose_ids  # informational (first, last pose id of the run), but the copy must own it
        if not (isinstance(ids_of_poses, (tuple, list, np.ndarray)) and len(ids_of_poses) == 2
                and all(is_integer(x) for x in ids_of_poses)):
            raise SubmitError(f"{where}: pose_ids must be two integers (first, last pose id), got {_shown(ids_of_poses)}")
        # Pose2's copy constructor keeps the rotation bit for bit (rebuilding from theta would not)
        to_next = gtsam.Pose2(m.to_next)
        key = MapKey(int(m.robot), int(m.index))  # the stored copy's key and numbers are plain ints
        return dataclasses.replace(m, robot=key.robot, index=key.index, key=key, to_next=to_next,
                                   pose_ids=(int(ids_of_poses[0]), int(ids_of_poses[1])), **fields)

    # ------------------------------------------------------------------ submit
    def submit(self, local_map: LocalMap, *, step: int = -1) -> StepReport:
        """Add one local map: node and branch, fusion candidates, fusions, iSAM2 update.

        Parameters
        ----------
        local_map : LocalMap
            The next map of its robot (indices 0, 1, 2, ... per robot).
        step : int
            Protocol step (0-based), for the report only; -1, the default,
            outside a protocol. An integer >= -1 (numpy integers too; not a
            bool, not a float).

        Returns
        -------
        StepReport

        Raises
        ------
        SubmitError
            ``step`` is not an integer >= -1 (named in the message);
            unknown robot, repeated or out-of-order index, non-finite or
            implausible (beyond ``MAX_COORDINATE``) transform or trees, a
            ``to_next`` that is no rigid motion (its rotation's norm off 1 by
            more than ``ROTATION_TOL``), a trajectory whose row 0 is not the
            origin, negative tree ids, ``pose_ids`` not
            two integers, covariance not symmetric positive definite or
            ill-conditioned (:func:`mrslam.backend.factors.check_conditioning`);
            or any failure while the map is being added, named in the
            message. The manager is then exactly as before the call (also
            for a caller holding ``basis`` or ``counters``). A fusion or loop
            closure that gtsam cannot solve (e.g. "Indeterminate linear
            system") does not refuse the map: the submission is redone with
            that candidate rejected ("the solver could not apply it: ...").

        Notes
        -----
        Transactional: after validation, what the submission can change is
        saved first (the basis by ``CycleBasis.copy``, the manager's tables,
        and each iSAM2 by its copy constructor just before its first update),
        and restored if anything raises. O(nodes + edges + maps + trees) per
        submission for the save, plus a copy of each Bayes tree it updates.
        The stored map is a copy with read-only arrays: changing the caller's
        arrays afterwards changes nothing here.
        """
        if not is_integer(step) or step < -1:
            raise SubmitError(f"submit: step must be an integer >= -1 (the protocol step; -1 outside one), got {step!r}")
        m = self._validate(local_map)
        where = f"local map {m.key}"
        unsolvable: dict[tuple[MapKey, MapKey], str] = {}
        t0 = time.perf_counter()
        earlier: Counter = Counter()  # phase seconds of undone rounds: the report counts them too
        while True:  # ends: each round rejects one more candidate, never tried again
            st = _Step(unsolvable=dict(unsolvable))
            try:
                with self._transaction():
                    return self._submit(m, step, st, earlier, t0)
            except _Unsolvable as e:  # undone; redo the submission with that candidate rejected
                unsolvable[e.pair] = e.reason
                earlier.update(st.timings)
            except SubmitError:
                raise
            except Exception as e:
                raise SubmitError(f"{where} refused, the manager is unchanged: {_cause(e)}") from e

    def _submit(self, m: LocalMap, step: int, st: _Step, earlier: Mapping[str, float], t0: float) -> StepReport:
        """One round of :meth:`submit` (started at ``t0``), filling ``st``; ``earlier``: phase
        seconds of the rounds undone before it, which its report counts too."""
        timings = st.timings
        key = m.key
        cycles_before = self._cycle_set()

        with _timed(timings, "solve"):  # mostly the iSAM2 update of the new branch
            self._add_node(m, st.stats)

        tm = time.perf_counter()
        solve_basis_before = timings["solve"] + timings["basis"]
        try:  # a round undone by _Unsolvable raises in here: its matching counts too
            for other, shared, ratio in self._overlaps(m):
                st.candidates.append(self._consider(other, key, shared, ratio, st))
        finally:
            timings["match"] = time.perf_counter() - tm - (timings["solve"] + timings["basis"] - solve_basis_before)

        self._submissions += 1
        self.counters["maps"] += 1
        cycles_after = self._cycle_set()
        for phase, seconds in earlier.items():
            timings[phase] += seconds
        timings["total"] = time.perf_counter() - t0  # from the first round, the undoing included
        return StepReport(
            submission=self._submissions - 1,
            step=int(step),
            robot=int(m.robot),
            index=int(m.index),
            key=key,
            node=self._node_of[key],
            candidates=tuple(st.candidates),
            fusions=tuple(st.fusions),
            graph_fusions=tuple(st.graph_fusions),
            cycles_before=len(cycles_before),
            cycles_after=len(cycles_after),
            basis_weight=float(self._basis.weight()),
            cycles_added=tuple(cycles_after[c] for c in cycles_after.keys() - cycles_before.keys()),
            cycles_removed=tuple(cycles_before[c] for c in cycles_before.keys() - cycles_after.keys()),
            basis_stats=dict(st.stats),
            timings=dict(timings),
            loop_closures=tuple(st.loops),
            chords_added=st.chords,
        )

    def propose_fusion(
        self,
        a: MapKey | str,
        b: MapKey | str,
        measured: gtsam.Pose2 | np.ndarray,
        covariance: np.ndarray,
    ) -> FusionCandidate:
        """Test (and, if consistent, apply) an externally proposed match of maps ``a`` and ``b``.

        ``measured`` is ``aTb``. The same tests as for overlap candidates
        apply; this is how an outside matcher (or a test injecting wrong
        matches) feeds the manager. A rejected or pending proposal leaves the
        map unchanged (a pending cross-graph pair is remembered).
        Whether an accepted same-graph match fuses the maps or becomes a loop
        closure follows ``fuse_overlap``, as for overlap candidates. Each
        accepted proposal is a new measurement: its factor is added beside
        those already on the edge, so proposing one match twice counts its
        information twice (the manager cannot tell a repeat from a second,
        independent match of the same pair).

        Raises :class:`~mrslam.errors.UnknownKeyError` (a ``KeyError``) for a key that
        was not submitted or is no map key (a ``MapKey`` of bool or float fields),
        ``ValueError`` for a malformed proposal, naming ``measured`` or
        ``covariance`` (not real numbers, e.g. text or complex; non-finite;
        beyond ``MAX_COORDINATE``; covariance failing
        :func:`mrslam.backend.factors.check_conditioning`) and
        :class:`~mrslam.errors.GraphError` if applying it fails; the manager is
        then unchanged (transactional, as :meth:`submit`).
        """
        a, b = self._known(a), self._known(b)
        if a == b:
            raise ValueError(f"propose_fusion: a map cannot fuse with itself ({a})")
        where = f"propose_fusion {a}–{b}"
        # copies: the caller may reuse its buffers (a pending pair keeps them)
        z = as_xyt(measured) if isinstance(measured, gtsam.Pose2) else _real_array(measured)
        if z is None or z.shape != (3,) or not np.isfinite(z).all():
            raise ValueError(f"{where}: measured must be a gtsam.Pose2 or a finite (x, y, theta), got {_shown(measured)}")
        if math.hypot(z[0], z[1]) > MAX_COORDINATE:
            raise ValueError(f"{where}: measured translation exceeds {MAX_COORDINATE:.0e} m")
        cov = _real_array(covariance)
        if cov is None:
            raise ValueError(f"{where}: covariance must be a (3, 3) array of real numbers, got {_shown(covariance)}")
        cov = np.array(check_conditioning(cov, (3, 3), f"{where}: covariance"))
        try:
            with self._transaction():
                return self._decide(a, b, z, cov, 0, 0.0, _Step())
        except Exception as e:
            raise GraphError(f"propose_fusion {a}–{b} refused, the manager is unchanged: {_cause(e)}") from e

    # ------------------------------------------------------------- transactions
    @contextlib.contextmanager
    def _transaction(self):
        """Undo everything the block changed if it raises (any exception, re-raised as is).

        Tables whose values are replaced, never changed in place, are copied
        shallowly; the sets of ``_internal`` and ``_adjacent`` are copied; the
        basis by ``CycleBasis.copy``; an iSAM2 only when first updated
        (:meth:`_writable`), so a submission pays for the graphs it touches.
        """
        if self._undo_solvers is not None:  # nested: the outer transaction undoes everything
            yield
            return
        saved: dict[str, Any] = {name: dict(getattr(self, name)) for name in _SHALLOW_TABLES}
        saved["_internal"] = {n: set(f) for n, f in self._internal.items()}
        saved["_adjacent"] = {n: {x: set(f) for x, f in d.items()} for n, d in self._adjacent.items()}
        saved["_pending"] = list(self._pending)
        basis, basis_copy = self._basis, self._basis.copy()
        counters, counters_copy = self.counters, Counter(self.counters)
        for name in ("_tree_cache", "_submissions", "_fid_counter"):
            saved[name] = getattr(self, name)
        undo: dict[MapKey, IncrementalSolver] = {}
        self._undo_solvers = undo
        try:
            yield
        except BaseException:
            solvers = saved.pop("_solvers")
            for name, value in saved.items():
                setattr(self, name, value)
            # restored in place: a caller holding manager.basis or manager.counters sees the undo too
            vars(basis).clear()
            vars(basis).update(vars(basis_copy))
            self._basis = basis
            counters.clear()
            counters.update(counters_copy)
            self.counters = counters
            self._solvers = {root: undo.get(root, solver) for root, solver in solvers.items()}
            raise
        finally:
            self._undo_solvers = None

    def _writable(self, root: MapKey) -> IncrementalSolver:
        """The iSAM2 of graph ``root``, about to be updated: inside a transaction, copied first (the undo)."""
        solver = self._solvers[root]
        if self._undo_solvers is not None and root not in self._undo_solvers:
            self._undo_solvers[root] = solver.copy()
        return solver

    # ----------------------------------------------------------- graph building
    def _new_fid(self) -> int:
        self._fid_counter += 1
        return self._fid_counter - 1

    def _solver(self) -> IncrementalSolver:
        return IncrementalSolver(self.relinearize_threshold, int(self.relinearize_skip), factorization=self.factorization)

    def _add_node(self, m: LocalMap, stats: Counter) -> None:
        key = m.key
        robot = int(m.robot)
        if m.index == 0:
            self._basis.add_node(key, priority=robot)
            stats.update(self._basis.stats)
            solver = self._solver()
            fid = self._new_fid()
            prior = PoseFactor("prior", key, None, np.zeros(3), self.root_prior_covariance)
            solver.update({fid: prior}, {key: gtsam.Pose2()})
            self._factors[fid] = prior
            self._solvers[key] = solver
            self._graph_of[key] = key
            self._internal[key] = {fid}
        else:
            prev = MapKey(robot, int(m.index) - 1)
            pm = self._maps[prev]
            root = self._graph_of[prev]
            solver = self._writable(root)
            wTp = solver.estimate(prev)
            to_next = self._to_next[prev]  # the manager's own copy: maps[prev].to_next is the caller's to change
            wTk = wTp.compose(to_next)
            parent = self._node_of[prev]
            weight = max(MIN_EDGE_WEIGHT, math.hypot(to_next.x(), to_next.y()))  # finite: _validate
            self._basis.add_node(key, parent=parent, weight=weight)
            stats.update(self._basis.stats)
            fid = self._new_fid()
            branch = PoseFactor("branch", prev, key, as_xyt(to_next), np.asarray(pm.to_next_covariance, float))
            solver.update({fid: branch}, {key: wTk})
            self._factors[fid] = branch
            self._graph_of[key] = root
            self._internal[key] = set()
            self._adjacent.setdefault(parent, {})[key] = {fid}
            self._adjacent[key] = {parent: {fid}}
        self._adjacent.setdefault(key, {})
        self._node_of[key] = key
        self._members[key] = [key]
        self._maps[key] = m
        self._to_next[key] = gtsam.Pose2(cast(gtsam.Pose2, m.to_next))
        self._next_index[robot] = int(m.index) + 1
        rows = {int(t): i for i, t in enumerate(np.asarray(m.tree_ids).tolist())}
        self._tree_sets[key] = rows
        self._node_trees[key] = frozenset(rows)
        for t in rows:  # a new set, not .add: a transaction copies _trees shallowly
            self._trees[t] = self._trees.get(t, frozenset()) | {key}

    def _overlaps(self, m: LocalMap) -> list[tuple[MapKey, int, float]]:
        """Earlier maps sharing at least ``min_shared_trees`` trees and ``min_shared_ratio`` of the smaller map."""
        key = m.key
        prev = MapKey(m.robot, m.index - 1)
        counts: Counter = Counter()
        for t in self._tree_sets[key]:
            for other in self._trees.get(t, ()):
                if other != key and other != prev:  # consecutive maps are already related by their branch
                    counts[other] += 1
        out = []
        n = len(self._tree_sets[key])
        for other, shared in counts.items():
            ratio = shared / max(1, min(n, len(self._tree_sets[other])))
            if shared >= self.min_shared_trees and ratio >= self.min_shared_ratio:
                out.append((other, shared, ratio))
        out.sort(key=lambda x: (-x[1], x[0]))
        return out

    def _align(self, a: MapKey, b: MapKey) -> tuple[np.ndarray, np.ndarray]:
        ma, mb = self._maps[a], self._maps[b]
        ra, rb = self._tree_sets[a], self._tree_sets[b]
        shared = sorted(ra.keys() & rb.keys())
        ia = [ra[t] for t in shared]
        ib = [rb[t] for t in shared]
        res = align_trees(
            np.asarray(ma.trees)[ia], np.asarray(ma.tree_covariances)[ia],
            np.asarray(mb.trees)[ib], np.asarray(mb.tree_covariances)[ib],
        )
        # Local maps give only marginal tree covariances; the trees' errors are
        # correlated through the robot's drift within the segment, so the
        # independent-trees covariance is too optimistic. Scale it by
        # ``alignment_inflation`` (default: the number of trees, the bound for
        # fully correlated errors, where averaging k trees gains nothing).
        scale = float(len(shared)) if self.alignment_inflation == "trees" else float(self.alignment_inflation)
        cov = res.covariance * scale
        # a ValueError here rejects the candidate ("alignment failed"); as a factor it would
        # refuse the whole submission (PoseFactor checks its covariance)
        check_conditioning(cov, (3, 3), "the alignment's covariance")
        return res.pose, cov

    # ------------------------------------------------------------- decisions
    def _consider(self, a, b, shared, ratio, st: _Step) -> FusionCandidate:
        kind: _Kind = "same-graph" if self._graph_of[a] == self._graph_of[b] else "cross-graph"
        if (a, b) in st.unsolvable:
            return self._unsolvable(a, b, kind, shared, ratio, st)
        try:
            z, cov = self._align(a, b)
        except (ValueError, np.linalg.LinAlgError) as e:
            self.counters["fusions_rejected"] += 1
            return FusionCandidate(a, b, kind, shared, ratio, None, self.threshold, "rejected", f"alignment failed: {e}")
        # a graph fusion's group update is blamed on the pair that completed the group (which
        # of its pairs made the system indeterminate is not known); a waiting pair re-tested
        # after the fusion is blamed itself (_fuse_graphs)
        with _blamed_on(a, b):
            return self._decide(a, b, z, cov, shared, ratio, st)

    def _unsolvable(self, a, b, kind: _Kind, shared, ratio, st: _Step) -> FusionCandidate:
        """The candidate a–b rejected: gtsam failed on it in an earlier round of this submission."""
        self.counters["fusions_rejected"] += 1
        why = f"the solver could not apply it: {st.unsolvable[(a, b)]}"
        return FusionCandidate(a, b, kind, shared, ratio, None, self.threshold, "rejected", why)

    def _decide(self, a, b, z, cov, shared, ratio, st: _Step) -> FusionCandidate:
        """χ² test of a candidate; apply it as a fusion or a loop closure, or wait (cross-graph)."""
        same = self._graph_of[a] == self._graph_of[b]
        kind: _Kind = "same-graph" if same else "cross-graph"
        if self._node_of[a] == self._node_of[b]:
            self.counters["fusions_redundant"] += 1
            return FusionCandidate(a, b, kind, shared, ratio, None, None, "redundant", "already the same node")
        if same:
            chi2 = self._chi2_same_graph(a, b, z, cov)
            if chi2 is None or not chi2 <= self.threshold:
                self.counters["fusions_rejected"] += 1
                why = ("test failed (singular or indefinite covariance)" if chi2 is None
                       else "inconsistent with the current estimate")
                return FusionCandidate(a, b, kind, shared, ratio, chi2, self.threshold, "rejected", why)
            overlap = self.node_overlap(a, b)
            if overlap >= self.fuse_overlap:
                self._fuse_same_graph(a, b, z, cov, st)
                return FusionCandidate(
                    a, b, kind, shared, ratio, chi2, self.threshold, "accepted", "", "fusion", overlap
                )
            chord = self._loop_closure(a, b, z, cov, st)
            why = "partial overlap: a new basis chord" if chord else "partial overlap: on an existing basis edge"
            return FusionCandidate(
                a, b, kind, shared, ratio, chi2, self.threshold, "accepted", why, "loop closure", overlap
            )
        # cross-graph (section IV-A): wait for min_paired_nodes agreeing pairs
        pair = _Pair(a, b, z, cov, int(shared), float(ratio))
        group, worst = self._agreeing_pairs(pair)
        # the paper's "paired nodes": two pairs of maps between the same two nodes are one
        paired = len({frozenset((self._node_of[q.a], self._node_of[q.b])) for q in group})
        if paired < self.min_paired_nodes:
            self._pending.append(pair)
            self.counters["pairs_queued"] += 1
            count = f"{paired} of {self.min_paired_nodes} agreeing pairs"
            if paired < len(group):
                count += f" of nodes ({len(group)} pairs of maps)"
            return FusionCandidate(
                a, b, kind, shared, ratio, worst if len(group) > 1 else None, self.threshold, "pending", count,
            )
        overlap = self.node_overlap(a, b)
        _, actions = self._fuse_graphs(group, worst, st)
        reason, action = "graph fusion", actions[id(pair)]
        if action == "redundant":  # it completed the group, whose other pairs then fused its two maps
            reason, action = "graph fusion (the group's other pairs fused its two maps: no factor of its own)", "fusion"
        return FusionCandidate(a, b, kind, shared, ratio, worst, self.threshold, "accepted", reason, action, overlap)

    def _chi2_same_graph(self, a, b, z, cov) -> float | None:
        solver = self._solvers[self._graph_of[a]]
        est, est_cov = solver.relative(a, b)
        nu = gtsam.Pose2.Logmap(est.between(pose2(z)))
        try:
            return _mahalanobis(nu, est_cov + cov)
        except np.linalg.LinAlgError:
            return None

    def _pair_chi2(self, p: _Pair, q: _Pair) -> float | None:
        """χ² of two cross-graph pairs agreeing on the graph-to-graph transform.

        Both pairs oriented with ``a`` in graph X and ``b`` in graph Y; tests the
        estimated ``a1Ta2`` (graph X, joint marginal) against the one predicted
        by ``a1Tb1 · b1Tb2 · (a2Tb2)⁻¹`` (graph Y's estimate and the two alignments).
        """
        if self._graph_of[p.a] != self._graph_of[q.a]:
            p = p.flipped(self._inverse_cov(p))
        sx, sy = self._solvers[self._graph_of[p.a]], self._solvers[self._graph_of[p.b]]
        if (p.a, p.b) == (q.a, q.b):
            return None
        zero = np.zeros((3, 3))
        a_rel, a_cov = (gtsam.Pose2(), zero) if p.a == q.a else sx.relative(p.a, q.a)
        b_rel, b_cov = (gtsam.Pose2(), zero) if p.b == q.b else sy.relative(p.b, q.b)
        M1, M2 = pose2(p.measured), pose2(q.measured)
        pred = M1.compose(b_rel).compose(M2.inverse())
        A1 = M2.compose(b_rel.inverse()).AdjointMap()
        A2 = M2.AdjointMap()
        pred_cov = A1 @ p.covariance @ A1.T + A2 @ (b_cov + q.covariance) @ A2.T
        nu = gtsam.Pose2.Logmap(a_rel.between(pred))
        try:
            return _mahalanobis(nu, a_cov + pred_cov)
        except np.linalg.LinAlgError:
            return None

    @staticmethod
    def _inverse_cov(p: _Pair) -> np.ndarray:
        # (T·Exp(ε))⁻¹ = T⁻¹·Exp(−Ad(T) ε)
        A = pose2(p.measured).AdjointMap()
        return A @ p.covariance @ A.T

    def _agreeing_pairs(self, pair: _Pair) -> tuple[list[_Pair], float]:
        """The new pair plus pending pairs between the same two graphs that all agree pairwise (greedy)."""
        graphs = {self._graph_of[pair.a], self._graph_of[pair.b]}
        scored = []
        for q in self._pending:
            if {self._graph_of[q.a], self._graph_of[q.b]} != graphs:
                continue
            chi2 = self._pair_chi2(q, pair)
            if chi2 is not None and chi2 <= self.threshold:
                scored.append((chi2, q))
        scored.sort(key=lambda x: x[0])
        group, worst = [pair], 0.0
        for chi2, q in scored:
            tests = [self._pair_chi2(q, g) for g in group[1:]]
            if all(t is not None and t <= self.threshold for t in tests):
                group.append(q)
                worst = max([worst, chi2, *cast(list[float], tests)])  # none is None (just checked)
        return group, worst

    # ---------------------------------------------------------------- fusing
    def _add_pair_factor(self, kind: Literal["fusion", "loop"], a, b, z, cov, st: _Step) -> int:
        """A ``kind`` ("fusion" or "loop") BetweenFactorPose2 ``z`` between maps a and b, into
        their graph's iSAM2; returns its factor id."""
        with _timed(st.timings, "solve"):
            solver = self._writable(self._graph_of[a])
            fid = self._new_fid()
            f = PoseFactor(kind, a, b, np.asarray(z, float), np.asarray(cov, float))
            solver.update({fid: f})
        self._factors[fid] = f
        return fid

    def _fuse_same_graph(self, a, b, z, cov, st: _Step) -> MapKey:
        return self._contract(a, b, self._add_pair_factor("fusion", a, b, z, cov, st), st)

    def _loop_closure(self, a, b, z, cov, st: _Step) -> bool:
        """Add a loop-closure factor between maps of distinct nodes; True if it became a new basis chord."""
        return self._link(a, b, self._add_pair_factor("loop", a, b, z, cov, st), st)

    def _link(self, a, b, fid, st: _Step) -> bool:
        """Record loop factor ``fid`` on the basis edge between the nodes of maps a and b (a chord if new)."""
        na, nb = self._node_of[a], self._node_of[b]
        st.loops.append((a, b))
        self.counters["loop_closures"] += 1
        if nb in self._adjacent[na]:  # the basis already relates the two nodes: one more factor on that edge
            self._adjacent[na][nb].add(fid)
            self._adjacent[nb][na].add(fid)
            return False
        with _timed(st.timings, "basis"):
            self._basis.add_edge(na, nb, self._edge_weight([fid]))
        st.stats.update(self._basis.stats)
        self._adjacent[na][nb] = {fid}
        self._adjacent[nb][na] = {fid}
        st.chords += 1
        self.counters["chords"] += 1
        return True

    def _contract(self, a, b, fid, st: _Step) -> MapKey:
        """Fuse the basis nodes of maps a and b (their variables are already tied by factor ``fid``)."""
        na, nb = self._node_of[a], self._node_of[b]
        neighbours: dict[MapKey, set[int]] = {}
        between: set[int] = set()
        for n in (na, nb):
            for x, fids in self._adjacent[n].items():
                if x in (na, nb):
                    between |= fids
                else:
                    neighbours.setdefault(x, set()).update(fids)
        weights = {x: self._edge_weight(fids) for x, fids in neighbours.items()}
        with _timed(st.timings, "basis"):
            survivor = cast(MapKey, self._basis.fuse(na, nb, weights=weights))
        st.stats.update(self._basis.stats)
        gone = nb if survivor == na else na
        for x in neighbours:
            self._adjacent[x].pop(na, None)
            self._adjacent[x].pop(nb, None)
            self._adjacent[x][survivor] = neighbours[x]
        del self._adjacent[gone]
        self._adjacent[survivor] = neighbours
        self._internal[survivor] = self._internal.pop(na) | self._internal.pop(nb) | between | {fid}
        self._members[survivor] = self._members.pop(na) + self._members.pop(nb)
        self._node_trees[survivor] = self._node_trees.pop(na) | self._node_trees.pop(nb)
        for k in self._members[survivor]:
            self._node_of[k] = survivor
        st.fusions.append((na, nb, survivor))
        self.counters["fusions_accepted"] += 1
        return survivor

    def _edge_weight(self, fids: Iterable[int]) -> float:
        """Weight of a basis edge: shortest distance between the references its factors join."""
        best = math.inf
        for i in fids:
            f = self._factors[i]
            solver = self._solvers[self._graph_of[cast(MapKey, f.a)]]
            d = solver.estimate(f.a).between(solver.estimate(f.b))
            best = min(best, math.hypot(d.x(), d.y()))
        if not math.isfinite(best):
            raise ValueError(f"basis edge weight is not finite ({best}): the estimate has diverged")
        return max(MIN_EDGE_WEIGHT, best)

    def _fuse_graphs(
        self, group: list[_Pair], worst: float, st: _Step
    ) -> tuple[_Pair, dict[int, Literal["fusion", "loop closure", "redundant"]]]:
        """Section IV-A: merge two graphs through the agreeing pairs in ``group``.

        The pair whose nodes overlap most fuses its two nodes, which joins the
        graphs (``CycleBasis.fuse`` across graphs: the only way the basis joins
        two graphs). The other agreeing pairs, now within one graph, are
        fusions when their nodes' overlap (after the fusions before them)
        reaches ``fuse_overlap`` and loop closures below it; a pair whose two
        maps the fusions before it made one node is redundant (no factor, and
        a waiting pair is counted in ``fusions_redundant``, as a same-graph
        candidate is; ``group[0]``, the new pair that completed the group, is
        reported accepted by ``_decide``). Returns the joining pair and each
        pair's action, by ``id(pair)``.
        """
        with _timed(st.timings, "solve"):
            roots = {self._graph_of[group[0].a], self._graph_of[group[0].b]}
            kept = min(roots, key=lambda r: (r.robot, r.index))  # robot 1 has the highest priority
            (absorbed,) = roots - {kept}
            overlaps = [self.node_overlap(p.a, p.b) for p in group]
            order = sorted(range(len(group)), key=lambda i: (-overlaps[i], -group[i].ratio, i))
            # decide every pair's kind up front, following the node fusions the earlier pairs make
            trees: dict[MapKey, frozenset[int]] = {}
            node = dict(self._node_of)
            # (pair in the group, pair oriented kept -> absorbed, what it becomes)
            plan: list[tuple[_Pair, _Pair, Literal["fusion", "loop", "redundant"]]] = []
            for j, i in enumerate(order):
                p = group[i]
                q = p if self._graph_of[p.a] == kept else p.flipped(self._inverse_cov(p))
                na, nb = node[q.a], node[q.b]
                ta, tb = trees.get(na, self._node_trees[na]), trees.get(nb, self._node_trees[nb])
                if na == nb:  # the group's earlier pairs fused these maps already: as in _decide
                    plan.append((p, q, "redundant"))
                    continue
                fuse = j == 0 or len(ta & tb) / max(1, len(ta | tb)) >= self.fuse_overlap
                if fuse:
                    trees[na] = trees[nb] = ta | tb
                    for k, n in node.items():
                        if n == nb:
                            node[k] = na
                plan.append((p, q, "fusion" if fuse else "loop"))
            first = plan[0][1]
            sk, sa = self._writable(kept), self._solvers[absorbed]
            # kTa: the absorbed graph's frame in the kept graph's frame, from the joining pair
            kTa = sk.estimate(first.a).compose(pose2(first.measured)).compose(sa.estimate(first.b).inverse())
            moved = {fid: f for fid, f in sa.factors.items() if f.kind != "prior"}
            values = {k: kTa.compose(p) for k, p in sa.estimates().items()}
            for fid in [i for i, f in sa.factors.items() if f.kind == "prior"]:
                del self._factors[fid]
                for s in self._internal.values():
                    s.discard(fid)
            new = {}  # factor id -> (factor, its pair), for the pairs that are not redundant
            for p, q, kind in plan:
                if kind != "redundant":
                    new[self._new_fid()] = (PoseFactor(kind, q.a, q.b, q.measured, q.covariance), p, q)
            factors = {fid: f for fid, (f, _, _) in new.items()}
            sk.update({**moved, **factors}, values, iterate=True)
            self._factors.update(factors)
            for k, r in self._graph_of.items():
                if r == absorbed:
                    self._graph_of[k] = kept
            del self._solvers[absorbed]
            self._pending = [q for q in self._pending if q not in group]
        actions: dict[int, Literal["fusion", "loop closure", "redundant"]] = {}
        for p, _, kind in plan:
            if kind == "redundant":
                actions[id(p)] = "redundant"
                if p is not group[0]:  # a waiting pair; group[0], the one that completed the group, is accepted
                    self.counters["fusions_redundant"] += 1
        for fid, (f, p, q) in new.items():
            actions[id(p)] = "fusion" if f.kind == "fusion" else "loop closure"
            if f.kind == "fusion":
                self._contract(q.a, q.b, fid, st)
            else:
                self._link(q.a, q.b, fid, st)
        self.counters["graph_fusions"] += 1
        st.graph_fusions.append(
            GraphFusion(kept_root=kept, absorbed_root=absorbed, pairs=tuple((q.a, q.b) for _, q, _ in plan), chi2=float(worst))
        )
        # pairs left waiting between these two graphs are now same-graph candidates
        leftovers = [q for q in self._pending if self._graph_of[q.a] == self._graph_of[q.b]]
        self._pending = [q for q in self._pending if q not in leftovers]
        for q in leftovers:
            if (q.a, q.b) in st.unsolvable:
                cand = self._unsolvable(q.a, q.b, "same-graph", q.shared, q.ratio, st)
            else:
                with _blamed_on(q.a, q.b):
                    cand = self._decide(q.a, q.b, q.measured, q.covariance, q.shared, q.ratio, st)
            note = "waiting pair re-tested after graph fusion"
            st.candidates.append(dataclasses.replace(cand, reason=f"{note}: {cand.reason}" if cand.reason else note))
        return plan[0][0], actions

    # ---------------------------------------------------------------- basis
    def _cycle_set(self) -> dict[frozenset, tuple]:
        out = {}
        for c in self._basis.cycles():
            out[frozenset(frozenset(e) for e in c.edges)] = tuple(c.nodes)
        return out

    # --------------------------------------------------------------- regional
    def regional_map(
        self,
        center: MapKey | str,
        radius: float | None = None,
        hops: int | None = None,
        *,
        covariances: bool = True,
        cycle_basis: str = "minimum",
        cache: bool = True,
    ) -> RegionalMap:
        """Solve the map around ``center`` from the basis cycles local to it, with iSAM2.

        Parameters
        ----------
        center : MapKey or str
            A submitted map (its basis node is the centre).
        radius : float, optional
            Keep nodes whose reference is within this many metres of the centre's
            (a finite real >= 0). It is the second positional argument:
            ``regional_map(c, 2)`` is 2 m, so give ``hops=`` by name.
        hops : int, optional
            Keep nodes within this many graph hops (default ``config.regional.hops``
            when ``radius`` is not given either). A non-negative ``int`` (not a
            bool, not a float).
        covariances : bool
            Compute the marginal covariance of each pose.
        cycle_basis : {"minimum", "fundamental", "all"}
            Which cycle basis supplies the constraints: the incremental MCB
            (default), or the fundamental basis of the same spanning tree (for
            comparison); ``"all"`` takes every basis edge among the region's
            nodes whatever its cycles (the most a region of these nodes can
            know; a reference for benchmarks).
        cache : bool
            Use and keep the region's cached iSAM2 (below). ``False`` solves a
            fresh one and leaves the cache exactly as it was (what a viewer
            does, so that it never changes what later calls return).

        Returns
        -------
        RegionalMap
            Poses in the frame of the centre's graph, anchored at the centre's
            current global estimate.

        Raises
        ------
        UnknownKeyError
            ``center`` was not submitted, or is not a map key at all.
        ValueError
            ``center`` is a malformed key string (``"r1-5"``), or ``hops``,
            ``radius``, ``cycle_basis``, ``covariances`` or ``cache`` is not valid
            (named in the message with the value); nothing is cached then.

        Notes
        -----
        The problem is the factors of the region's basis edges (cycle edges
        and branches, see :func:`mrslam.backend.select_region`) plus the fusion
        factors inside its nodes, and a prior on the centre. The iSAM2 of a
        region is cached by (centre, radius, hops, basis): asked again after
        new maps arrived, only new factors are added and vanished ones removed.
        The cache keeps the :data:`REGION_CACHE_SIZE` (32) most recently used
        regions; a region whose solve raises is dropped from it. The region is
        found from the centre outwards (its nodes, the basis cycles among them:
        :meth:`CycleBasis.cycles_within`), so a call costs O(region), not O(map)
        (but for the table of every map's trees, rebuilt once after new maps arrive);
        ``RegionalMap.seconds`` is the solve, ``total_seconds`` the whole call.
        """
        t0 = time.perf_counter()
        ckey = self._known(center)
        if not isinstance(covariances, (bool, np.bool_)):
            raise ValueError(f"regional_map: covariances must be True or False, got {covariances!r}")
        if cycle_basis not in CYCLE_BASES:
            raise ValueError(f"regional_map: cycle_basis must be 'minimum', 'fundamental' or 'all', got {cycle_basis!r}")
        if not isinstance(cache, (bool, np.bool_)):
            raise ValueError(f"regional_map: cache must be True or False, got {cache!r}")
        try:
            check_region_arguments(hops, radius)
        except ValueError as e:
            raise ValueError(f"regional_map: {e}") from None
        if hops is None and radius is None:
            hops = int(self.regional_hops)
        hops = None if hops is None else int(hops)
        radius = None if radius is None else float(radius)
        node = self._node_of[ckey]
        root = self._graph_of[ckey]
        gsolver = self._solvers[root]

        def distance(u, v):
            d = gsolver.estimate(u).between(gsolver.estimate(v))
            return math.hypot(d.x(), d.y())

        # everything below is local to the region: the basis graph is not built whole
        graph = self._region_graph(node, hops, radius, distance)
        nodes = region_nodes(graph, node, hops=hops, radius=radius, distance=distance)
        if cycle_basis == "fundamental":
            cycles = fundamental_cycles_within(graph, nodes, self._basis.parent)
        else:
            cycles = [tuple(c.nodes) for c in self._basis.cycles_within(nodes)]
        # "all": every edge among the region's nodes too
        extra = graph.subgraph(nodes).edges() if cycle_basis == "all" else ()
        region = select_region(graph, cycles, node, nodes, extra)
        fids: set[int] = set()
        for u, v in cast("tuple[tuple[MapKey, MapKey], ...]", region.edges):  # basis nodes are map keys
            fids |= self._adjacent[u][v]
        chosen = cast("tuple[MapKey, ...]", region.nodes)
        for n in chosen:
            fids |= {i for i in self._internal[n] if self._factors[i].kind != "prior"}
        variables = {k for n in chosen for k in self._members[n]}

        cache_key = (ckey, radius, hops, cycle_basis)
        entry = self._regions.pop(cache_key, None) if cache else None  # re-inserted last once solved
        if entry is not None and (set(entry.solver.keys()) - variables or entry.anchor != node):
            entry = None  # a variable would lose all its factors, or the centre moved: start afresh
        prior_id = -1
        t_solve = time.perf_counter()
        incremental = entry is not None
        if entry is None:
            solver = self._solver()
            values = {k: gsolver.estimate(k) for k in variables}
            prior = PoseFactor("prior", node, None, as_xyt(gsolver.estimate(node)), self.root_prior_covariance)
            solver.update({prior_id: prior, **{i: self._factors[i] for i in fids}}, values, iterate=True)
            entry = _RegionCache(solver=solver, factor_ids=set(fids), anchor=node)
        else:
            solver = entry.solver
            add = fids - entry.factor_ids
            remove = entry.factor_ids - fids
            if add or remove:
                corr = solver.estimate(node).compose(gsolver.estimate(node).inverse())
                values = {k: corr.compose(gsolver.estimate(k)) for k in variables if k not in solver}
                solver.update({i: self._factors[i] for i in add}, values, remove, iterate=True)
                entry.factor_ids = set(fids)
        t_solve = time.perf_counter() - t_solve
        try:  # (under "auto" a Cholesky failure rebuilds the region's solver with QR)
            covs = {k: solver.marginal_covariance(k) for k in solver.keys()} if covariances else {}
        except RuntimeError as e:  # the entry is not cached again: a region whose solve raises is dropped
            raise RuntimeError(f"regional_map({ckey}): the region's covariances failed: {e}") from e
        if cache:  # once everything asked for is computed
            self._regions[cache_key] = entry
            while len(self._regions) > REGION_CACHE_SIZE:
                self._regions.popitem(last=False)
        # re-anchor at the centre's current global estimate (read after the covariances: a
        # rebuild with QR moves the estimate by one step)
        est = solver.estimates()
        out_corr = gsolver.estimate(node).compose(solver.estimate(node).inverse())
        poses = {k: out_corr.compose(p) for k, p in est.items()}
        landmarks, _ = self._landmarks(est, poses, lambda k: root)
        return RegionalMap(
            center=node,
            nodes=region.nodes,
            poses=poses,
            landmarks=landmarks,
            cycles=region.cycles,
            covariances=covs,
            seconds=t_solve,
            total_seconds=time.perf_counter() - t0,
            incremental=incremental,
            asked=ckey,
        )

    # --------------------------------------------------------------- helpers
    def _region_graph(self, center: MapKey, hops: int | None, radius: float | None, distance) -> nx.Graph:
        """The basis nodes a region around ``center`` can hold, with the basis edges among
        them (attributes ``weight``, ``kind``), found by a breadth-first search from it.

        With ``hops``: the nodes within that many hops (``region_nodes`` then applies a
        radius); a shortest path of at most ``hops`` hops has all its nodes within them,
        so hop counts are those of the whole graph. With a radius only: the nodes joined
        to the centre through nodes within the radius; another node within it can never
        be joined to the centre by the region's edges (all among its nodes), so
        ``select_region`` would drop it. O(region), whatever the size of the map.
        """
        basis = self._basis
        seen: set[Hashable] = {center}
        frontier: list[Hashable] = [center]
        depth = 0
        while frontier and (hops is None or depth < hops):
            depth += 1
            reached: list[Hashable] = []
            for x in frontier:
                for y in basis.neighbors(x):
                    if y not in seen and (hops is not None or distance(center, y) <= radius):
                        seen.add(y)
                        reached.append(y)
            frontier = reached
        graph = nx.Graph()
        graph.add_nodes_from(seen)
        for x in seen:
            for y in basis.neighbors(x):
                if y in seen and not graph.has_edge(x, y):
                    graph.add_edge(x, y, weight=basis.edge_weight(x, y), kind=basis.edge_kind(x, y))
        return graph

    def _tree_table(self) -> tuple[dict[MapKey, tuple[int, int]], np.ndarray, np.ndarray, np.ndarray]:
        """Every map's trees in one table: (rows of each map, positions, covariances, tree ids); cached."""
        if self._tree_cache is None or self._tree_cache[0] != len(self._maps):
            rows, start = {}, 0
            for k, m in self._maps.items():
                n = len(m.tree_ids)
                rows[k] = (start, start + n)
                start += n
            maps = list(self._maps.values())
            pts = np.concatenate([np.asarray(m.trees, float).reshape(-1, 2) for m in maps]) if maps else np.zeros((0, 2))
            covs = (
                np.concatenate([np.asarray(m.tree_covariances, float).reshape(-1, 2, 2) for m in maps])
                if maps else np.zeros((0, 2, 2))
            )
            ids = np.concatenate([np.asarray(m.tree_ids, np.int64) for m in maps]) if maps else np.zeros(0, np.int64)
            self._tree_cache = (len(self._maps), rows, pts, covs, ids)
        return self._tree_cache[1:]

    def _landmarks(self, keys: Iterable[MapKey], poses, graph_of) -> tuple[dict, dict]:
        """Information-weighted mean of each tree over the maps that saw it, per graph (highest priority wins).

        ``graph_of(key)`` names the graph (its root) a map's trees are pooled in.
        Vectorised over all sightings: O(total trees of ``keys``).
        """
        keys = [k for k in keys if k in poses]
        if not keys:
            return {}, {}
        rows, pts, covs, ids = self._tree_table()
        spans = [rows[k] for k in keys]
        counts = np.array([b - a for a, b in spans])
        if counts.sum() == 0:
            return {}, {}
        sel = np.concatenate([np.arange(a, b) for a, b in spans])
        xyt = np.array([(poses[k].x(), poses[k].y(), poses[k].theta()) for k in keys])
        roots = [graph_of(k) for k in keys]
        ranked = sorted(set(roots), key=lambda r: (r.robot, r.index))
        rank = {r: i for i, r in enumerate(ranked)}
        g = np.repeat(np.array([rank[r] for r in roots]), counts)
        c, s_ = np.repeat(np.cos(xyt[:, 2]), counts), np.repeat(np.sin(xyt[:, 2]), counts)
        p, cv, tid = pts[sel], covs[sel], ids[sel]
        world = np.stack(
            [c * p[:, 0] - s_ * p[:, 1] + np.repeat(xyt[:, 0], counts), s_ * p[:, 0] + c * p[:, 1] + np.repeat(xyt[:, 1], counts)],
            axis=1,
        )
        R = np.stack([np.stack([c, -s_], 1), np.stack([s_, c], 1)], 1)  # (n, 2, 2)
        W = np.einsum("nij,njk,nlk->nil", R, cv, R)  # R Σ Rᵀ
        det = W[:, 0, 0] * W[:, 1, 1] - W[:, 0, 1] * W[:, 1, 0]
        info = np.stack([np.stack([W[:, 1, 1], -W[:, 0, 1]], 1), np.stack([-W[:, 1, 0], W[:, 0, 0]], 1)], 1) / det[:, None, None]
        vec = np.einsum("nij,nj->ni", info, world)
        # one group per (graph rank, tree id), sorted that way; any int64 ids (no packed key to overflow)
        pairs, inv = np.unique(np.stack([g, tid.astype(np.int64)], axis=1), axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        n = len(pairs)
        I = np.stack([np.bincount(inv, info[:, i, j], n) for i in range(2) for j in range(2)], 1).reshape(n, 2, 2)
        v = np.stack([np.bincount(inv, vec[:, i], n) for i in range(2)], 1)
        det = I[:, 0, 0] * I[:, 1, 1] - I[:, 0, 1] * I[:, 1, 0]
        mean = np.stack([I[:, 1, 1] * v[:, 0] - I[:, 0, 1] * v[:, 1], I[:, 0, 0] * v[:, 1] - I[:, 1, 0] * v[:, 0]], 1)
        mean /= det[:, None]
        group_rank, group_tid = pairs[:, 0], pairs[:, 1]
        # groups are sorted by (graph rank, tree id): the first group of a tree is its highest-priority graph
        _, first = np.unique(group_tid, return_index=True)
        first.sort()
        landmarks = {int(group_tid[i]): mean[i] for i in first}
        landmark_graph = {int(group_tid[i]): ranked[int(group_rank[i])] for i in first}
        return landmarks, landmark_graph
