"""Which part of the map graph a regional map solves (pure graph code, networkx only).

A regional map (paper section II-A: "to build an accurate regional map we
only need to apply the Hierarchical SLAM method with the constraints
associated to that region") is solved from

- the basis cycles whose nodes all lie in the region (the loop-closure
  constraints local to it),
- the branches (spanning-tree edges) between region nodes, which tie those
  cycles and the remaining region nodes together,

restricted to the part connected to the centre. The manager turns the chosen
basis edges into gtsam factors; this module only chooses them, for any cycle
basis (the minimum one from :mod:`mrslam.mcb`, or :func:`fundamental_cycles`
for comparison).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Hashable, Iterable, Sequence

import networkx as nx

from ..checks import is_finite_real, is_integer

__all__ = [
    "Region", "check_region_arguments", "region_nodes", "select_region", "fundamental_cycles",
    "fundamental_cycles_within",
]


@dataclass(frozen=True)
class Region:
    """The basis nodes, edges and cycles a regional map is solved from.

    ``edges`` are node pairs of the basis graph (each once, in a canonical
    order); ``cycles`` the node sequences of the basis cycles used.

    Examples
    --------
    >>> import networkx as nx
    >>> g = nx.path_graph("abcde"); nx.set_edge_attributes(g, "branch", "kind")
    >>> g.add_edge("a", "c", kind="chord")
    >>> select_region(g, [("a", "b", "c")], "b", region_nodes(g, "b", hops=1))
    Region(center='b', nodes=('a', 'b', 'c'), edges=(('a', 'b'), ('a', 'c'), ('b', 'c')), cycles=(('a', 'b', 'c'),))
    """

    center: Hashable
    nodes: tuple[Hashable, ...]
    edges: tuple[tuple[Hashable, Hashable], ...]
    cycles: tuple[tuple[Hashable, ...], ...]


def check_region_arguments(hops: object = None, radius: object = None) -> None:
    """Raise ``ValueError`` unless ``hops`` is None or a non-negative int and ``radius`` None or a finite real >= 0.

    ``bool`` is refused for both (``hops=True`` is a mistake, not one hop);
    ``hops=1.5`` is refused rather than truncated.

    Examples
    --------
    >>> check_region_arguments(hops=2, radius=30.0)
    >>> check_region_arguments(hops=1.5)
    Traceback (most recent call last):
    ...
    ValueError: hops must be a non-negative integer, got 1.5
    """
    if hops is not None and (
        not is_integer(hops) or hops < 0
    ):
        raise ValueError(f"hops must be a non-negative integer, got {hops!r}")
    if radius is not None:
        if not is_finite_real(radius) or radius < 0:
            raise ValueError(f"radius must be a finite number of metres >= 0, got {radius!r}")


def region_nodes(
    graph: nx.Graph,
    center: Hashable,
    hops: int | None = None,
    radius: float | None = None,
    distance: Callable[[Hashable, Hashable], float] | None = None,
) -> set[Hashable]:
    """Nodes within ``hops`` graph hops and/or ``radius`` metres (by ``distance``) of ``center``.

    With both, a node must satisfy both; with neither, the whole component.

    Examples
    --------
    >>> import networkx as nx
    >>> sorted(region_nodes(nx.path_graph(6), 2, hops=1))
    [1, 2, 3]
    """
    check_region_arguments(hops, radius)
    if radius is not None and distance is None:
        raise ValueError("radius needs a distance function")
    if center not in graph:
        raise KeyError(center)
    if hops is not None:
        nodes = set(nx.single_source_shortest_path_length(graph, center, cutoff=int(hops)))
    else:
        nodes = nx.node_connected_component(graph, center)
    if radius is not None and distance is not None:  # (checked above: a radius has one)
        nodes = {n for n in nodes if distance(center, n) <= radius}
    return nodes


def _canon(u: Hashable, v: Hashable) -> tuple[Hashable, Hashable]:
    return (u, v) if repr(u) <= repr(v) else (v, u)


def select_region(
    graph: nx.Graph,
    cycles: Iterable[Sequence[Hashable]],
    center: Hashable,
    nodes: Iterable[Hashable],
    edges: Iterable[tuple[Hashable, Hashable]] = (),
) -> Region:
    """The edges of the cycles inside ``nodes`` plus the branches among them, connected to ``center``.

    Parameters
    ----------
    graph : networkx.Graph
        The basis graph; edges carry ``kind`` = ``"branch"`` or ``"chord"``.
    cycles : iterable of node sequences
        The cycle basis (cyclic node order).
    center : hashable
        Must be in ``nodes``.
    nodes : iterable
        Candidate region nodes (see :func:`region_nodes`).
    edges : iterable of node pairs, optional
        More edges of ``graph`` to take where both ends are in ``nodes``
        (e.g. every edge among them, the most a region of those nodes can know).

    Raises
    ------
    ValueError
        ``center`` is not in ``nodes``, or a cycle inside ``nodes`` is not a
        cycle of ``graph`` (fewer than three nodes, a node twice, or two
        consecutive nodes that are not adjacent): named in the message.

    Examples
    --------
    >>> import networkx as nx
    >>> g = nx.cycle_graph(4); g.add_edge(4, 0); nx.set_edge_attributes(g, "branch", "kind")
    >>> g[3][0]["kind"] = "chord"
    >>> r = select_region(g, [(0, 1, 2, 3)], 0, {0, 1, 2, 3, 4})
    >>> len(r.edges), r.cycles
    (5, ((0, 1, 2, 3),))

    Notes
    -----
    O(sum of cycle lengths + region edges).
    """
    nodes = set(nodes)
    if center not in nodes:
        raise ValueError(f"select_region: centre {center!r} is not among the region nodes")
    used = []
    chosen: set[tuple[Hashable, Hashable]] = set()
    for cyc in cycles:
        cyc = tuple(cyc)
        if set(cyc) <= nodes:
            ring = [(cyc[i], cyc[(i + 1) % len(cyc)]) for i in range(len(cyc))]
            if len(cyc) < 3:
                raise ValueError(f"select_region: cycle {cyc!r} has {len(cyc)} node(s); a cycle has at least 3")
            if len(set(cyc)) != len(cyc):  # (0, 1, 2, 1): a closed walk, not a cycle
                raise ValueError(f"select_region: cycle {cyc!r} visits a node twice; a cycle is simple")
            for u, v in ring:
                if not graph.has_edge(u, v):
                    raise ValueError(f"select_region: cycle {cyc!r} is not a cycle of the graph: no edge {u!r}–{v!r}")
            used.append(cyc)
            chosen.update(_canon(u, v) for u, v in ring)
    for u, v, kind in graph.subgraph(nodes).edges(data="kind"):
        if kind == "branch":
            chosen.add(_canon(u, v))
    for u, v in edges:
        if u in nodes and v in nodes:
            if not graph.has_edge(u, v):
                raise ValueError(f"select_region: edge {u!r}–{v!r} is not in the graph")
            chosen.add(_canon(u, v))
    sub = nx.Graph()
    sub.add_node(center)
    sub.add_edges_from(chosen)
    keep = nx.node_connected_component(sub, center)
    kept_edges = _ordered(e for e in chosen if e[0] in keep)
    kept_cycles = tuple(c for c in used if c[0] in keep)
    return Region(center=center, nodes=_ordered(keep), edges=kept_edges, cycles=kept_cycles)


def _ordered(items: Iterable[Any]) -> tuple[Any, ...]:
    """``items`` sorted in their own order (map keys: r1:2 before r1:13), by ``repr`` when
    they have none (keys of mixed types)."""
    items = list(items)
    try:
        return tuple(sorted(items))
    except TypeError:
        return tuple(sorted(items, key=repr))


def fundamental_cycles(graph: nx.Graph) -> list[tuple[Hashable, ...]]:
    """Fundamental cycle basis of the spanning tree formed by the ``branch`` edges.

    One cycle per chord: the chord plus the tree path between its ends.

    Raises
    ------
    ValueError
        An edge's ``kind`` is neither ``"branch"`` nor ``"chord"``, or a chord
        joins two nodes that no path of branches joins (the branches span no
        tree of its component): named in the message.

    Examples
    --------
    >>> import networkx as nx
    >>> g = nx.path_graph(4); nx.set_edge_attributes(g, "branch", "kind"); g.add_edge(3, 0, kind="chord")
    >>> fundamental_cycles(g)
    [(3, 2, 1, 0)]
    """
    tree = nx.Graph()
    tree.add_nodes_from(graph)
    tree.add_edges_from((u, v) for u, v, k in graph.edges(data="kind") if k == "branch")
    out = []
    for u, v, k in graph.edges(data="kind"):
        if k not in ("branch", "chord"):
            raise ValueError(f"fundamental_cycles: edge {u!r}–{v!r} has kind {k!r}; expected 'branch' or 'chord'")
        if k == "chord":
            try:
                out.append(tuple(nx.shortest_path(tree, v, u)))
            except nx.NetworkXNoPath:
                raise ValueError(
                    f"fundamental_cycles: chord {u!r}–{v!r} joins two trees of branches; the branches must "
                    "span each component"
                ) from None
    return out


def fundamental_cycles_within(
    graph: nx.Graph, nodes: Iterable[Hashable], parent: Callable[[Hashable], Hashable | None]
) -> list[tuple[Hashable, ...]]:
    """The fundamental cycles whose nodes all lie in ``nodes``, found locally.

    The cycles of :func:`fundamental_cycles` on the whole graph that lie inside
    ``nodes`` (what :func:`select_region` keeps of them), from the chords of
    ``graph`` among ``nodes`` and the spanning tree given by ``parent`` (a
    node's parent, ``None`` at a root; e.g. ``CycleBasis.parent``): each
    chord's tree path is followed up from both ends and dropped as soon as it
    leaves ``nodes``. ``graph`` need only hold the edges among ``nodes``.
    O(chords among ``nodes`` x ``len(nodes)``), whatever the size of the tree.

    Examples
    --------
    >>> import networkx as nx
    >>> g = nx.path_graph(5); nx.set_edge_attributes(g, "branch", "kind")
    >>> g.add_edge(0, 2, kind="chord"); g.add_edge(0, 4, kind="chord")
    >>> up = {0: None, 1: 0, 2: 1, 3: 2, 4: 3}.get
    >>> fundamental_cycles_within(g, {0, 1, 2, 3}, up)  # the chord 0-4 leaves these nodes
    [(2, 1, 0)]
    """
    inside = set(nodes)
    out = []
    for u, v, kind in graph.subgraph(inside).edges(data="kind"):
        if kind != "chord":
            continue
        up_u = [u]  # u and its ancestors inside the region
        x = parent(u)
        while x is not None and x in inside:
            up_u.append(x)
            x = parent(x)
        at = {x: i for i, x in enumerate(up_u)}
        down = [v]  # v up to the first of them
        while down[-1] not in at:
            x = parent(down[-1])
            if x is None or x not in inside:
                break
            down.append(x)
        else:  # the tree path v .. lca .. u (the chord closes it)
            out.append(tuple(down) + tuple(reversed(up_u[: at[down[-1]]])))
    return out
