"""Batch minimum cycle basis: de Pina's algorithm with local odd-cycle searches.

``depina`` is used to rebuild a basis from scratch and as the oracle the
incremental :class:`~mrslam.mcb.CycleBasis` is checked against.
"""

from __future__ import annotations

import math
import numbers

import networkx as nx
import numpy as np

from ._search import MAX_WEIGHT, bits, mask_of, min_odd_cycle
from .cycle import Cycle, cycle_from_edges

__all__ = ["depina"]


def _check_weight(w, u, v) -> float:
    # the rule CycleBasis applies: a real number, not a bool, not text ("2.5", b"3")
    if isinstance(w, (bool, np.bool_)) or not isinstance(w, numbers.Real):
        raise ValueError(f"edge ({u!r}, {v!r}) has a non-numeric weight {w!r}")
    try:
        x = float(w)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"edge ({u!r}, {v!r}) has weight {w!r}, not a finite number") from None
    if not math.isfinite(x) or x <= 0.0 or x > MAX_WEIGHT:
        raise ValueError(
            f"edge ({u!r}, {v!r}) has weight {w!r}; weights must be finite, > 0 and at most {MAX_WEIGHT:g}"
        )
    return x


def depina(G: nx.Graph, weight: str = "weight") -> list[Cycle]:
    """Minimum cycle basis of an undirected weighted graph (de Pina's algorithm).

    Parameters
    ----------
    G : networkx.Graph
        A simple undirected graph; every edge needs a finite positive ``weight``.
    weight : str
        The edge attribute holding the weight (default ``"weight"``).

    Returns
    -------
    list[Cycle]
        ``m - n + c`` simple cycles of minimum total weight, independent over GF(2),
        in the order de Pina's algorithm finds them.

    Raises
    ------
    TypeError
        ``G`` is not a networkx Graph, or ``weight`` is not an attribute name.
    ValueError
        A directed graph or a multigraph, a self-loop, an edge without the
        ``weight`` attribute, or a weight that is not finite and positive
        (or above ``MAX_WEIGHT``), naming the edge.

    Examples
    --------
    >>> import networkx as nx
    >>> G = nx.cycle_graph(4)
    >>> nx.set_edge_attributes(G, 1.0, "weight")
    >>> G.add_edge(0, 2, weight=1.5)
    >>> sorted(c.weight for c in depina(G))
    [3.5, 3.5]

    Notes
    -----
    De Pina's algorithm keeps witnesses ``S_1..S_N`` (initially the unit vectors
    of the chords of a spanning forest); for ``k = 1..N`` it takes the lightest
    cycle ``C_k`` with ``<C_k, S_k> = 1`` and makes the later witnesses orthogonal
    to it (``S_j += S_k`` when ``<C_k, S_j> = 1``). Vectors are Python ints over
    edge ids. The lightest odd cycle is searched on the signed graph only from
    one endpoint of each edge of ``S_k`` and only up to half the best weight
    found so far (meet in the middle), so on sparse SLAM-like graphs each search
    touches a neighbourhood instead of running all-pairs shortest paths as
    networkx does. Worst case ``O(N * |S| * (m + n log n))``.

    References
    ----------
    .. [1] J. C. de Pina, "Applications of shortest path methods", PhD thesis,
       University of Amsterdam, 1995.
    .. [2] T. Kavitha, K. Mehlhorn, D. Michail, K. Paluch, "A faster algorithm for
       minimum cycle basis of graphs", ICALP 2004.
    """
    if not isinstance(G, nx.Graph):
        raise TypeError(f"depina needs a networkx.Graph, got {type(G).__name__}")
    if not isinstance(weight, str):
        raise TypeError(f"depina: weight is the name of an edge attribute, got {type(weight).__name__} {weight!r}")
    if G.is_directed() or G.is_multigraph():
        raise ValueError("depina needs a simple undirected networkx.Graph")
    nodes = list(G.nodes)
    index = {v: i for i, v in enumerate(nodes)}
    ends: list[tuple[int, int]] = []
    wts: list[float] = []
    adj: dict[int, dict[int, int]] = {i: {} for i in range(len(nodes))}
    for u, v, data in G.edges(data=True):
        if u == v:
            raise ValueError(f"self-loop at {u!r}: a map graph has none")
        if weight not in data:
            raise ValueError(f"edge ({u!r}, {v!r}) has no {weight!r} attribute (its attributes: {sorted(data)})")
        w = _check_weight(data[weight], u, v)
        e = len(ends)
        a, b = index[u], index[v]
        ends.append((a, b))
        wts.append(w)
        adj[a][b] = e
        adj[b][a] = e
    # spanning forest by BFS: the chords give the initial witnesses
    seen = [False] * len(nodes)
    tree: set[int] = set()
    for r in range(len(nodes)):
        if seen[r]:
            continue
        seen[r] = True
        frontier = [r]
        while frontier:
            nxt = []
            for x in frontier:
                for y, e in adj[x].items():
                    if not seen[y]:
                        seen[y] = True
                        tree.add(e)
                        nxt.append(y)
            frontier = nxt
    chords = [e for e in range(len(ends)) if e not in tree]
    S = [1 << e for e in chords]
    out: list[Cycle] = []
    for k in range(len(S)):
        sk = bits(S[k])
        witness = set(sk)
        sources: list[int] = []
        cover: set[int] = set()
        for e in sk:
            a, b = ends[e]
            if a not in cover and b not in cover:
                cover.add(a)
                sources.append(a)
        res = min_odd_cycle(adj, wts, ends, sources, witness)
        assert res is not None, "a non-zero witness always has an odd cycle"
        _, cyc = res
        cmask = mask_of(cyc)
        sk_mask = S[k]
        for j in range(k + 1, len(S)):
            if (cmask & S[j]).bit_count() & 1:
                S[j] ^= sk_mask
        c = cycle_from_edges(cyc, ends, wts)
        # c is over node indices (ints): give it the graph's nodes back
        out.append(Cycle(tuple(nodes[i] for i in c.nodes), tuple((nodes[a], nodes[b]) for a, b in c.edges), c.weight))  # type: ignore[call-overload]
    return out
