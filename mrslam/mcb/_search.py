"""Shortest odd cycles with respect to a witness, on a signed (lifted) graph.

This is the kernel shared by the batch :func:`mrslam.mcb.depina` and the
incremental :class:`mrslam.mcb.CycleBasis`: given a witness ``S`` (a set of edge
ids), find the lightest simple cycle ``C`` with ``<C, S> = 1`` (odd intersection),
as in de Pina's algorithm [1]_, but searched only from a few source nodes and
only up to a weight bound, which is what makes the incremental update local.

The search is a Dijkstra over states ``(node, parity)`` (the signed graph of
[2]_: an edge in ``S`` flips the parity). A closed walk from ``(s, 0)`` to
``(s, 1)`` through ``s`` is an odd closed walk; its edge set modulo 2 splits
into simple cycles, at least one of them odd and none heavier than the walk.
Walks are met in the middle: a walk lighter than ``bound`` has both ends of its
middle edge within ``bound / 2`` of ``s``, so the Dijkstra stops there.

References
----------
.. [1] J. C. de Pina, "Applications of shortest path methods", PhD thesis, 1995.
.. [2] T. Kavitha, K. Mehlhorn, D. Michail, K. Paluch, "An O(m^2 n) algorithm for
   minimum cycle basis of graphs", Algorithmica 52, 2008.
"""

from __future__ import annotations

import heapq
import math
from typing import Any, Hashable, Iterable, Mapping, MutableMapping, Sequence

__all__: list[str] = []  # private module

Adjacency = Mapping[Any, Mapping[Any, int]]  # node -> neighbour -> edge id (any hashable nodes)


#: Largest edge weight CycleBasis and depina take: sums over cycles and the basis
#: must stay finite floats (an overflow in the middle of an update would leave it
#: half done).
MAX_WEIGHT = 1e300

#: Relative tolerance of every weight comparison of CycleBasis and depina: a cycle
#: must be lighter than another by more than ``REL_TOL`` times its weight to count
#: as lighter (closer weights are ties). Float sums of up to about 9,000 edges
#: round by less than this, so equal cycles summed in different orders stay ties;
#: the bases are minimum up to it (see CycleBasis's docstring).
REL_TOL = 1e-12


def bits(mask: int) -> list[int]:
    """Positions of the set bits of ``mask`` (edge ids of a GF(2) vector).

    Examples
    --------
    >>> bits(0b10110)
    [1, 2, 4]
    >>> bits(mask_of([7, 0]))
    [0, 7]
    """
    out = []
    while mask:
        low = mask & -mask
        out.append(low.bit_length() - 1)
        mask ^= low
    return out


def mask_of(ids: Iterable[int]) -> int:
    """GF(2) vector (Python int) with the bits ``ids`` set.

    Examples
    --------
    >>> bin(mask_of([1, 2, 4]))
    '0b10110'
    >>> mask_of([1, 3, 1])  # an id given twice cancels (addition modulo 2)
    8
    """
    m = 0
    for i in ids:
        m ^= 1 << i
    return m


def decompose(edge_ids: Iterable[int], ends: Sequence | Mapping) -> list[list[int]]:
    """Split an even-degree edge set into edge-disjoint simple cycles (edge id lists).

    Examples
    --------
    A figure eight: triangles 0-1-2 (edges 0, 1, 2) and 0-3-4 (edges 3, 4, 5) share node 0.

    >>> ends = [(0, 1), (1, 2), (2, 0), (0, 3), (3, 4), (4, 0)]
    >>> decompose(range(6), ends)
    [[5, 4, 3], [2, 1, 0]]
    """
    inc: dict[Hashable, list[tuple[Hashable, int]]] = {}
    for e in edge_ids:
        a, b = ends[e]
        inc.setdefault(a, []).append((b, e))
        inc.setdefault(b, []).append((a, e))
    used: set[int] = set()
    cycles: list[list[int]] = []
    for start in list(inc):
        while True:
            lst = inc[start]
            while lst and lst[-1][1] in used:
                lst.pop()
            if not lst:
                break
            stack = [start]
            pos = {start: 0}
            estack: list[int] = []
            while stack:
                x = stack[-1]
                lx = inc[x]
                while lx and lx[-1][1] in used:
                    lx.pop()
                if not lx:
                    # only the start of the trail can run out (degrees are even)
                    break
                y, e = lx.pop()
                used.add(e)
                if y in pos:
                    i = pos[y]
                    cycles.append(estack[i:] + [e])
                    for z in stack[i + 1 :]:
                        del pos[z]
                    del stack[i + 1 :]
                    del estack[i:]
                else:
                    pos[y] = len(stack)
                    stack.append(y)
                    estack.append(e)
    return cycles


