"""Value types the manager returns: step reports, the global map, regional maps.

These frozen dataclasses are the contract between :mod:`mrslam.manager` (which
fills them), the viewer (:mod:`mrslam.viz`, fed one :class:`StepReport` per
submitted map) and the CLI (which prints and serialises them with
:func:`to_jsonable`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, is_dataclass
from typing import TYPE_CHECKING, Any, Hashable, Iterable, Literal, Mapping

import numpy as np

from .checks import NeedsPickleProtocol2

if TYPE_CHECKING:  # for annotations only: reports must not import the manager (and gtsam)
    from .manager import MapManager

__all__ = [
    "FusionCandidate",
    "GraphFusion",
    "StepReport",
    "GlobalMap",
    "RegionalMap",
    "ReplayResult",
    "to_jsonable",
]


class _ReadOnlyMapping(dict):
    """A dict that cannot change, hashable when its values are (a frozen report's dicts).

    A ``dict`` subclass, so it is equal to a plain dict with the same items,
    ``json.dumps`` and ``dict(...)`` take it, and it pickles; every method
    that would change it raises ``TypeError`` (``dict``'s own methods called
    on it through the class still can: Python has no sealed dict). Array
    values are read-only copies (the caller's arrays stay as they were), in
    a copy made by pickle or ``deepcopy`` too.
    """

    __slots__ = ()

    def __new__(cls, items: Mapping | Iterable[tuple[Any, Any]] = ()) -> "_ReadOnlyMapping":
        self = super().__new__(cls)
        dict.__init__(self, items)
        for k, v in dict.items(self):
            if isinstance(v, np.ndarray):  # a copy: freezing the caller's own array would change its state
                v = v.copy()
                v.setflags(write=False)
                dict.__setitem__(self, k, v)
        return self

    def __init__(self, *args, **kwargs) -> None:  # filled by __new__: calling it again changes nothing
        pass

    def _refuse(self, *args, **kwargs):
        raise TypeError(f"{type(self).__name__} is read-only (a frozen report's mapping): copy it with dict(...)")

    __setitem__ = __delitem__ = __ior__ = _refuse
    clear = pop = popitem = setdefault = update = _refuse

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(frozenset(self.items()))

    def __missing__(self, key: Any) -> Any:
        """A KeyError; for a key string like ``"r1:5"`` where the keys are map keys, it says how to look up."""
        from .keys import MapKey

        if isinstance(key, str) and any(isinstance(k, MapKey) for k in self):
            try:
                found = MapKey.parse(key) in self
            except ValueError:
                found = False
            if found:
                raise KeyError(f"{key!r}: the keys are MapKey, not text; look up MapKey.parse({key!r})")
        raise KeyError(key)

    def __reduce__(self):
        return (type(self), (dict(self),))

    def __copy__(self) -> "_ReadOnlyMapping":
        return self

    def __deepcopy__(self, memo) -> "_ReadOnlyMapping":
        import copy

        return type(self)(copy.deepcopy(dict(self), memo))

    def __repr__(self) -> str:
        return dict.__repr__(self)


def _frozen_arrays(items: Mapping) -> "_ReadOnlyMapping":
    """A read-only mapping of float copies of ``items``' arrays (the caller's stay its own;
    the mapping copies them and makes the copies read-only)."""
    if isinstance(items, _ReadOnlyMapping):
        return items  # frozen already (its arrays are read-only copies): the viewer's cheap path
    return _ReadOnlyMapping({k: np.asarray(v, dtype=float) for k, v in items.items()})


@dataclass(frozen=True)
class FusionCandidate:
    """Two local maps that share enough trees to be tested for fusion.

    ``kind`` is ``"same-graph"`` or ``"cross-graph"``. ``chi2`` is the test
    statistic of the alignment against the current estimate (``None`` when no
    test could be made, e.g. a cross-graph pair still waiting for partners),
    ``threshold`` the χ² bound at the configured confidence. ``decision`` is one
    of ``"accepted"``, ``"rejected"``, ``"pending"`` (cross-graph pair waiting for
    ``min_paired_nodes``) or ``"redundant"`` (already the same node). ``action``
    says what an accepted candidate became: ``"fusion"`` (the two maps' nodes
    fused: their overlap at or above ``fusion.fuse_overlap``, or the pair that
    joined two graphs), ``"loop closure"`` (a partial overlap: a
    BetweenFactorPose2 between two nodes that stay distinct, a basis chord
    unless the nodes were already adjacent); empty otherwise. ``node_overlap``
    is that overlap (shared / all trees of the two nodes, see
    ``MapManager.node_overlap``) when it was read.

    Examples
    --------
    >>> from mrslam.runner import demo_run
    >>> manager, steps = demo_run()  # a tiny two-robot park: r1:0..2, then r2:0..2
    >>> c = steps[4].candidates[0]  # r2:1 against r1:1: one place, seen by both robots
    >>> str(c.a), str(c.b), c.kind, c.decision, c.action, c.chi2 < c.threshold
    ('r1:1', 'r2:1', 'same-graph', 'accepted', 'fusion', True)
    >>> first = steps[3].candidates[0]  # r2:0 against r1:0, before the graphs were joined
    >>> first.kind, first.decision, first.reason
    ('cross-graph', 'pending', '1 of 2 agreeing pairs')
    """

    a: Hashable
    b: Hashable
    kind: Literal["same-graph", "cross-graph"]
    shared_trees: int
    shared_ratio: float
    chi2: float | None
    threshold: float | None
    decision: Literal["accepted", "rejected", "pending", "redundant"]
    reason: str = ""
    action: Literal["fusion", "loop closure", ""] = ""
    node_overlap: float | None = None


@dataclass(frozen=True)
class GraphFusion:
    """Two robots' graphs merged: ``kept_root`` survives, ``absorbed_root`` is re-expressed.

    ``pairs`` are the group of agreeing cross-graph pairs, in the order they were
    applied (the first joined the graphs); a pair whose two maps the ones before it
    had already made one node added no factor (``fusions_redundant``). ``chi2`` is the
    group's worst pairwise test.

    Examples
    --------
    >>> from mrslam.runner import demo_run
    >>> manager, steps = demo_run()  # a tiny two-robot park: r1:0..2, then r2:0..2
    >>> (g,) = steps[3].graph_fusions  # r2:0, robot 2's first map, joins the two graphs
    >>> str(g.kept_root), str(g.absorbed_root), [(str(a), str(b)) for a, b in g.pairs]
    ('r1:0', 'r2:0', [('r1:0', 'r2:0'), ('r1:1', 'r2:0')])
    >>> manager.graphs()
    (MapKey(robot=1, index=0),)
    """

    kept_root: Hashable
    absorbed_root: Hashable
    pairs: tuple[tuple[Hashable, Hashable], ...]
    chi2: float


@dataclass(frozen=True)
class StepReport:
    """What one ``MapManager.submit`` did.

    Attributes
    ----------
    submission : int
        0-based count of submissions so far (this one included minus one).
    step : int
        The protocol step (0-based) the map belongs to, or -1 outside a protocol.
    robot, index : int
        Which map was submitted.
    key : Hashable
        Its key (``MapKey``).
    node : Hashable
        The basis node the map ended up in (``key`` unless it was fused into another).
    candidates : tuple[FusionCandidate, ...]
        Every fusion candidate examined, in order, with the decision taken when it
        was examined: a cross-graph pair that had to wait is ``"pending"`` even when
        a later candidate of the same step then fused the two graphs with it
        (``graph_fusions`` lists every pair of a graph fusion's group; a pair
        whose two maps the group's earlier pairs had made one node adds no factor).
        The candidate that completed a graph fusion is ``"accepted"`` with action
        ``"fusion"``, even when it is such a pair itself (its reason says so).
    fusions : tuple[tuple[Hashable, Hashable, Hashable], ...]
        Node fusions applied ``(u, v, survivor)``, in order.
    graph_fusions : tuple[GraphFusion, ...]
        Graph (robot) fusions made in this step.
    cycles_before, cycles_after : int
        Number of basis cycles before and after.
    basis_weight : float
        Total basis weight after the step.
    cycles_added, cycles_removed : tuple[tuple[Hashable, ...], ...]
        Node sequences of basis cycles that entered / left the basis.
    basis_stats : Mapping[str, int]
        ``CycleBasis.stats`` summed over the step's basis operations.
    timings : Mapping[str, float]
        Seconds spent per phase: ``"match"``, ``"basis"``, ``"solve"``, ``"total"``.
        A submission redone without a candidate gtsam could not apply counts
        its undone rounds too (``"total"`` from the start of the first).
    loop_closures : tuple[tuple[Hashable, Hashable], ...]
        Loop-closure factors added ``(map a, map b)``, in order (partial overlaps
        accepted as constraints between distinct nodes).
    chords_added : int
        How many of them became a new basis chord (the others joined an existing
        basis edge between the same two nodes).

    Notes
    -----
    A report is immutable: ``basis_stats`` and ``timings`` are read-only
    copies of the mappings it was given (equal to the same ``dict``), so a
    report is hashable and equal reports hash alike.

    Examples
    --------
    >>> from mrslam.runner import demo_run
    >>> manager, steps = demo_run()  # a tiny two-robot park: r1:0..2, then r2:0..2
    >>> last = steps[-1]  # r2:2 closes loops with four earlier maps
    >>> str(last.key), last.accepted, len(last.loop_closures), last.chords_added
    ('r2:2', 4, 4, 2)
    >>> last.cycles_before, last.cycles_after, sorted(last.timings)
    (1, 3, ['basis', 'match', 'solve', 'total'])
    """

    submission: int
    step: int
    robot: int
    index: int
    key: Hashable
    node: Hashable
    candidates: tuple[FusionCandidate, ...]
    fusions: tuple[tuple[Hashable, Hashable, Hashable], ...]
    graph_fusions: tuple[GraphFusion, ...]
    cycles_before: int
    cycles_after: int
    basis_weight: float
    cycles_added: tuple[tuple[Hashable, ...], ...] = ()
    cycles_removed: tuple[tuple[Hashable, ...], ...] = ()
    basis_stats: Mapping[str, int] = field(default_factory=dict)
    timings: Mapping[str, float] = field(default_factory=dict)
    loop_closures: tuple[tuple[Hashable, Hashable], ...] = ()
    chords_added: int = 0

    def __post_init__(self) -> None:
        # frozen all the way down: a dict field would make the report unhashable and editable
        for name in ("basis_stats", "timings"):
            object.__setattr__(self, name, _ReadOnlyMapping(getattr(self, name)))

    @property
    def accepted(self) -> int:
        """How many candidates were accepted when examined (fusions, loop closures, graph fusions).

        A cross-graph pair that waited (``"pending"``) and that a graph fusion
        then used is not counted here: what was applied is ``fusions`` and
        ``loop_closures``, whose lengths the replay summary's ``fusions_accepted``
        and ``loop_closures`` add up (on Victoria Park 56 and 198, while these
        counts add up to 248).
        """
        return sum(c.decision == "accepted" for c in self.candidates)

    @property
    def rejected(self) -> int:
        """How many candidates failed their test (or their alignment)."""
        return sum(c.decision == "rejected" for c in self.candidates)


@dataclass(frozen=True, eq=False)
class GlobalMap(NeedsPickleProtocol2):
    """The current global map.

    Attributes
    ----------
    poses : Mapping[Hashable, gtsam.Pose2]
        Every local-map reference (every submitted map key, fused or not), in
        the frame of its graph's root.
    landmarks : Mapping[int, numpy.ndarray]
        Tree id -> position (2,) in the frame of the graph it was seen in
        (per graph: see ``graph_of``).
    graph_of : Mapping[Hashable, Hashable]
        Map key -> root key of the graph it belongs to.
    landmark_graph : Mapping[int, Hashable]
        Tree id -> root key of its graph.

    Examples
    --------
    >>> from mrslam.runner import demo_run
    >>> manager, steps = demo_run()  # a tiny two-robot park: r1:0..2, then r2:0..2
    >>> world = manager.global_map()
    >>> len(world.poses), len(world.landmarks), set(world.graph_of.values())  # one graph left
    (6, 48, {MapKey(robot=1, index=0)})
    >>> root = world.poses[steps[0].key]  # r1:0, the root: the origin of its graph's frame
    >>> [round(abs(v), 6) for v in (root.x(), root.y(), root.theta())]
    [0.0, 0.0, 0.0]
    """

    poses: Mapping[Any, Any]
    landmarks: Mapping[int, np.ndarray]
    graph_of: Mapping[Any, Any]
    landmark_graph: Mapping[int, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # a value type: writing into a map read earlier must not change it (or the manager)
        object.__setattr__(self, "poses", _ReadOnlyMapping(self.poses))
        object.__setattr__(self, "landmarks", _frozen_arrays(self.landmarks))
        object.__setattr__(self, "graph_of", _ReadOnlyMapping(self.graph_of))
        object.__setattr__(self, "landmark_graph", _ReadOnlyMapping(self.landmark_graph))


@dataclass(frozen=True, eq=False)
class RegionalMap(NeedsPickleProtocol2):
    """A regional map: part of the world solved from the basis cycles local to it.

    Attributes
    ----------
    center : Hashable
        The centre node: the basis node of the map asked for.
    nodes : tuple[Hashable, ...]
        Basis nodes in the region, in map-key order (r1:2 before r1:13).
    poses : Mapping[Hashable, gtsam.Pose2]
        Map references solved in the region, in the frame of the centre's graph.
    landmarks : Mapping[int, numpy.ndarray]
        Trees of the region's maps, same frame.
    cycles : tuple[tuple[Hashable, ...], ...]
        Node sequences of the basis cycles used.
    covariances : Mapping[Hashable, numpy.ndarray]
        Marginal 3x3 covariance of each pose in the regional solve, gtsam's: x, y
        along the pose's own heading (:func:`mrslam.backend.se2.world_covariance`
        gives them along the map's axes). The region holds its centre at the
        centre's global estimate with the root prior (``[solver]
        root_prior_sigmas``), so these are uncertainties *relative to the
        centre*: the centre's own is that prior, and they grow away from it. A
        map's uncertainty in its graph's frame is :meth:`MapManager.covariance
        <mrslam.manager.MapManager.covariance>`.
    seconds : float
        Wall time of the solve (the iSAM2 update(s) of the region).
    total_seconds : float
        Wall time of the whole call (region selection, solve, covariances, landmarks).
    incremental : bool
        True when a cached regional solve was updated rather than built afresh.
    asked : Hashable or None
        The map asked for (``regional_map``'s ``center``, as a key). It differs
        from ``center`` when that map was fused into another node; None when the
        map was made by hand.

    Examples
    --------
    >>> from mrslam.runner import demo_run
    >>> manager, steps = demo_run()  # a tiny two-robot park: r1:0..2, then r2:0..2
    >>> region = manager.regional_map("r2:2", hops=1)
    >>> str(region.center), len(region.nodes), len(region.cycles), sorted(map(str, region.poses))
    ('r2:2', 4, 3, ['r1:0', 'r1:1', 'r1:2', 'r2:0', 'r2:1', 'r2:2'])
    >>> region.covariances[region.center].shape
    (3, 3)
    >>> str(region.asked)  # the key asked for: here a node of its own
    'r2:2'
    """

    center: Hashable
    nodes: tuple[Hashable, ...]
    poses: Mapping[Any, Any]
    landmarks: Mapping[int, np.ndarray]
    cycles: tuple[tuple[Hashable, ...], ...]
    covariances: Mapping[Any, np.ndarray]
    seconds: float
    total_seconds: float = 0.0
    incremental: bool = False
    asked: Hashable | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "nodes", tuple(self.nodes))
        object.__setattr__(self, "cycles", tuple(tuple(c) for c in self.cycles))
        object.__setattr__(self, "poses", _ReadOnlyMapping(self.poses))
        object.__setattr__(self, "landmarks", _frozen_arrays(self.landmarks))
        object.__setattr__(self, "covariances", _frozen_arrays(self.covariances))


@dataclass(frozen=True, eq=False)
class ReplayResult:
    """Result of :func:`mrslam.replay`: ``summary`` dict, every ``StepReport``, the ``manager``.

    :func:`to_jsonable` gives ``summary`` and ``steps``; the manager, a live
    object, is left out (its state is what ``summary`` and ``steps`` report).

    Examples
    --------
    >>> import mrslam
    >>> result = mrslam.replay(mrslam.default_config("synthetic"), max_steps=2)
    >>> len(result.steps) == result.summary["maps"] == result.manager.submissions
    True
    >>> last = result.steps[-1]
    >>> last.cycles_after == len(result.manager.basis.cycles())
    True
    >>> sorted(last.timings)
    ['basis', 'match', 'solve', 'total']
    """

    summary: Mapping[str, Any]
    steps: tuple[StepReport, ...]
    manager: MapManager = field(metadata={"json": False})

    def __post_init__(self) -> None:
        object.__setattr__(self, "summary", _ReadOnlyMapping(self.summary))
        object.__setattr__(self, "steps", tuple(self.steps))


def to_jsonable(obj: Any) -> Any:
    """Convert reports (dataclasses, numpy arrays, gtsam poses, keys) to JSON-ready data.

    A dataclass becomes a dict of its fields, except fields marked
    ``metadata={"json": False}`` (``ReplayResult.manager``). Mapping keys
    become strings (a :class:`~mrslam.keys.MapKey` ``"r1:0"``); two keys
    with the same string are a ValueError, not one silently dropped.
    Non-finite floats become the strings ``"nan"``, ``"inf"``, ``"-inf"``
    (JSON has no such numbers). numpy scalars become Python numbers (a
    ``longdouble`` the nearest float, a complex its string), arrays lists.

    Examples
    --------
    >>> to_jsonable({"a": (1, 2.5), "b": float("inf")})
    {'a': [1, 2.5], 'b': 'inf'}
    >>> to_jsonable([np.longdouble(1.5), np.int8(3), np.array([np.longdouble(2)])])
    [1.5, 3, [2.0]]
    >>> to_jsonable({1: "x", "1": "y"})
    Traceback (most recent call last):
    ...
    ValueError: to_jsonable: keys 1 and '1' both become the JSON key '1'
    """
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else str(obj)
    if isinstance(obj, np.generic):
        # not obj.item() alone: a longdouble's (and a clongdouble's) item() is a longdouble
        # again, and to_jsonable would recurse without end
        if isinstance(obj, np.bool_):
            return bool(obj)
        if isinstance(obj, np.integer) and not isinstance(obj, np.timedelta64):  # (numpy makes it an integer)
            return int(obj)
        if isinstance(obj, np.floating):
            return to_jsonable(float(obj))  # beyond float's range: inf (then "inf")
        if isinstance(obj, np.complexfloating):
            return str(complex(obj))  # JSON has no complex numbers (as a Python complex gives)
        item = obj.item()
        return str(obj) if isinstance(item, np.generic) else to_jsonable(item)
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if is_dataclass(obj) and not isinstance(obj, type):
        if type(obj).__name__ == "MapKey":
            return str(obj)
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in fields(obj) if f.metadata.get("json", True)}
    if isinstance(obj, Mapping):
        out: dict[str, Any] = {}
        first: dict[str, Any] = {}
        for k, v in obj.items():
            sk = str(k)
            if sk in first:
                raise ValueError(f"to_jsonable: keys {first[sk]!r} and {k!r} both become the JSON key {sk!r}")
            first[sk] = k
            out[sk] = to_jsonable(v)
        return out
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [to_jsonable(v) for v in obj]
    if hasattr(obj, "x") and hasattr(obj, "theta"):  # gtsam.Pose2
        return [to_jsonable(float(v)) for v in (obj.x(), obj.y(), obj.theta())]
    return str(obj)
