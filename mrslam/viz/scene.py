"""What the viewer shows, as plain arrays: the data half of the rerun bridge.

:func:`build_scene` reads the manager once per step (global map, cycle basis)
and returns a :class:`Scene` of numpy arrays and strings; :mod:`mrslam.viz.log`
turns a scene into rerun archetypes. Nothing here imports rerun, so the data
half is tested without a viewer and the logging half never touches the manager.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Collection, Hashable, Iterable, Mapping, Sequence

import numpy as np

from ..keys import MapKey
from . import layout as L

if TYPE_CHECKING:  # for annotations only
    import networkx as nx

    from ..mcb import CycleBasis
    from ..reports import GlobalMap, RegionalMap

__all__ = [
    "Scene",
    "RegionScene",
    "robot_of",
    "xy",
    "positions",
    "trajectories",
    "split_edges",
    "orient_branches",
    "closed_strip",
    "cycle_key",
    "side_by_side",
    "build_scene",
    "build_region_scene",
    "truth_overlay",
    "demo_scene",
]


def robot_of(key: Hashable) -> int:
    """The robot (1-based) that made map ``key``; 0 when the key names no robot.

    Examples
    --------
    >>> from mrslam.keys import MapKey
    >>> robot_of(MapKey(3, 1)), robot_of("r2:7"), robot_of("tree")
    (3, 2, 0)
    """
    robot = getattr(key, "robot", None)
    if robot is not None:
        return int(robot)
    parsed = _parsed(key)
    return parsed.robot if parsed is not None else 0


def _map_index(key: Any) -> int:
    """The map index of a key, as :func:`robot_of` reads its robot (0 for a key that has none).

    A ``str`` or ``tuple`` key has an ``index`` *method*: only a MapKey's (or an ``"r1:5"``
    string's) index counts, so two such keys of one robot still sort.
    """
    if isinstance(key, MapKey):
        return int(key.index)
    parsed = _parsed(key)
    return parsed.index if parsed is not None else 0


def _parsed(key: Any) -> MapKey | None:
    """The MapKey a key's text names (``"r2:7"``), or None (``"tree"``)."""
    try:
        return MapKey.parse(str(key))
    except ValueError:
        return None


def xy(pose: Any) -> np.ndarray:
    """Position (2,) of a ``gtsam.Pose2`` (or of an ``(x, y[, theta])`` sequence).

    Examples
    --------
    >>> import gtsam
    >>> xy(gtsam.Pose2(3.0, 4.0, 0.5)), xy((1.0, 2.0, 0.3))
    (array([3., 4.]), array([1., 2.]))
    """
    if hasattr(pose, "x") and callable(pose.x):
        return np.array([pose.x(), pose.y()], dtype=float)
    return np.asarray(pose, dtype=float)[:2]


def positions(poses: Mapping[Any, Any]) -> dict[Any, np.ndarray]:
    """Key -> position (2,) for every pose.

    Examples
    --------
    >>> import gtsam
    >>> from mrslam.keys import MapKey
    >>> positions({MapKey(1, 0): gtsam.Pose2(0, 0, 0), MapKey(1, 1): gtsam.Pose2(40, 5, 0.1)})
    {MapKey(robot=1, index=0): array([0., 0.]), MapKey(robot=1, index=1): array([40.,  5.])}
    """
    return {k: xy(p) for k, p in poses.items()}


def trajectories(pos: Mapping[Any, np.ndarray]) -> dict[int, tuple[list, np.ndarray]]:
    """Robot -> (keys in map order, positions (n, 2)) of that robot's map references.

    Examples
    --------
    >>> from mrslam.keys import MapKey
    >>> pos = {MapKey(1, 1): np.array([40.0, 0.0]), MapKey(2, 0): np.array([5.0, 5.0]),
    ...        MapKey(1, 0): np.array([0.0, 0.0])}
    >>> {robot: ([str(k) for k in keys], pts.tolist()) for robot, (keys, pts) in trajectories(pos).items()}
    {1: (['r1:0', 'r1:1'], [[0.0, 0.0], [40.0, 0.0]]), 2: (['r2:0'], [[5.0, 5.0]])}
    """
    by_robot: dict[int, list] = {}
    for k in pos:
        by_robot.setdefault(robot_of(k), []).append(k)
    out = {}
    for robot, keys in sorted(by_robot.items()):
        keys.sort(key=lambda k: (_map_index(k), str(k)))
        out[robot] = (keys, np.array([pos[k] for k in keys], dtype=float).reshape(-1, 2))
    return out


