"""Seeded SLAM-like map graphs and operation sequences, for tests and benchmarks.

Robots random-walk in a bounded park, one node (local map) per step, so places
are revisited: a revisit becomes a loop closure (``add_edge``) or a fusion of
the two maps (``fuse``, in one graph or across robots' graphs). Weights are the
Euclidean distances between node positions, so they are generic (no ties).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field
from typing import Hashable

import networkx as nx

from ..checks import is_integer, is_positive_real
from .basis import CycleBasis

__all__ = ["SlamWorld", "slam_graph", "corridor_graph", "build_incrementally"]


def _count(value: object, name: str, least: int) -> int:
    """``value`` as an int >= ``least``; ValueError naming ``name`` otherwise (a bool is no count)."""
    if not is_integer(value) or value < least:
        raise ValueError(f"{name} must be an integer >= {least}, got {value!r}")
    return int(value)


def _positive(value: object, name: str) -> float:
    """``value`` as a finite float > 0; ValueError naming ``name`` otherwise."""
    if not is_positive_real(value):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


@dataclass
class SlamWorld:
    """A park with robots driving a :class:`CycleBasis` through SLAM-like operations.

    Parameters
    ----------
    seed : int
        Seed of the world's own ``random.Random``.
    robots : int
        Number of robots (graphs).
    park : float
        Side of the square park, metres.
    step : tuple[float, float]
        Range of the distance between consecutive maps.
    revisit_radius : float
        Two maps closer than this are the same place.

    Examples
    --------
    >>> w = SlamWorld(seed=1, robots=2)
    >>> ops = [w.random_op() for _ in range(60)]
    >>> w.basis.check()
    >>> len(w.basis) > 10
    True
    """

    seed: int = 0
    robots: int = 1
    park: float = 30.0
    step: tuple[float, float] = (1.0, 3.0)
    revisit_radius: float = 2.5
    p_fuse: float = 0.3
    p_cross: float = 0.5
    p_edge_fuse: float = 0.04
    basis: CycleBasis = field(default_factory=CycleBasis)

    def __post_init__(self) -> None:
        _count(self.robots, "SlamWorld: robots", 1)  # 0 failed at the first random_op (empty randrange)
        self.rng = random.Random(self.seed)
        self.pos: dict[Hashable, tuple[float, float]] = {}
        self.head: dict[int, Hashable] = {}
        self.heading: dict[int, float] = {}
        self.count = 0
        for r in range(self.robots):
            self._start(r)

    def _start(self, r: int) -> None:
        key = (r, 0)
        self.count += 1
        self.basis.add_node(key, priority=r)
        self.pos[key] = (self.rng.uniform(0, self.park), self.rng.uniform(0, self.park))
        self.head[r] = key
        self.heading[r] = self.rng.uniform(-math.pi, math.pi)

    def dist(self, a: Hashable, b: Hashable) -> float:
        """Euclidean distance of two places, at least 0.05 (an edge weight must be positive)."""
        (x1, y1), (x2, y2) = self.pos[a], self.pos[b]
        return max(math.hypot(x1 - x2, y1 - y2), 0.05)

    def _fused_weights(self, u: Hashable, v: Hashable) -> dict[Hashable, float]:
        nbrs = (set(self.basis.neighbors(u)) | set(self.basis.neighbors(v))) - {u, v}
        # survivor position is unknown until fuse returns: both are within the revisit radius
        return {x: min(self.dist(u, x), self.dist(v, x)) for x in nbrs}

    def _fuse(self, u: Hashable, v: Hashable, reweight: bool) -> tuple:
        weights = self._fused_weights(u, v) if reweight else None
        s = self.basis.fuse(u, v, weights=weights)
        gone = v if s == u else u
        for r, h in self.head.items():
            if h == gone:
                self.head[r] = s
        del self.pos[gone]
        return ("fuse", u, v, s)

    def random_op(self) -> tuple:
        """Apply one random operation to ``basis`` and return its description."""
        rng = self.rng
        b = self.basis
        if rng.random() < self.p_edge_fuse and len(b) > 3:
            # fuse the two ends of a random edge (a branch or a chord), roots included
            u = rng.choice(b.nodes())
            nb = b.neighbors(u)
            if nb:
                return self._fuse(u, rng.choice(nb), reweight=rng.random() < 0.7)
        r = rng.randrange(self.robots)
        h = self.head[r]
        th = self.heading[r] + rng.gauss(0.0, 0.8)
        d = rng.uniform(*self.step)
        x, y = self.pos[h]
        nx_, ny_ = x + d * math.cos(th), y + d * math.sin(th)
        if not (0 <= nx_ <= self.park and 0 <= ny_ <= self.park):
            th += math.pi
            nx_, ny_ = x + d * math.cos(th), y + d * math.sin(th)
            nx_, ny_ = min(max(nx_, 0.0), self.park), min(max(ny_, 0.0), self.park)
        self.heading[r] = th
        key = (r, self.count)
        self.count += 1
        self.pos[key] = (nx_, ny_)
        b.add_node(key, parent=h, weight=self.dist(h, key))
        self.head[r] = key
        near = [
            n for n in self.pos
            if n != key and n != h and math.hypot(self.pos[n][0] - nx_, self.pos[n][1] - ny_) < self.revisit_radius
        ]
        if not near:
            return ("node", key, h)
        other = rng.choice(near)
        same = b.root(other) == b.root(key)
        if not same:
            if rng.random() < self.p_cross:
                return self._fuse(key, other, reweight=rng.random() < 0.5)
            return ("node", key, h)
        if other in b.neighbors(key):
            return ("node", key, h)
        if rng.random() < self.p_fuse:
            return self._fuse(key, other, reweight=rng.random() < 0.8)
        b.add_edge(key, other, self.dist(key, other))
        return ("edge", key, other)


def slam_graph(n: int, cycles: int | None = None, seed: int = 0, density: float = 0.35) -> nx.Graph:
    """A connected SLAM-like graph with ``n`` nodes and about ``cycles`` loop closures.

    A random walk in a park sized so that the density of places stays constant
    (``density`` nodes per square metre), with loop closures to the nearest
    earlier place within reach. Default ``cycles = n // 5``.

    Examples
    --------
    >>> G = slam_graph(100, seed=3)
    >>> G.number_of_nodes(), G.number_of_edges() - G.number_of_nodes() + 1
    (100, 20)
    """
    n = _count(n, "slam_graph: n", 1)  # 0 and True made a graph of one node, -1 a math domain error
    density = _positive(density, "slam_graph: density")
    cycles = n // 5 if cycles is None else _count(cycles, "slam_graph: cycles", 0)
    rng = random.Random(seed)
    side = math.sqrt(n / density)
    G = nx.Graph()
    pos = [(side / 2, side / 2)]
    G.add_node(0)
    G.graph["side"] = side
    th = 0.0
    for i in range(1, n):
        th += rng.gauss(0.0, 0.6)
        d = rng.uniform(1.0, 2.0)
        x, y = pos[-1][0] + d * math.cos(th), pos[-1][1] + d * math.sin(th)
        if not (0 <= x <= side and 0 <= y <= side):
            th += math.pi
            x, y = min(max(pos[-1][0] + d * math.cos(th), 0), side), min(max(pos[-1][1] + d * math.sin(th), 0), side)
        pos.append((x, y))
        G.add_edge(i - 1, i, weight=max(math.hypot(x - pos[-2][0], y - pos[-2][1]), 0.05))
    # loop closures: pairs of places close in space but far along the walk
    cand = []
    cell: dict[tuple[int, int], list[int]] = {}
    for i, (x, y) in enumerate(pos):
        cell.setdefault((int(x // 3), int(y // 3)), []).append(i)
    for i, (x, y) in enumerate(pos):
        cx, cy = int(x // 3), int(y // 3)
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for j in cell.get((cx + dx, cy + dy), ()):
                    if j < i - 3:
                        dd = math.hypot(x - pos[j][0], y - pos[j][1])
                        if dd < 3.0:
                            cand.append((dd + rng.random() * 1e-6, j, i))
    rng.shuffle(cand)
    added = 0
    for dd, j, i in cand:
        if added >= cycles:
            break
        if not G.has_edge(i, j):
            G.add_edge(i, j, weight=max(dd, 0.05))
            added += 1
    for i, p in enumerate(pos):
        G.nodes[i]["pos"] = p
    return G


def build_incrementally(G: nx.Graph, upto: int | None = None, basis: CycleBasis | None = None) -> CycleBasis:
    """Replay a :func:`slam_graph` in time order: node i joins with branch (i-1, i),
    then its loop closures to earlier nodes arrive as ``add_edge`` calls.

    Examples
    --------
    >>> G = slam_graph(60, seed=1)
    >>> b = build_incrementally(G)
    >>> len(b.cycles()) == G.number_of_edges() - G.number_of_nodes() + 1
    True
    """
    total = G.number_of_nodes()
    if total == 0 or set(G.nodes) != set(range(total)):  # an empty graph gave a basis of node 0
        raise ValueError(f"build_incrementally: G must have nodes 0..n-1 (a slam_graph), got {total} nodes")
    n = total if upto is None else _count(upto, "build_incrementally: upto", 1)
    if n > total:  # was a KeyError part-way, the caller's basis half built
        raise ValueError(f"build_incrementally: upto {n} is more than the graph's {total} nodes")
    b = CycleBasis() if basis is None else basis
    b.add_node(0)
    for i in range(1, n):
        b.add_node(i, parent=i - 1, weight=G[i - 1][i]["weight"])
        for j in G[i]:
            if j < i - 1:
                b.add_edge(i, j, G[i][j]["weight"])
    return b


def corridor_graph(n: int, seed: int = 0, rung_every: float = 2.5) -> nx.Graph:
    """A robot driving down a corridor and back: every cycle is short.

    The walk goes out along one side (nodes ``0..n/2-1``, 1 m apart) and back
    along the other, 2 m away; on the way back it closes a loop with the place
    across about every ``rung_every`` maps (so about n/5 cycles by default). It
    isolates how update cost depends on the number of maps when cycle lengths
    are bounded (compare :func:`slam_graph`, whose largest cycles grow with n).

    Examples
    --------
    >>> G = corridor_graph(100, seed=1)
    >>> G.number_of_nodes(), 15 <= G.number_of_edges() - 99 <= 25
    (100, True)
    """
    n = _count(n, "corridor_graph: n", 2)  # -2 was an empty graph
    rung_every = _positive(rung_every, "corridor_graph: rung_every")  # 0 divided by zero, -1 gave no rungs
    rng = random.Random(seed)
    half = n // 2
    G = nx.Graph()
    pos = []
    for i in range(n):
        if i < half:
            pos.append((i * 1.0 + rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1)))
        else:
            j = n - 1 - i
            pos.append((j * 1.0 + rng.uniform(-0.1, 0.1), 2.0 + rng.uniform(-0.1, 0.1)))
    for i, p in enumerate(pos):
        G.add_node(i, pos=p)
    d = lambda a, b: max(math.hypot(pos[a][0] - pos[b][0], pos[a][1] - pos[b][1]), 0.05)
    for i in range(1, n):
        G.add_edge(i - 1, i, weight=d(i - 1, i))
    for i in range(half + 1, n):
        j = n - 1 - i
        if j < half - 1 and rng.random() < 1.0 / rung_every:
            G.add_edge(i, j, weight=d(i, j))
    return G