def lightest_odd_loop(
    walk: Iterable[int], ends: Sequence | Mapping, weight: Sequence[float] | Mapping[int, float], witness: set[int]
) -> tuple[float, list[int]] | None:
    """Lightest simple cycle, odd for ``witness``, among the loops of a closed walk.

    ``walk`` lists edge ids and may repeat them (edges used twice cancel); the
    rest splits into edge-disjoint simple cycles, of which the lightest one with
    odd intersection with ``witness`` is returned as ``(weight, edge_ids)``, or
    ``None`` if none is odd. Its weight is at most the walk's.

    Examples
    --------
    The figure eight of :func:`decompose`, its second triangle twice as heavy:

    >>> ends = [(0, 1), (1, 2), (2, 0), (0, 3), (3, 4), (4, 0)]
    >>> weight = [1.0, 1.0, 1.0, 2.0, 2.0, 2.0]
    >>> lightest_odd_loop([0, 1, 2, 3, 4, 5], ends, weight, witness={4})
    (6.0, [5, 4, 3])
    >>> lightest_odd_loop([0, 1, 2, 3, 4, 5], ends, weight, witness={0, 4})
    (3.0, [2, 1, 0])
    >>> lightest_odd_loop([0, 1, 2, 0, 1, 2], ends, weight, witness={0}) is None  # it cancels out
    True
    """
    odd: dict[int, int] = {}
    for e in walk:
        odd[e] = odd.get(e, 0) ^ 1
    best = None
    for piece in decompose([e for e, c in odd.items() if c], ends):
        if sum(1 for e in piece if e in witness) & 1:
            w = math.fsum(weight[e] for e in piece)
            if best is None or w < best[0]:
                best = (w, piece)
    return best


def min_odd_cycle(
    adj: Adjacency,
    weight: Sequence[float] | Mapping[int, float],
    ends: Sequence | Mapping,
    sources: Iterable[Hashable],
    witness: set[int],
    bound: float = math.inf,
    counters: MutableMapping[str, int] | None = None,
) -> tuple[float, list[int]] | None:
    """Lightest simple cycle with odd intersection with ``witness``, lighter than ``bound``.

    Only cycles reachable as odd closed walks through one of ``sources`` are
    considered; pass a set of nodes covering every edge of ``witness`` to get the
    global minimum. Returns ``(weight, edge_ids)`` or ``None`` when no odd cycle
    is lighter than ``bound`` (the bound is strict, with a relative tolerance so
    that ties do not count as improvements).

    Examples
    --------
    A unit square a-b-c-d with the diagonal a-c (weight 1.5); the witness is edge d-a:

    >>> ends = {0: ("a", "b"), 1: ("b", "c"), 2: ("c", "d"), 3: ("d", "a"), 4: ("a", "c")}
    >>> weight = {0: 1.0, 1: 1.0, 2: 1.0, 3: 1.0, 4: 1.5}
    >>> adj = {}
    >>> for e, (u, v) in ends.items():
    ...     adj.setdefault(u, {})[v] = e; adj.setdefault(v, {})[u] = e
    >>> min_odd_cycle(adj, weight, ends, sources=["a"], witness={3})  # triangle a-c-d
    (3.5, [4, 3, 2])
    >>> min_odd_cycle(adj, weight, ends, ["a"], {3}, bound=3.0) is None
    True
    """
    best = bound
    rel = REL_TOL  # ties within it are not improvements

    def limit(b: float) -> float:
        return b - rel * b if math.isfinite(b) else b

    lim = limit(best)
    found: list[int] | None = None
    settled_total = 0
    heappop, heappush = heapq.heappop, heapq.heappush
    inf = math.inf
    for s in sources:
        tent: tuple[dict, dict] = ({s: 0.0}, {})  # tentative distances per parity
        done: tuple[dict, dict] = ({}, {})  # final distances per parity
        pred: tuple[dict, dict] = ({}, {})
        heap: list = [(0.0, 0, s, 0)]
        seq = 1
        meet = None
        while heap:
            d, _, x, p = heappop(heap)
            dp = done[p]
            if x in dp:
                continue
            if d + d >= lim:
                break
            dp[x] = d
            settled_total += 1
            for y, e in adj[x].items():
                w = weight[e]
                q = p ^ (e in witness)
                od = done[q ^ 1].get(y)
                nd = d + w
                if od is not None and nd + od < lim:
                    best = nd + od
                    lim = limit(best)
                    meet = (x, p, e, y, q ^ 1)
                if nd + nd < best:
                    tq = tent[q]
                    if nd < tq.get(y, inf):
                        tq[y] = nd
                        pred[q][y] = (x, p, e)
                        heappush(heap, (nd, seq, y, q))
                        seq += 1
        if meet is not None:
            x, p, e, y, r = meet
            walk = [e]
            for node, par in ((x, p), (y, r)):
                while node != s or par != 0:
                    node, par, pe = pred[par][node]
                    walk.append(pe)
            cyc_best = lightest_odd_loop(walk, ends, weight, witness)
            assert cyc_best is not None, "odd walk without an odd cycle"
            if cyc_best[0] < best:
                best = cyc_best[0]
                lim = limit(best)
            found = cyc_best[1]
    if counters is not None:
        counters["settled"] = counters.get("settled", 0) + settled_total
    if found is None:
        return None
    w = math.fsum(weight[e] for e in found)
    if w >= limit(bound):  # the running sums rounded below the bound, the exact weight does not
        return None
    return w, found