def split_edges(graph) -> tuple[list[tuple], list[tuple]]:
    """``(branches, chords)`` of a map graph whose edges carry ``kind`` ("branch"/"chord").

    Examples
    --------
    >>> from mrslam.mcb import CycleBasis
    >>> basis = CycleBasis()
    >>> basis.add_node("a")
    >>> for parent, child in zip("abc", "bcd"):
    ...     basis.add_node(child, parent=parent, weight=1.0)
    >>> basis.add_edge("d", "a", 1.0)  # a loop closure
    >>> split_edges(basis.graph())
    ([('a', 'b'), ('b', 'c'), ('c', 'd')], [('a', 'd')])
    """
    branches: list[tuple[Hashable, Hashable]] = []
    chords: list[tuple[Hashable, Hashable]] = []
    for u, v, kind in graph.edges(data="kind", default="branch"):
        (chords if kind == "chord" else branches).append((u, v))
    return branches, chords


def orient_branches(graph, root_of: Callable[[Hashable], Hashable] | None = None) -> list[tuple]:
    """Branches as ``(parent, child)`` pairs, directed from each graph's root outwards.

    The spanning tree of each graph hangs from its root (Section IV-A of the
    paper); ``root_of(node)`` names it. Without ``root_of`` (or when it fails)
    the smallest node of the component stands in.

    Notes
    -----
    One breadth-first search over the branches: O(V + E).

    Examples
    --------
    >>> from mrslam.mcb import CycleBasis
    >>> basis = CycleBasis()
    >>> basis.add_node("c")  # the root
    >>> basis.add_node("b", parent="c", weight=1.0); basis.add_node("a", parent="b", weight=1.0)
    >>> orient_branches(basis.graph(), basis.root)
    [('c', 'b'), ('b', 'a')]
    >>> orient_branches(basis.graph())  # without roots: from the smallest node
    [('a', 'b'), ('b', 'c')]
    """
    adj: dict[Hashable, list] = {n: [] for n in graph.nodes}
    for u, v in split_edges(graph)[0]:
        adj[u].append(v)
        adj[v].append(u)
    seen: set = set()
    out: list[tuple] = []
    for start in sorted(adj, key=str):
        if start in seen:
            continue
        root = start
        if root_of is not None:
            try:
                r = root_of(start)
                root = r if r in adj else start
            except Exception:  # a foreign basis without roots: fall back
                root = start
        for source in (root, start):
            if source in seen:
                continue
            seen.add(source)
            queue = deque([source])
            while queue:
                u = queue.popleft()
                for v in adj[u]:
                    if v not in seen:
                        seen.add(v)
                        out.append((u, v))
                        queue.append(v)
    return out


def closed_strip(nodes: Sequence[Hashable], pos: Mapping[Any, np.ndarray]) -> np.ndarray:
    """Positions (k + 1, 2) of a cyclic node sequence, first node repeated at the end.

    Examples
    --------
    >>> pos = {"a": np.array([0.0, 0.0]), "b": np.array([1.0, 0.0]), "c": np.array([0.0, 1.0])}
    >>> closed_strip(("a", "b", "c"), pos).tolist()
    [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]
    """
    pts = [pos[n] for n in nodes if n in pos]
    if pts:
        pts.append(pts[0])
    return np.array(pts, dtype=float).reshape(-1, 2)


