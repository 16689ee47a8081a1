"""The :class:`Cycle` value type shared by the batch and incremental algorithms."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Hashable, Sequence

__all__ = ["Cycle"]


@dataclass(frozen=True, eq=False)
class Cycle:
    """A simple cycle of a map graph.

    Two Cycles are equal (and hash alike) when they have the same edges: a
    cycle does not depend on the node its list starts at or the way it runs,
    so ``set(basis.cycles()) == set(depina(basis.graph()))`` compares two bases.

    Attributes
    ----------
    nodes : tuple
        The nodes in cyclic order (the first node is not repeated at the end).
    edges : tuple[tuple, tuple]
        The edges ``(nodes[i], nodes[i + 1])`` in the same order, closing with
        ``(nodes[-1], nodes[0])``.
    weight : float
        Sum of the edge weights.

    Examples
    --------
    >>> c = Cycle(nodes=(1, 2, 3), edges=((1, 2), (2, 3), (3, 1)), weight=3.0)
    >>> len(c), frozenset(c.edge_set()) == frozenset({frozenset((1, 2)), frozenset((2, 3)), frozenset((1, 3))})
    (3, True)
    >>> c == Cycle(nodes=(3, 2, 1), edges=((3, 2), (2, 1), (1, 3)), weight=3.0)  # the same cycle, run backwards
    True
    """

    nodes: tuple[Hashable, ...]
    edges: tuple[tuple[Hashable, Hashable], ...]
    weight: float

    def __len__(self) -> int:
        return len(self.nodes)

    def edge_set(self) -> frozenset[frozenset]:
        """The edges as a set of unordered node pairs (for comparisons)."""
        return frozenset(frozenset(e) for e in self.edges)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Cycle):
            return NotImplemented
        return self.edge_set() == other.edge_set()

    def __hash__(self) -> int:
        return hash(self.edge_set())


def cycle_from_edges(edge_ids: Sequence[int], ends, weight) -> Cycle:
    """Order the edges of a simple cycle (ids into ``ends``) into a :class:`Cycle`."""
    inc: dict = {}
    for e in edge_ids:
        a, b = ends[e]
        inc.setdefault(a, []).append((b, e))
        inc.setdefault(b, []).append((a, e))
    start = ends[edge_ids[0]][0]
    nodes = [start]
    prev_e = None
    x = start
    for _ in range(len(edge_ids)):
        nbrs = inc[x]
        y, e = nbrs[0] if nbrs[0][1] != prev_e else nbrs[1]
        if y == start:
            break
        nodes.append(y)
        prev_e, x = e, y
    edges = tuple((nodes[i], nodes[(i + 1) % len(nodes)]) for i in range(len(nodes)))
    return Cycle(tuple(nodes), edges, math.fsum(weight[e] for e in edge_ids))