def side_by_side(
    components: Iterable[Iterable[Hashable]], pos: Mapping[Any, np.ndarray], gap: float = 20.0
) -> dict[Any, np.ndarray]:
    """Shift each component so their bounding boxes sit in a row, ``gap`` apart.

    Before they fuse, every robot's graph starts at the origin of its own frame;
    drawn as is they would lie on top of each other in the graph view.

    Examples
    --------
    >>> pos = {"a": np.array([0.0, 0.0]), "b": np.array([10.0, 0.0]), "c": np.array([0.0, 0.0])}
    >>> {n: p.tolist() for n, p in side_by_side([["a", "b"], ["c"]], pos, gap=5.0).items()}
    {'a': [0.0, 0.0], 'b': [10.0, 0.0], 'c': [15.0, 0.0]}
    """
    out: dict[Hashable, np.ndarray] = {}
    x_next = None
    for comp in components:
        nodes = [n for n in comp if n in pos]
        if not nodes:
            continue
        pts = np.array([pos[n] for n in nodes])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        shift = np.zeros(2) if x_next is None else np.array([x_next - lo[0], 0.0])
        for n, p in zip(nodes, pts):
            out[n] = p + shift
        x_next = hi[0] + shift[0] + gap
    return out


@dataclass(frozen=True, eq=False)
class Scene:
    """One step's picture of the manager, ready to log (arrays in metres).

    Examples
    --------
    >>> from mrslam.runner import demo_run
    >>> manager, _ = demo_run()  # a tiny two-robot park, three maps each
    >>> scene = build_scene(manager.global_map(), manager.basis)
    >>> {robot: [str(k) for k in keys] for robot, (keys, _) in scene.trajectories.items()}
    {1: ['r1:0', 'r1:1', 'r1:2'], 2: ['r2:0', 'r2:1', 'r2:2']}
    >>> scene.landmark_xy.shape, len(scene.cycle_strips), scene.cycle_strips[0].shape  # closed triangles
    ((48, 2), 3, (4, 2))
    """

    trajectories: dict[int, tuple[list, np.ndarray]]
    landmark_ids: np.ndarray
    landmark_xy: np.ndarray
    landmark_robot: np.ndarray
    branch_segments: np.ndarray  # (m, 2, 2)
    chord_segments: np.ndarray  # (c, 2, 2)
    fused_nodes: list
    fused_xy: np.ndarray
    cycle_strips: list[np.ndarray]
    cycle_labels: list[str]
    node_ids: list[str]
    node_xy: np.ndarray
    node_robot: np.ndarray
    node_fused: np.ndarray
    node_labels: list[str]
    directed_branches: list[tuple[str, str]]
    chords: list[tuple[str, str]]
    #: one text identity per cycle strip (its node names, sorted): what keeps a cycle's colour
    cycle_keys: list[str] = field(default_factory=list)


def cycle_key(nodes: Iterable[Hashable]) -> str:
    """A cycle's identity as text, whatever its start and direction: its node names, sorted.

    Examples
    --------
    >>> from mrslam.keys import MapKey
    >>> cycle_key([MapKey(1, 2), MapKey(1, 0), MapKey(2, 5)]) == cycle_key([MapKey(2, 5), MapKey(1, 2), MapKey(1, 0)])
    True
    >>> cycle_key(["b", "a", "c"])
    'a b c'
    """
    return " ".join(sorted(map(str, nodes)))


def _segments(pairs: Iterable[tuple], pos: Mapping) -> np.ndarray:
    segs = [(pos[u], pos[v]) for u, v in pairs if u in pos and v in pos]
    return np.array(segs, dtype=float).reshape(-1, 2, 2)


def build_scene(
    global_map: GlobalMap,
    basis: CycleBasis,
    members: Mapping[Any, Collection[Hashable]] | None = None,
    graph: nx.Graph | None = None,
) -> Scene:
    """Read the global map and the cycle basis into a :class:`Scene`.

    Parameters
    ----------
    global_map : mrslam.reports.GlobalMap
        ``manager.global_map()``.
    basis : mrslam.mcb.CycleBasis
        ``manager.basis``: ``graph()`` (edges with ``kind``), ``cycles()``, ``root(key)``.
    members : Mapping, optional
        Node -> every map key fused into it; nodes with more than one member are marked.
    graph : networkx.Graph, optional
        ``basis.graph()`` when the caller has it already.

    Examples
    --------
    >>> from mrslam.runner import demo_run
    >>> manager, _ = demo_run()  # a tiny two-robot park, three maps each
    >>> graph = manager.basis.graph()
    >>> scene = build_scene(manager.global_map(), manager.basis, {n: manager.members(n) for n in graph}, graph)
    >>> scene.node_labels  # basis nodes; "+1": one more map fused into the node
    ['r1:0 +1', 'r1:1 +1', 'r1:2', 'r2:2']
    >>> scene.directed_branches, scene.chords
    ([('r1:0', 'r1:1'), ('r1:1', 'r1:2'), ('r1:1', 'r2:2')], [('r1:0', 'r1:2'), ('r1:0', 'r2:2'), ('r1:2', 'r2:2')])
    """
    members = members or {}
    pos = positions(global_map.poses)
    graph = basis.graph() if graph is None else graph

    ids = list(global_map.landmarks)
    lxy = np.array([global_map.landmarks[i] for i in ids], dtype=float).reshape(-1, 2)
    lgraph = getattr(global_map, "landmark_graph", {}) or {}
    # class ids: 16-bit, a robot above L.MAX_ROBOT is "unknown" (0)
    lrobot = np.array([L.class_id(robot_of(lgraph[i])) if i in lgraph else 0 for i in ids], dtype=np.uint16)

    branches, chords = split_edges(graph)
    root_of = getattr(basis, "root", None)
    directed = orient_branches(graph, root_of)

    fused = [n for n in graph.nodes if len(members.get(n, ())) > 1]
    cycles = list(basis.cycles())

    import networkx as nx  # already a dependency of the basis

    comps = sorted(nx.connected_components(graph), key=lambda c: min(map(str, c)))
    gpos = side_by_side(comps, pos)
    nodes = [n for n in graph.nodes if n in gpos]
    fused_set = set(fused)
    return Scene(
        trajectories=trajectories(pos),
        landmark_ids=np.array(ids, dtype=np.int64),
        landmark_xy=lxy,
        landmark_robot=lrobot,
        branch_segments=_segments(branches, pos),
        chord_segments=_segments(chords, pos),
        fused_nodes=fused,
        fused_xy=np.array([pos[n] for n in fused if n in pos], dtype=float).reshape(-1, 2),
        cycle_strips=[closed_strip(c.nodes, pos) for c in cycles],
        cycle_labels=[f"w={float(c.weight):g}" for c in cycles],
        cycle_keys=[cycle_key(c.nodes) for c in cycles],
        node_ids=[str(n) for n in nodes],
        node_xy=np.array([gpos[n] for n in nodes], dtype=float).reshape(-1, 2),
        node_robot=np.array([L.class_id(robot_of(n)) for n in nodes], dtype=np.uint16),
        node_fused=np.array([n in fused_set for n in nodes], dtype=bool),
        node_labels=[
            f"{n} +{len(members[n]) - 1}" if n in fused_set else str(n) for n in nodes
        ],
        directed_branches=[(str(u), str(v)) for u, v in directed if u in gpos and v in gpos],
        chords=[(str(u), str(v)) for u, v in chords if u in gpos and v in gpos],
    )


def truth_overlay(
    poses: Mapping[Any, Any], truth: Mapping[Any, Any], graph_of: Mapping[Any, Any] | None = None
) -> tuple[list, np.ndarray, np.ndarray]:
    """Ground truth drawn in the map's frames: each graph's true map references, moved onto
    its estimates by the rigid fit :func:`mrslam.evaluation.align_se2` finds (the fit after
    which :func:`mrslam.evaluation.map_accuracy` measures the map's error).

    ``poses``: the estimates (key -> ``Pose2`` or ``(x, y, theta)``), each in its graph's
    frame; ``graph_of``: key -> graph (all in one when omitted); ``truth``: key -> true pose,
    one world frame. Returns ``(keys, truth_xy, segments)``: the maps that have a true pose
    in graphs of at least two such maps (one map's frame fits it exactly: as in
    ``map_accuracy``, those are left out), their true positions (k, 2) in their graph's
    frame, and one segment (k, 2, 2) per map from its estimate to its true position (its
    error after the fit: their RMS is ``map_accuracy(poses, truth, graph_of).rmse``).

    Examples
    --------
    >>> poses = {"a": (0.0, 0.0, 0.0), "b": (10.0, 0.0, 0.0)}
    >>> truth = {"a": (5.0, 5.0, 1.57), "b": (5.0, 15.5, 1.57)}  # the same two maps, 0.5 m further apart
    >>> keys, xy, segments = truth_overlay(poses, truth)
    >>> keys, (np.round(xy, 2) + 0.0).tolist()  # + 0.0: no -0.0
    (['a', 'b'], [[-0.25, 0.0], [10.25, 0.0]])
    >>> (np.round(segments[1], 2) + 0.0).tolist()  # from the estimate of b to its true place
    [[10.0, 0.0], [10.25, 0.0]]
    """
    from ..evaluation import _graph_fits

    keys: list = []
    moved: list[np.ndarray] = []
    estimated: list[np.ndarray] = []
    for members, est, tru, theta, t in _graph_fits(poses, truth, graph_of, "truth_overlay", "the true pose"):
        # R est + t ~ truth, so truth in the graph's frame is R^T (truth - t)
        c, s = np.cos(theta), np.sin(theta)
        keys += members
        moved.append((tru[:, :2] - t) @ np.array([[c, -s], [s, c]]))
        estimated.append(est[:, :2])
    truth_xy = np.concatenate(moved) if moved else np.zeros((0, 2))
    est_xy = np.concatenate(estimated) if estimated else np.zeros((0, 2))
    return keys, truth_xy, np.stack([est_xy, truth_xy], axis=1)


@dataclass(frozen=True, eq=False)
class RegionScene:
    """A regional map as arrays: its poses, trees, cycles and centre.

    ``asked`` is the map asked for when it was fused into the centre node
    ``center`` (None otherwise); the centre's label names both.

    Examples
    --------
    >>> from mrslam.runner import demo_run
    >>> manager, _ = demo_run()  # a tiny two-robot park, three maps each
    >>> region = build_region_scene(manager.regional_map("r2:2", hops=1))
    >>> region.center, region.center_xy.shape, region.pose_xy.shape, region.landmark_xy.shape
    ('r2:2', (1, 2), (6, 2), (48, 2))
    """

    center: str
    center_xy: np.ndarray
    pose_keys: list[str]
    pose_xy: np.ndarray
    landmark_xy: np.ndarray
    cycle_strips: list[np.ndarray]
    asked: str | None = None

    @property
    def center_label(self) -> str:
        """The centre's label: ``"centre r2:1"``, or ``"centre r1:5 (fused into r2:1)"``."""
        if self.asked is None or self.asked == self.center:
            return f"centre {self.center}"
        return f"centre {self.asked} (fused into {self.center})"


def build_region_scene(region: RegionalMap) -> RegionScene:
    """Read a :class:`mrslam.reports.RegionalMap` into a :class:`RegionScene`.

    Examples
    --------
    >>> from mrslam.runner import demo_run
    >>> manager, _ = demo_run()  # a tiny two-robot park, three maps each
    >>> region = build_region_scene(manager.regional_map("r2:2", hops=1))
    >>> sorted(region.pose_keys), [strip.shape for strip in region.cycle_strips]
    (['r1:0', 'r1:1', 'r1:2', 'r2:0', 'r2:1', 'r2:2'], [(4, 2), (4, 2), (4, 2)])
    """
    pos = positions(region.poses)
    keys = list(pos)
    lm = region.landmarks
    center = pos.get(region.center)
    return RegionScene(
        center=str(region.center),
        center_xy=np.zeros((0, 2)) if center is None else center.reshape(1, 2),
        pose_keys=[str(k) for k in keys],
        pose_xy=np.array([pos[k] for k in keys], dtype=float).reshape(-1, 2),
        landmark_xy=np.array([lm[i] for i in lm], dtype=float).reshape(-1, 2),
        cycle_strips=[closed_strip(c, pos) for c in region.cycles],
        asked=None if region.asked is None or region.asked == region.center else str(region.asked),
    )


def demo_scene() -> Scene:
    """The :class:`Scene` at the end of :func:`mrslam.runner.demo_run` (a tiny two-robot
    park whose graphs have fused): something real to hand to the ``log_*`` functions.

    Examples
    --------
    >>> scene = demo_scene()
    >>> len(scene.node_ids), len(scene.cycle_strips), sorted(scene.trajectories)
    (4, 3, [1, 2])
    """
    from ..runner import demo_run

    manager, _ = demo_run()
    return build_scene(manager.global_map(), manager.basis)
