"""The incremental minimum cycle basis of a forest of map graphs.

:class:`CycleBasis` keeps, for every graph of a forest (one graph per robot
until graphs fuse), a spanning tree rooted at the graph's first map, the chords,
and a minimum cycle basis ``C_1..C_N`` with witnesses ``S_1..S_N``, updated
incrementally and locally when a loop closure is added or two local maps are
fused (section III of Guerrero/Aragues et al., "Finding good cycle constraints
for large scale multi-robot SLAM"), and when two robots' graphs fuse
(section IV).

How this differs from the paper, and why
----------------------------------------
The structural steps follow the paper: a fusion of two nodes that are not
adjacent first adds a chord between them (III-A); a chord between them is
swapped with the branch of the node further from the root (III-B); the branch
is contracted, the survivor being the node nearer the root (III-C); parallel
pairs left by the contraction are eliminated, chord-chord (III-D) and
branch-chord (III-E), removing one edge and one basis cycle with the paper's
update of C and S; across graphs the bases are concatenated block-diagonally,
the higher-priority root is kept and the tree path from the other root to the
fused node is inverted (IV). Three things differ:

1. **Witnesses live in edge space.** ``S_j`` is a GF(2) vector over all edges,
   not only chords; two vectors that differ by a cut are the same functional on
   cycles. This makes the edge swap of III-B free (no change of C or S at all)
   and makes contraction local: a witness holding the contracted branch adds
   the star of the removed node, a cut, and stays the same functional. The
   paper's chord-coordinate matrices are still available from :meth:`matrices`
   (``S`` evaluated on the fundamental cycles), and :meth:`check` verifies them.
2. **S is kept as the full dual basis**, ``<S_j, C_k> = [j == k]`` for all j, k
   (the paper's loops over ``j < i`` and ``j > i`` do the same). With a dual
   basis the basis is minimum *iff* every ``C_k`` is a lightest cycle with
   ``<C, S_k> = 1`` (matroid exchange), in any order. That is the certificate
   the update restores.
3. **Step III-F is not exact as written; the update here is.** The paper
   searches, for each witness, only cycles through the fused node ``n_f``
   (plus earlier basis cycles kept in ``Candidates``). That misses the case
   where a fusion makes edges at ``n_f`` *heavier* (the caller recomputes
   distances after contraction; branch-chord elimination may keep the heavier
   edge): a cycle far from ``n_f`` that was never in the basis can then become
   lighter than the basis cycle through ``n_f``. Counterexample (kept as
   ``tests/test_mcb.py::test_regression_weight_increase_theta_graph``): three
   paths P1, P2, P3 between two nodes of weights 1, 2, 3; MCB = {P1+P2, P1+P3};
   a fusion on P1 raises its weight to 10; the MCB becomes {P2+P3, P1+P2} but
   P2+P3 does not pass through ``n_f``. Likewise a witness changed by
   ``S_j += S_i`` is a new functional whose lightest odd cycle can be anywhere.
   Here every witness is classified after the structural steps: unchanged
   functional and no heavier cycle -> only cycles through ``n_f`` can improve
   it, so a search from ``n_f`` on the signed graph, bounded by
   ``length(C_i)``, decides (the paper's local search). Which witnesses need
   it (the role of CycleSet/DSet) is decided exactly by one Dijkstra from
   ``n_f`` carrying every witness's parity potential as one GF(2) word: a
   cycle through ``n_f`` is the sum of the fundamental closed walks of its
   non-tree edges in that shortest-path tree, none heavier than the cycle
   (Horton), so a witness none of whose fundamental walks lighter than
   ``length(C_i)`` is odd has no lighter odd cycle through ``n_f``, and for
   the others the lightest odd fundamental walk, read off the same tree, has
   an odd loop no heavier than the lightest odd cycle through ``n_f``. Changed functional or heavier cycle -> a search
   from the witness's own edges, bounded by ``length(C_i)`` (local to the
   witness, not to ``n_f``); a lower bound per witness on its odd cycles that
   avoid ``n_f`` (``min`` over merged witnesses) tells the two cases apart. That
   bound starts from a floor kept per cycle across operations (its weight when it
   was created, replaced or certified by a global search; local searches only
   lower it): compared with the weight at the start of each operation instead,
   increases below ``REL_TOL`` added up, fusion after fusion, to a basis that was
   not minimum (``test_regression_weight_increases_below_the_tolerance_add_up``). A
   replacement ``C_i := C'`` updates every ``S_j`` with ``<C', S_j> = 1`` and
   queues it. Every replacement lowers the total weight, so the loop ends, and
   it ends with the certificate true for every cycle: the basis is minimum.

The search radius is also where the paper's CycleSet/DSet stop being local:
the ball around ``n_f`` has to reach half the length of the heaviest cycle it
cannot rule out. A cycle that the operation left untouched and that has edges on
no other basis cycle (private edges) is ruled out sooner. Whatever replaces it
must contain every one of its private edges (each is a witness of it on its
own), and its stretch between the first and the last of them, closed by the
arc of C_k that holds none, is an odd closed walk of the old graph, so no
lighter than C_k: a cycle through ``n_f`` that beats C_k must leave it across
one stretch between consecutive private edges and come back through ``n_f``,
``d1 + d2 < `` that stretch, d1 and d2 the distances from ``n_f`` to the two
nearest private edges (``CycleBasis._cycleset``). On the random-walk benchmark
at 3,000 maps the ball settles about 40% fewer nodes.

Witnesses are kept sparse: a witness is any edge vector with the right
inner products, so when ``C_k`` has an edge on no other basis cycle, ``S_k``
becomes that one edge (the same functional; the two differ by a cut), and
otherwise a dual path of shared edges to such a private edge (see
``CycleBasis._sparsify``). De Pina's updates otherwise make witnesses dense
(about N/2 edges on corridor graphs), and every later toggle, merge and copy
pays for it.

GF(2) vectors are Python ints over edge ids (ids of removed edges are reused
so the ints stay short); ``&`` and ``int.bit_count`` give inner products.
"""

from __future__ import annotations

import contextlib
import functools
import heapq
import math
import numbers
from typing import Any, Callable, Hashable, Iterable, Iterator, Mapping, SupportsFloat, TypeVar

import networkx as nx
import numpy as np

from ..errors import GraphError, IncompleteUpdateError, UnknownKeyError
from ._search import MAX_WEIGHT, REL_TOL, bits, decompose, lightest_odd_loop, mask_of, min_odd_cycle
from .cycle import Cycle, cycle_from_edges

__all__ = ["CycleBasis"]

#: CycleBasis tables whose values are containers changed in place (``copy`` copies each value).
_NESTED = frozenset({"_adj", "_children", "_S", "_edge_cycles"})

#: ``CycleBasis._private_gap``: the longest stretch between private edges, their ends, those nodes.
_Gap = tuple[float, tuple[tuple[Hashable, Hashable], ...], frozenset]

#: ``CycleBasis._cycleset``: the ball size from which the witnesses of light cycles are masked off,
#: and the share of 2d below which a cycle counts as light at distance d (a walk met there weighs
#: at least 2d; the margin is far beyond float rounding).
_LIVE_FROM = 128
_LIVE_CUT = 1.99

_STAT_KEYS = ("settled", "filter_settled", "reexamined", "witnesses_updated", "cycles_replaced")


class _ExactSum:
    """A running sum of floats without round-off (Shewchuk's partials, as in ``math.fsum``).

    The basis weight is updated by differences on every operation; a plain float
    would drift (and swallow small cycles next to very heavy ones).
    """

    __slots__ = ("partials",)

    def __init__(self) -> None:
        self.partials: list[float] = []

    def add(self, x: float) -> None:
        i = 0
        partials = self.partials
        for y in partials:
            if abs(x) < abs(y):
                x, y = y, x
            hi = x + y
            lo = y - (hi - x)
            if lo:
                partials[i] = lo
                i += 1
            x = hi
        partials[i:] = [x]

    def value(self) -> float:
        return math.fsum(self.partials)

    def __getstate__(self) -> list[float]:  # pickle protocols 0 and 1 need it with __slots__
        return self.partials

    def __setstate__(self, partials: list[float]) -> None:
        self.partials = list(partials)

    def copy(self) -> "_ExactSum":
        new = _ExactSum()
        new.partials = list(self.partials)
        return new


def _weight_levels(cw: Mapping[int, float]) -> tuple[dict[int, int], dict[int, int]]:
    """``CycleBasis``'s index of cycle weights by binary exponent, built from scratch:
    (cycle id -> ``math.frexp`` exponent of its weight, exponent -> mask of those ids)."""
    level = {c: math.frexp(w)[1] for c, w in cw.items()}
    levels: dict[int, int] = {}
    for c, x in level.items():
        levels[x] = levels.get(x, 0) | 1 << c
    return level, levels


def _require(condition: object, message: str) -> None:
    """``check()``'s assertion: raised explicitly so ``python -O`` keeps it."""
    if not condition:
        raise AssertionError(message)


def _as_float(value: Any, what: str, name: str) -> float:
    """``float(value)`` of a real number, or a GraphError naming ``name`` (neither
    ``bool`` nor a string of digits is a number here)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise GraphError(f"{what}: {name} {value!r} is not a number")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        raise GraphError(f"{what}: {name} {value!r} is not a finite number") from None


def _valid_weight(w: Any, what: str) -> float:
    x = _as_float(w, what, "weight")
    if math.isnan(x) or math.isinf(x) or x <= 0.0:
        raise GraphError(f"{what}: weight must be finite and > 0, got {w!r}")
    if x > MAX_WEIGHT:
        raise GraphError(f"{what}: weight must be at most {MAX_WEIGHT:g} (sums of weights must stay finite), got {w!r}")
    return x


_F = TypeVar("_F", bound=Callable[..., Any])


def _usable(fn: _F) -> _F:
    """``fn`` refuses to run on a basis an update left part-way (:class:`IncompleteUpdateError`)."""

    @functools.wraps(fn)
    def guarded(self: "CycleBasis", *args: Any, **kwargs: Any) -> Any:
        if self._broken is not None:
            raise IncompleteUpdateError(
                f"CycleBasis.{fn.__name__}: {self._broken}, so the basis is inconsistent; "
                "restore a copy() taken before the update, or rebuild it"
            )
        return fn(self, *args, **kwargs)

    return guarded  # type: ignore[return-value]


class CycleBasis:
    """Minimum cycle basis of a forest of map graphs, updated incrementally.

    Nodes are local maps (any hashable key), edges relative transforms between
    their references, weights distances. Each graph has a spanning tree rooted
    at its first node; edges are ``"branch"`` (tree) or ``"chord"``.

    Examples
    --------
    >>> b = CycleBasis()
    >>> b.add_node("a")
    >>> for p, k in zip("abcde", "bcdef"):
    ...     b.add_node(k, parent=p, weight=1.0)
    >>> b.add_edge("f", "a", 1.0)          # a loop closure: one hexagon
    >>> [c.weight for c in b.cycles()]
    [6.0]
    >>> b.add_edge("a", "d", 2.5)          # a shortcut splits it
    >>> sorted(c.weight for c in b.cycles())
    [5.5, 5.5]
    >>> b.fuse("a", "d")                   # a and d are the same place
    'a'
    >>> sorted(c.nodes for c in b.cycles())
    [('a', 'b', 'c'), ('a', 'e', 'f')]
    >>> b.check()

    Notes
    -----
    After every call the basis is a minimum cycle basis of every graph (see the
    module docstring for the certificate and how it differs from the paper), up
    to float ties: every weight comparison (here and in ``depina``) allows a
    relative ``REL_TOL`` = 1e-12, so two cycles whose weights differ by less
    than that are equal for the basis (float sums of the same edges in another
    order differ by less; with 1e-9 weights 1e-10 apart were taken for ties).
    ``add_node`` is O(1). ``add_edge`` and ``fuse`` cost a bounded Dijkstra
    around the changed node plus one bounded odd-cycle search per witness that
    can change; on SLAM graphs whose basis cycles are short that work is local
    (see ``stats`` and ``scripts/bench_mcb.py``). Fusions also shift the depths
    of the swapped or contracted subtree, O(size of that subtree); a fusion of
    two graphs re-hangs the absorbed graph, O(its size).

    A call refused for its arguments changes nothing. An update that stops
    part-way (an exception from inside, such as ``KeyboardInterrupt``) is not
    undone: the basis then refuses every call with
    :class:`~mrslam.errors.IncompleteUpdateError` (``check()`` with
    ``AssertionError``); take a ``copy()`` first where an update may be
    interrupted (:class:`~mrslam.manager.MapManager` does).

    ``stats`` counts the local work of the last call (reset by each): nodes
    settled by the searches (``settled``, ``filter_settled``), cycles
    re-examined, witnesses updated, cycles replaced.
    """

    #: What stopped part-way, once an update raised after it began changing the tables
    #: (a class default: a basis pickled before the flag existed reads None).
    _broken: str | None = None

    def __init__(self) -> None:
        self._adj: dict[Hashable, dict[Hashable, int]] = {}
        self._ends: dict[int, tuple[Hashable, Hashable]] = {}
        self._w: dict[int, float] = {}
        self._branches: set[int] = set()
        self._free: list[int] = []
        self._next_eid = 0
        self._parent: dict[Hashable, Hashable | None] = {}
        self._children: dict[Hashable, set[Hashable]] = {}
        self._depth: dict[Hashable, int] = {}
        self._gid: dict[Hashable, int] = {}
        self._graphs: dict[int, dict[str, Any]] = {}
        self._next_gid = 0
        self._C: dict[int, int] = {}
        self._S: dict[int, set[int]] = {}  # witness id -> edge ids (sparse toggles)
        self._cw: dict[int, float] = {}
        self._cobj: dict[int, Cycle] = {}
        self._cfree: list[int] = []
        self._next_cid = 0
        self._edge_cycles: dict[int, set[int]] = {}
        self._cedges: dict[int, tuple[int, ...]] = {}  # cycle id -> its edge ids (a cache)
        # edge id -> GF(2) vector over cycle ids of the witnesses holding the edge
        self._edge_wmask: dict[int, int] = {}
        self._total = _ExactSum()
        self._maxheap: list[tuple[float, int]] = []
        # binary exponent (math.frexp) of a cycle's weight -> the mask of those cycles' ids, and
        # cycle id -> exponent: which cycles are heavier than a bound, for ``_cycleset``
        self._levels: dict[int, int] = {}
        self._level: dict[int, int] = {}
        self.stats: dict[str, int] = {k: 0 for k in _STAT_KEYS}
        # True reproduces the paper's III-F scope (only cycles through n_f are searched
        # for unchanged witnesses, even when a cycle got heavier); kept so the
        # counterexample in the module docstring stays demonstrable in the tests.
        self._paper_scope_only = False
        # per-operation scratch
        self._old_w: dict[int, float] = {}
        self._s_changed: set[int] = set()
        # lb[c]: every odd cycle of S_c that avoids the operation's center weighs at least lb[c]
        self._lb: dict[int, float] = {}
        # floor[c], kept across operations: every odd cycle of S_c weighs at least about floor[c]
        # (set to C_c's weight when C_c is created, replaced or certified by a global search;
        # lowered, never raised, by the local searches). C_c heavier than it by more than REL_TOL
        # gets the global search: against the weight at the start of each operation instead,
        # increases below REL_TOL added up, fusion after fusion, to a basis that was not minimum
        # (tests/test_mcb.py::test_regression_weight_increases_below_the_tolerance_add_up)
        self._floor: dict[int, float] = {}
        self._ball: dict | None = None  # the last CycleSet Dijkstra, reused by the searches
        self._dirty: set[int] = set()
        self._touched: set[int] = set()  # witnesses toggled by this operation
        self._sparse_len: dict[int, int] = {}  # witness size after its last dual-path search
        # cycle id -> (longest stretch between private edges, their ends, those nodes) or None
        # (_private_stretches, read through _private_gap)
        self._gaps: dict[int, _Gap | None] = {}

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Unpickle; a basis pickled before ``_floor`` existed takes each cycle's weight as its floor
        (what the certificate it was pickled with says, up to REL_TOL)."""
        self.__dict__.update(state)
        if "_floor" not in state:
            self._floor = dict(self._cw)
        if "_gaps" not in state:
            self._gaps = {}
        if "_levels" not in state:
            self._level, self._levels = _weight_levels(self._cw)

    def __copy__(self) -> "CycleBasis":
        """``copy.copy`` is :meth:`copy` (a shallow copy would share the tables, then corrupt them)."""
        return self.copy()

    @contextlib.contextmanager
    def _updating(self, what: Callable[[], str]) -> Iterator[None]:
        """Mark the basis broken if the block raises: its tables may be half changed."""
        try:
            yield
        except BaseException as exc:
            self._broken = f"{what()} stopped part-way ({type(exc).__name__})"
            raise

    # ------------------------------------------------------------------ reads
    @_usable
    def __contains__(self, key: Hashable) -> bool:
        """Whether ``key`` is a node."""
        return key in self._adj

    @_usable
    def __len__(self) -> int:
        """The number of nodes."""
        return len(self._adj)

    @_usable
    def nodes(self) -> list[Hashable]:
        """All nodes, in insertion order."""
        return list(self._adj)

    @_usable
    def cycles(self, root: Hashable | None = None) -> list[Cycle]:
        """The basis cycles (of one graph if ``root``, its root or any of its nodes, is given), lightest first."""
        cids = self._cids(root)
        return [self._cobj[c] for c in cids]

    @_usable
    def cycles_within(self, nodes: Iterable[Hashable]) -> list[Cycle]:
        """The basis cycles whose nodes all lie in ``nodes``, lightest first.

        The same cycles, in the same order, as ``[c for c in b.cycles() if
        set(c.nodes) <= set(nodes)]``, found locally: through the edges among
        ``nodes`` (the constraints a regional map of those nodes can use).
        O(sum of the lengths of the cycles through those edges), whatever the
        size of the rest of the graph.

        Raises
        ------
        UnknownKeyError
            A node is not in the basis (named in the message).
        TypeError
            ``nodes`` is not an iterable of keys, or is one ``str`` or ``bytes``
            (whose characters are not meant as keys: pass ``["r1:5"]`` for one).

        Examples
        --------
        >>> b = CycleBasis()
        >>> b.add_node(0); b.add_node(1, parent=0, weight=1.0); b.add_node(2, parent=1, weight=1.0)
        >>> b.add_node(3, parent=2, weight=5.0); b.add_edge(0, 2, 1.0); b.add_edge(0, 3, 5.0)
        >>> [c.nodes for c in b.cycles_within([0, 1, 2])]
        [(0, 1, 2)]
        >>> len(b.cycles_within([0, 1, 2, 3])), len(b.cycles_within([0, 3]))
        (2, 0)
        >>> b.cycles_within(2)
        Traceback (most recent call last):
        ...
        TypeError: cycles_within: nodes must be an iterable of node keys, got int 2
        """
        if isinstance(nodes, (str, bytes)) or not isinstance(nodes, Iterable):
            what = "one " + type(nodes).__name__ if isinstance(nodes, (str, bytes)) else type(nodes).__name__
            raise TypeError(f"cycles_within: nodes must be an iterable of node keys, got {what} {nodes!r}")
        inside = set()
        for x in nodes:
            inside.add(self._need(x))
        adj, ec = self._adj, self._edge_cycles
        found: set[int] = set()
        for x in inside:
            for y, e in adj[x].items():
                if y in inside:
                    found.update(ec.get(e, ()))
        cobj = self._cobj
        keep = [c for c in found if inside.issuperset(cobj[c].nodes)]
        keep.sort(key=lambda c: (self._cw[c], c))
        return [cobj[c] for c in keep]

    @_usable
    def weight(self, root: Hashable | None = None) -> float:
        """Total weight of the basis (of one graph if ``root``, its root or any of its nodes, is given)."""
        if root is None:
            return self._total.value()
        return math.fsum(self._cw[c] for c in self._cids(root))

    @_usable
    def graph(self) -> nx.Graph:
        """The map graph as a new ``networkx.Graph`` (attributes ``weight``, ``kind``)."""
        G = nx.Graph()
        G.add_nodes_from(self._adj)
        for e, (u, v) in self._ends.items():
            G.add_edge(u, v, weight=self._w[e], kind="branch" if e in self._branches else "chord")
        return G

    @_usable
    def chords(self) -> list[tuple[Hashable, Hashable]]:
        """Chord edges ``(u, v)``."""
        return [self._ends[e] for e in sorted(self._ends) if e not in self._branches]

    @_usable
    def root(self, key: Hashable) -> Hashable:
        """Root (first map, kept through graph fusions) of the graph holding ``key``."""
        self._need(key)
        return self._graphs[self._gid[key]]["root"]

    @_usable
    def parent(self, key: Hashable) -> Hashable | None:
        """Parent of ``key`` in its graph's spanning tree (``None`` for a root)."""
        self._need(key)
        return self._parent[key]

    @_usable
    def depth(self, key: Hashable) -> int:
        """Number of branches between ``key`` and its root."""
        self._need(key)
        return self._depth[key]

    @_usable
    def graphs(self) -> list[Hashable]:
        """Roots of the graphs, highest priority first."""
        gs = sorted(self._graphs.values(), key=lambda g: g["rank"])
        return [g["root"] for g in gs]

    @_usable
    def members(self, root: Hashable) -> set[Hashable]:
        """Nodes of the graph of ``root`` (its root or any of its nodes)."""
        self._need(root)
        return set(self._graphs[self._gid[root]]["nodes"])

    @_usable
    def neighbors(self, key: Hashable) -> list[Hashable]:
        """Nodes adjacent to ``key``."""
        self._need(key)
        return list(self._adj[key])

    @_usable
    def edge_weight(self, u: Hashable, v: Hashable) -> float:
        """Weight of the edge ``u``-``v`` (KeyError if there is none)."""
        self._need(u)
        self._need(v)
        if v not in self._adj[u]:
            raise UnknownKeyError(f"no edge between {u!r} and {v!r}")
        return self._w[self._adj[u][v]]

    @_usable
    def edge_kind(self, u: Hashable, v: Hashable) -> str:
        """``"branch"`` or ``"chord"`` for the edge ``u``-``v``."""
        self.edge_weight(u, v)
        return "branch" if self._adj[u][v] in self._branches else "chord"

    @_usable
    def matrices(self, root: Hashable | None = None) -> tuple[list[tuple], np.ndarray, np.ndarray]:
        """The paper's representation: chords ``Ch`` and the N x N matrices C and S.

        Row i is chord ``Ch[i]``; column j is basis cycle j (in the order of
        :meth:`cycles`). ``C[i, j] = 1`` when cycle j uses chord i; ``S[i, j]`` is
        witness j in chord coordinates (its value on the fundamental cycle of
        chord i). ``S.T @ C = I`` over GF(2).
        """
        cids = self._cids(root)
        if root is None:
            chord_ids = [e for e in sorted(self._ends) if e not in self._branches]
        else:
            g = self._gid[self._need(root)]
            chord_ids = [
                e for e in sorted(self._ends) if e not in self._branches and self._gid[self._ends[e][0]] == g
            ]
        n = len(chord_ids)
        C = np.zeros((n, len(cids)), dtype=np.uint8)
        S = np.zeros((n, len(cids)), dtype=np.uint8)
        smask = [mask_of(self._S[c]) for c in cids]
        cmask = [self._C[c] for c in cids]
        for i, e in enumerate(chord_ids):
            fc = self._fundamental_mask(e)
            C[i] = [(m >> e) & 1 for m in cmask]
            S[i] = [(m & fc).bit_count() & 1 for m in smask]
        return [self._ends[e] for e in chord_ids], C, S

    @_usable
    def copy(self) -> "CycleBasis":
        """An independent copy (for what-if updates and undo); O(n + m + N).

        Flat tables are copied by ``dict.copy`` (C speed); only the per-node and
        per-edge containers that are changed in place are copied one by one.
        """
        new = CycleBasis.__new__(CycleBasis)
        d = new.__dict__
        for k, v in self.__dict__.items():
            if k in _NESTED:
                v = {a: x.copy() for a, x in v.items()}
            elif isinstance(v, (dict, list, set, _ExactSum)):
                v = v.copy()
            d[k] = v
        d["_graphs"] = {g: {**info, "nodes": set(info["nodes"])} for g, info in self._graphs.items()}
        d["_ball"] = None  # per-operation scratch
        d["_broken"] = None  # in the copy's own dict: the manager's in-place restore must clear it
        return new

    # ------------------------------------------------------------- mutations
    @_usable
    def add_node(
        self,
        key: Hashable,
        parent: Hashable | None = None,
        weight: SupportsFloat | None = None,
        priority: SupportsFloat | None = None,
    ) -> None:
        """Add a local map.

        With no ``parent`` the node starts a new graph rooted at it, ranked by
        ``priority`` (smaller = higher priority; default: order of creation).
        With a ``parent`` the node joins the parent's graph through the branch
        ``parent``-``key`` of the given ``weight``. The basis does not change.

        Raises
        ------
        ValueError
            Duplicate key, an unhashable key or one that is not equal to itself (a NaN), a parent
            without a weight (or a weight without a parent), a weight that is
            not finite and positive (or above ``MAX_WEIGHT``), a priority given
            with a parent.
        KeyError
            Unknown parent.
        """
        try:
            hash(key)
        except TypeError:
            raise GraphError(f"add_node: a node key must be hashable, got {key!r} ({type(key).__name__})") from None
        if key is None:
            raise GraphError("add_node: None cannot be a node key (parent=None means no parent)")
        try:
            unequal = bool(key != key)
        except Exception:  # an __eq__/__ne__ that does not give a truth value
            unequal = True
        if unequal:  # a NaN: the basis compares keys with ==, which it would always fail
            raise GraphError(f"add_node: {key!r} is not equal to itself (a NaN?), so it cannot be a node key")
        if key in self._adj:
            raise GraphError(f"add_node: node {key!r} already exists")
        if parent is None:
            if weight is not None:
                raise GraphError(f"add_node({key!r}): a weight needs a parent")
            if priority is not None:
                pr = _as_float(priority, f"add_node({key!r})", "priority")
                if not math.isfinite(pr):
                    raise GraphError(f"add_node({key!r}): priority must be finite, got {priority!r}")
            with self._updating(lambda: f"add_node({key!r})"):
                self._reset_stats()
                seq = self._next_gid
                self._next_gid += 1
                rank = (pr if priority is not None else float(seq), seq)
                self._graphs[seq] = {"root": key, "rank": rank, "nodes": {key}}
                self._adj[key] = {}
                self._parent[key] = None
                self._children[key] = set()
                self._depth[key] = 0
                self._gid[key] = seq
            return
        self._need(parent)
        if weight is None:
            raise GraphError(f"add_node({key!r}, parent={parent!r}): a parent needs a branch weight")
        if priority is not None:
            raise GraphError(f"add_node({key!r}): priority applies to a new graph (no parent) only")
        w = _valid_weight(weight, f"add_node({key!r}, parent={parent!r})")
        with self._updating(lambda: f"add_node({key!r}, parent={parent!r})"):
            self._reset_stats()
            g = self._gid[parent]
            self._adj[key] = {}
            self._parent[key] = parent
            self._children[key] = set()
            self._children[parent].add(key)
            self._depth[key] = self._depth[parent] + 1
            self._gid[key] = g
            self._graphs[g]["nodes"].add(key)
            e = self._new_edge(parent, key, w)
            self._branches.add(e)

    @_usable
    def add_edge(self, u: Hashable, v: Hashable, weight: SupportsFloat) -> None:
        """Add a loop closure: a chord ``u``-``v`` between two nodes of one graph.

        The new cycle space dimension is N + 1; the basis gains the lightest
        cycle through the chord and is then repaired around ``u`` to a minimum
        cycle basis again (only cycles through the new edge can enter).

        Raises
        ------
        KeyError
            Unknown node.
        ValueError
            ``u == v``, nodes of different graphs, already adjacent nodes, or a
            weight that is not finite and positive (or above ``MAX_WEIGHT``).
        """
        self._need(u)
        self._need(v)
        if u is v or u == v:
            raise GraphError(f"add_edge: self-loop at {u!r}")
        if self._gid[u] != self._gid[v]:
            raise GraphError(
                f"add_edge: {u!r} and {v!r} are in different graphs (roots {self.root(u)!r}, "
                f"{self.root(v)!r}); use fuse() to join graphs"
            )
        if v in self._adj[u]:
            raise GraphError(f"add_edge: {u!r} and {v!r} are already adjacent")
        w = _valid_weight(weight, f"add_edge({u!r}, {v!r})")
        with self._updating(lambda: f"add_edge({u!r}, {v!r})"):
            self._begin()
            e = self._new_edge(u, v, w)
            self._add_cycle_for_chord(e, u)
            self._repair(u, new_cycles=True)
            self._end()

    @_usable
    def fuse(self, u: Hashable, v: Hashable, weights: Mapping[Any, SupportsFloat] | None = None) -> Hashable:
        """Fuse local maps ``u`` and ``v`` into one node and return the survivor.

        Same graph: the paper's steps III-A..F (chord, edge swap with the branch
        of the node further from the root, branch contraction, elimination of
        parallel pairs, local repair); the survivor is the node nearer the root
        (fewer branches from it; at equal depth, ``u``). Different graphs: section IV; the survivor is the node of the
        higher-priority graph, whose root is kept; the other graph's tree path
        from its root to the fused node is inverted; the bases concatenate.

        Parameters
        ----------
        u, v : hashable
            The two nodes.
        weights : mapping, optional
            New weights of edges from the fused node to the named neighbours
            (after contraction). Unnamed edges keep their weight; a parallel pair
            left by the contraction becomes one edge (the branch where there is
            one) with the named weight, else the smaller of the two.

        Raises
        ------
        KeyError
            Unknown node.
        ValueError
            ``u == v``, a ``weights`` key that is not adjacent to the fused node
            after contraction, or an invalid weight.
        """
        self._need(u)
        self._need(v)
        if u is v or u == v:
            raise GraphError(f"fuse: cannot fuse {u!r} with itself")
        new_w: dict[Hashable, float] = {}
        if weights is not None and not isinstance(weights, Mapping):
            raise GraphError(
                f"fuse({u!r}, {v!r}): weights must map neighbours to weights, got {type(weights).__name__} {weights!r}"
            )
        if weights:
            after = (set(self._adj[u]) | set(self._adj[v])) - {u, v}
            for x, wx in dict(weights).items():
                if x not in after:
                    raise GraphError(
                        f"fuse({u!r}, {v!r}): weights names {x!r}, which is not adjacent to the fused node"
                    )
                new_w[x] = _valid_weight(wx, f"fuse({u!r}, {v!r}) weight to {x!r}")
        with self._updating(lambda: f"fuse({u!r}, {v!r})"):
            self._begin()
            if self._gid[u] == self._gid[v]:
                survivor = self._fuse_same(u, v, new_w)
            else:
                survivor = self._fuse_graphs(u, v, new_w)
            self._end()
        return survivor

    # ------------------------------------------------------------ invariants
    def check(self, minimum: bool = False) -> None:
        """Raise ``AssertionError`` if an invariant is broken.

        Checks: the trees span their graphs (parent links are branches, depths
        consistent, one root per graph, ``n - #graphs`` branches); every cycle is
        a simple cycle of the graph with the stored weight; N = m - n + c;
        ``<S_j, C_k> = 0`` for ``k != j`` and ``<S_j, C_j> = 1`` (so in particular
        the paper's ``k < j`` conditions); the chord-coordinate matrices of
        :meth:`matrices` satisfy ``S.T C = I`` (up to 400 cycles: it builds them
        densely); the indexes agree with the vectors; every cycle has a floor no
        higher than its weight. With ``minimum=True`` also
        that the total weight of each graph's basis is that of :func:`~mrslam.mcb.depina`
        on the same graph (a batch computation: the test of minimality).
        A basis an update left part-way fails at once.
        """
        _require(self._broken is None, f"{self._broken}: the basis is inconsistent")
        n = len(self._adj)
        m = len(self._ends)
        _require(len(self._branches) == n - len(self._graphs), "branch count != n - graphs")
        for x in self._adj:
            p = self._parent[x]
            g = self._graphs[self._gid[x]]
            _require(x in g["nodes"], f"{x!r} missing from its graph")
            if p is None:
                _require(g["root"] == x, f"{x!r} has no parent but is not its graph's root")
                _require(self._depth[x] == 0, 'invariant broken')
            else:
                _require(p in self._adj[x], f"parent link {x!r}->{p!r} is not an edge")
                _require(self._adj[x][p] in self._branches, f"parent link {x!r}->{p!r} is not a branch")
                _require(self._gid[p] == self._gid[x], 'invariant broken')
                _require(self._depth[x] == self._depth[p] + 1, f"depth of {x!r} inconsistent")
                _require(x in self._children[p], 'invariant broken')
            for y, e in self._adj[x].items():
                _require(self._adj[y][x] == e and set(self._ends[e]) == {x, y}, f"edge {x!r}-{y!r} corrupt")
        for g in self._graphs.values():
            _require(self._parent[g["root"]] is None, 'invariant broken')
        _require(set(self._cedges) <= set(self._C), "edge cache holds a removed cycle")
        ncomp = len(self._graphs)
        _require(len(self._C) == m - n + ncomp, f"{len(self._C)} cycles, expected m - n + c = {m - n + ncomp}")
        cids = list(self._C)
        for c in cids:
            es = bits(self._C[c])
            _require(es, "empty cycle")
            _require(c in self._cobj, "cycle object missing")
            _require(self._cedges.get(c, tuple(es)) == tuple(es), "cycle edge cache stale")
            deg: dict = {}
            for e in es:
                _require(e in self._ends, "cycle uses a removed edge")
                for x in self._ends[e]:
                    deg[x] = deg.get(x, 0) + 1
            _require(all(d == 2 for d in deg.values()), f"cycle {self._cobj[c].nodes} is not simple")
            obj = cycle_from_edges(es, self._ends, self._w)
            _require(len(obj.nodes) == len(es), "cycle is not connected")
            _require(math.isclose(obj.weight, self._cw[c], rel_tol=1e-9, abs_tol=0.0), "stored cycle weight stale")
            _require(self._cobj[c].edge_set() == obj.edge_set(), "Cycle object stale")
            _require(math.isclose(self._cobj[c].weight, obj.weight, rel_tol=1e-9, abs_tol=0.0), "Cycle weight stale")
            for e in es:
                _require(c in self._edge_cycles.get(e, ()), "edge->cycle index stale")
            for e in self._S[c]:
                _require(e in self._ends, "witness uses a removed edge")
                _require((self._edge_wmask.get(e, 0) >> c) & 1, "edge->witness index stale")
        _require(self._floor.keys() == self._C.keys(), "a cycle without its floor (or a floor without its cycle)")
        _require(all(self._floor[c] <= self._cw[c] for c in cids), "a cycle's floor above its weight")
        _require((self._level, self._levels) == _weight_levels({c: self._cw[c] for c in cids}), "weight-level index stale")
        for c, cached in list(self._gaps.items()):
            _require(c in self._C, "private-gap cache holds a removed cycle")
            _require(self._private_stretches(c) == cached, "private-gap cache stale")
        smask = {j: mask_of(self._S[j]) for j in cids}
        for j in cids:
            for k in cids:
                ip = (smask[j] & self._C[k]).bit_count() & 1
                _require(ip == (1 if j == k else 0), "witnesses are not the dual basis of the cycles")
        exact = math.fsum(self._cw.values())
        _require(math.isclose(self._total.value(), exact, rel_tol=1e-12, abs_tol=0.0), "total stale")
        if len(cids) <= 400:
            _, C, S = self.matrices()
            if C.size:
                prod = (S.T.astype(np.int64) @ C.astype(np.int64)) % 2
                _require(np.array_equal(prod, np.eye(len(cids), dtype=np.int64)), "S^T C != I in chord coordinates")
        if minimum:
            from .depina import depina

            graph = self.graph()
            for info in self._graphs.values():
                root = info["root"]
                batch = math.fsum(c.weight for c in depina(graph.subgraph(info["nodes"])))
                ours = self.weight(root)
                _require(math.isclose(ours, batch, rel_tol=1e-9, abs_tol=0.0),
                         f"the basis of graph {root!r} weighs {ours!r}, a minimum one {batch!r}")

    # ------------------------------------------------------------- internals
    def _need(self, key: Hashable) -> Hashable:
        try:
            present = key in self._adj
        except TypeError:
            raise UnknownKeyError(f"unknown node {key!r} (unhashable)") from None
        if not present:
            raise UnknownKeyError(f"unknown node {key!r}")
        return key

    def _cids(self, root: Hashable | None) -> list[int]:
        if root is None:
            cids = list(self._C)
        else:
            g = self._gid[self._need(root)]
            cids = [c for c in self._C if self._gid[self._ends[self._C[c].bit_length() - 1][0]] == g]
        cids.sort(key=lambda c: (self._cw[c], c))
        return cids

    def _reset_stats(self) -> None:
        self.stats = {k: 0 for k in _STAT_KEYS}

    def _begin(self) -> None:
        self._reset_stats()
        self._old_w = {}
        self._s_changed = set()
        self._lb = {}
        self._dirty = set()
        self._touched = set()

    def _end(self) -> None:
        floor, cw = self._floor, self._cw
        for c in self._dirty | self._lb.keys() | self._old_w.keys():
            if c in cw:  # what this operation certified, never more than C_c's weight
                floor[c] = min(self._lower_bound(c), cw[c])
        for c in self._dirty:
            self._gaps.pop(c, None)  # changed edges or weight, or nodes renamed by a contraction
            if c in self._C:
                self._cobj[c] = cycle_from_edges(self._edges_of(c), self._ends, self._w)
        self._sparsify(self._touched | self._dirty)
        self._dirty = set()
        self._touched = set()

    def _sparsify(self, cids: Iterable[int]) -> None:
        """Replace a witness by a shorter vector with the same inner products.

        An edge f of ``C_k`` that lies on no other basis cycle gives
        ``<{f}, C_j> = [j == k]``: the same functional on cycles as ``S_k`` (they
        differ by a cut), so every certificate and lower bound still holds.
        Without one, a *dual path* does the same: cycles ``C_k = Q_0, Q_1, ..,
        Q_t`` where ``f_i`` lies on ``Q_{i-1}`` and ``Q_i`` only and ``g`` is
        private to ``Q_t`` give ``{f_1, .., f_t, g}``, even on every cycle but
        ``C_k`` (see :meth:`_dual_path`). De Pina's updates make witnesses dense
        (about N/2 edges on corridor graphs); short ones make later toggles,
        merges and copies cheap. A witness is searched for a dual path again
        only once it has doubled since the last search (amortised O(1)).
        """
        ec = self._edge_cycles
        for c in cids:
            S = self._S.get(c)
            if S is None or len(S) <= 1:
                continue
            for e in self._edges_of(c):
                if len(ec[e]) == 1:
                    self._toggle_S([c], list(S ^ {e}), functional_changed=False)
                    self._sparse_len[c] = 1
                    break
            else:
                if len(S) > 3 and len(S) > 2 * self._sparse_len.get(c, 0):
                    path = self._dual_path(c, len(S) - 1)
                    if path is not None:
                        self._toggle_S([c], list(S ^ set(path)), functional_changed=False)
                    self._sparse_len[c] = len(self._S[c])

    def _dual_path(self, k: int, limit: int, max_cycles: int = 64) -> list[int] | None:
        """Edges ``g, f_t, .., f_1`` of a shortest dual path from ``C_k`` to a private
        edge, with fewer than ``limit`` edges (breadth-first over basis cycles
        through edges on exactly two of them; at most ``max_cycles`` visited)."""
        ec = self._edge_cycles
        prev: dict[int, tuple[int, int] | None] = {k: None}
        frontier = [k]
        depth = 0
        while frontier and depth + 1 < limit and len(prev) <= max_cycles:
            nxt = []
            for q in frontier:
                for f in self._edges_of(q):
                    cs = ec[f]
                    if len(cs) == 1:  # private to q: {f} + the shared edges back to C_k
                        path = [f]
                        link = prev[q]
                        while link is not None:
                            q, e = link
                            path.append(e)
                            link = prev[q]
                        return path
                    if len(cs) == 2:
                        for r in cs:
                            if r not in prev:
                                prev[r] = (q, f)
                                nxt.append(r)
            frontier = nxt
            depth += 1
        return None

    def _new_edge(self, u: Hashable, v: Hashable, w: float) -> int:
        if self._free:
            e = heapq.heappop(self._free)
        else:
            e = self._next_eid
            self._next_eid += 1
        self._ends[e] = (u, v)
        self._w[e] = w
        self._adj[u][v] = e
        self._adj[v][u] = e
        return e

    def _drop_edge(self, e: int) -> None:
        u, v = self._ends.pop(e)
        if self._adj.get(u, {}).get(v) == e:
            del self._adj[u][v]
        if self._adj.get(v, {}).get(u) == e:
            del self._adj[v][u]
        del self._w[e]
        self._branches.discard(e)
        assert not self._edge_cycles.get(e) and not self._edge_wmask.get(e)
        self._edge_cycles.pop(e, None)
        self._edge_wmask.pop(e, None)
        heapq.heappush(self._free, e)

    def _edges_of(self, c: int) -> tuple[int, ...]:
        """Edge ids of basis cycle c (``bits`` of its vector, cached until it changes)."""
        es = self._cedges.get(c)
        if es is None:
            es = self._cedges[c] = tuple(bits(self._C[c]))
        return es

    def _cycle_weight(self, c: int) -> float:
        """Exact weight of basis cycle c from its current edge weights."""
        w = self._w
        return math.fsum(w[e] for e in self._edges_of(c))

    def _note_weight(self, c: int) -> None:
        if c not in self._old_w:
            self._old_w[c] = self._cw.get(c, math.nan)

    def _set_C(self, c: int, mask: int, weight: float | None = None) -> None:
        old = self._C.get(c, 0)
        if c in self._C:
            self._note_weight(c)
        gaps = self._gaps  # c's own entry goes at _end (c is dirty); the others' go now
        for e in bits(old ^ mask):
            s = self._edge_cycles.setdefault(e, set())
            if (mask >> e) & 1:
                s.add(c)
            else:
                s.discard(c)
            for c2 in s:  # the privacy of e may have changed for them
                gaps.pop(c2, None)
        self._C[c] = mask
        self._cedges.pop(c, None)
        w = self._cycle_weight(c) if weight is None else weight
        self._total.add(w)
        self._total.add(-self._cw.get(c, 0.0))
        self._cw[c] = w
        self._push_weight(c, w)
        self._dirty.add(c)

    def _lower_bound(self, c: int) -> float:
        if c in self._lb:
            return self._lb[c]
        floor = self._floor.get(c)
        return self._old_w.get(c, self._cw[c]) if floor is None else floor

    def _merge_S(self, targets: Iterable[int], k: int) -> None:
        """``S_j += S_k`` for every j in ``targets``: odd cycles of a sum are odd
        for S_j or for S_k, so the lower bounds combine by ``min``."""
        targets = [j for j in targets if j != k]
        if not targets:
            return
        lbk = self._lower_bound(k)
        for j in targets:
            self._lb[j] = min(self._lower_bound(j), lbk)
        self._toggle_S(targets, list(self._S[k]), functional_changed=True)

    def _toggle_S(self, targets: list[int], edges: list[int], functional_changed: bool) -> None:
        """Add the edge set ``edges`` to the witnesses ``targets`` (GF(2))."""
        if not targets or not edges:
            return
        jmask = mask_of(targets)
        wm = self._edge_wmask
        for e in edges:
            wm[e] = wm.get(e, 0) ^ jmask
        es = set(edges)
        for j in targets:
            self._S[j] ^= es
        self._touched.update(targets)
        self.stats["witnesses_updated"] += len(targets)
        if functional_changed:
            self._s_changed.update(targets)

    def _drop_cycle(self, c: int) -> None:
        self._set_C_empty(c)
        self._toggle_S([c], list(self._S[c]), functional_changed=False)
        del self._S[c]
        self._s_changed.discard(c)
        self._old_w.pop(c, None)
        self._lb.pop(c, None)
        self._floor.pop(c, None)
        self._sparse_len.pop(c, None)
        self._dirty.discard(c)
        self._cobj.pop(c, None)
        heapq.heappush(self._cfree, c)

    def _set_C_empty(self, c: int) -> None:
        gaps = self._gaps
        gaps.pop(c, None)
        for e in self._edges_of(c):
            s = self._edge_cycles[e]
            s.discard(c)
            for c2 in s:
                gaps.pop(c2, None)
        del self._cedges[c]
        self._total.add(-self._cw[c])
        del self._C[c]
        del self._cw[c]
        self._drop_level(c, self._level.pop(c))

    def _recompute_weights_through(self, e: int) -> None:
        for c in self._edge_cycles.get(e, ()):
            self._note_weight(c)
            w = self._cycle_weight(c)
            self._total.add(w)
            self._total.add(-self._cw[c])
            self._cw[c] = w
            self._push_weight(c, w)
            self._dirty.add(c)

    def _push_weight(self, c: int, w: float) -> None:
        """Record cycle c's weight on the lazy max-heap read by ``_heaviest_first``
        (entries of changed or removed cycles go stale and are compacted away) and in
        the index of weights by binary exponent (``_levels``)."""
        heapq.heappush(self._maxheap, (-w, c))
        level = math.frexp(w)[1]
        old = self._level.get(c)
        if old != level:
            levels = self._levels
            if old is not None:
                self._drop_level(c, old)
            levels[level] = levels.get(level, 0) | 1 << c
            self._level[c] = level
        if len(self._maxheap) > 4 * len(self._cw) + 64:
            self._maxheap = [(-cw, k) for k, cw in self._cw.items()]
            heapq.heapify(self._maxheap)

    def _drop_level(self, c: int, level: int) -> None:
        m = self._levels[level] ^ 1 << c
        if m:
            self._levels[level] = m
        else:
            del self._levels[level]

    def _odd_witnesses(self, mask: int) -> set[int]:
        """Witnesses j with ``<mask, S_j> = 1``: the XOR of the edges' witness vectors."""
        acc = 0
        wm = self._edge_wmask
        for e in bits(mask):
            acc ^= wm.get(e, 0)
        return set(bits(acc))

    def _wits_on(self, e: int) -> list[int]:
        return bits(self._edge_wmask.get(e, 0))

    def _chord_cycle(self, e: int) -> tuple[float, list[int]]:
        """The lightest cycle through chord ``e``: e plus a shortest path between its
        ends in G - e (a bidirectional Dijkstra; the lightest odd cycle of {e})."""
        u, v = self._ends[e]
        adj, wgt = self._adj, self._w
        heappop, heappush = heapq.heappop, heapq.heappush
        inf = math.inf
        dist = ({u: 0.0}, {v: 0.0})  # tentative, from u and from v
        done: tuple[dict, dict] = ({}, {})
        pred: tuple[dict, dict] = ({u: None}, {v: None})  # node -> (previous node, edge)
        heaps = ([(0.0, 0, u)], [(0.0, 0, v)])
        seq = 1
        best, meet = inf, None
        settled = 0
        while heaps[0] and heaps[1]:
            if heaps[0][0][0] + heaps[1][0][0] >= best:
                break
            side = 0 if heaps[0][0][0] <= heaps[1][0][0] else 1
            d, _, x = heappop(heaps[side])
            mine = done[side]
            if x in mine:
                continue
            mine[x] = d
            settled += 1
            other = dist[1 - side]
            tent, pr = dist[side], pred[side]
            for y, ex in adj[x].items():
                if ex == e:
                    continue
                nd = d + wgt[ex]
                oy = other.get(y)
                if oy is not None and nd + oy < best:
                    best, meet = nd + oy, (side, x, ex, y)
                if nd < tent.get(y, inf):
                    tent[y] = nd
                    pr[y] = (x, ex)
                    heappush(heaps[side], (nd, seq, y))
                    seq += 1
        self.stats["settled"] += settled
        assert meet is not None, "a chord always closes a cycle"
        side, x, ex, y = meet
        edges = [e, ex]
        for node, pr in ((x, pred[side]), (y, pred[1 - side])):
            link = pr[node]
            while link is not None:
                node, pe = link
                edges.append(pe)
                link = pr[node]
        return math.fsum(wgt[f] for f in edges), edges

    def _add_cycle_for_chord(self, e: int, u: Hashable) -> None:
        """Add the lightest cycle through new chord ``e`` with witness {e} (eqs. 5-7)."""
        w, es = self._chord_cycle(e)
        mask = mask_of(es)
        if self._cfree:
            c = heapq.heappop(self._cfree)
        else:
            c = self._next_cid
            self._next_cid += 1
        others = self._odd_witnesses(mask)
        self._set_C(c, mask, w)
        self._S[c] = set()
        self._toggle_S([c], [e], functional_changed=False)
        self._lb[c] = math.inf  # every odd cycle of {e} uses e, so passes through u
        # keep the dual basis: <S_j, C_new> = 0 for the old witnesses
        self._toggle_S(list(others), [e], functional_changed=False)

    def _fundamental_mask(self, e: int) -> int:
        a, b = self._ends[e]
        mask = 1 << e
        da, db = self._depth[a], self._depth[b]
        while da > db:
            p = self._parent[a]
            mask ^= 1 << self._adj[a][p]
            a, da = p, da - 1
        while db > da:
            p = self._parent[b]
            mask ^= 1 << self._adj[b][p]
            b, db = p, db - 1
        while a != b:
            pa, pb = self._parent[a], self._parent[b]
            mask ^= (1 << self._adj[a][pa]) ^ (1 << self._adj[b][pb])
            a, b = pa, pb
        return mask

    def _shift_depth(self, top: Hashable, delta: int) -> None:
        """Add ``delta`` to the depth of every node of the subtree of ``top``."""
        if delta == 0:
            return
        depth, children = self._depth, self._children
        stack = [top]
        pop, extend = stack.pop, stack.extend
        while stack:
            x = pop()
            depth[x] += delta
            extend(children[x])

    def _fuse_same(self, u: Hashable, v: Hashable, new_w: dict[Hashable, float]) -> Hashable:
        e = self._adj[u].get(v)
        if e is None:  # III-A: connect them with a chord (its weight vanishes on contraction)
            e = self._new_edge(u, v, 1.0)
            self._add_cycle_for_chord(e, u)
        if e not in self._branches:  # III-B: swap the chord with the branch of the far node
            far, near = (u, v) if self._depth[u] > self._depth[v] else (v, u)
            p = self._parent[far]
            b = self._adj[far][p]
            self._branches.discard(b)
            self._branches.add(e)
            self._children[p].discard(far)
            self._children[near].add(far)
            self._parent[far] = near
            # far is contracted next: its subtree's depths are shifted once, below
        else:
            far, near = (u, v) if self._parent[u] == v else (v, u)
        # III-C: contract the branch near-far into near
        for c in list(self._edge_cycles.get(e, ())):
            self._set_C(c, self._C[c] ^ (1 << e))
        star = list(self._adj[far].values())
        # add a cut (the star of far): same functional, no contracted edge
        self._toggle_S(self._wits_on(e), star, functional_changed=False)
        self._children[near].discard(far)
        self._drop_edge(e)
        pairs: list[tuple[Hashable, int, int]] = []
        for x, ex in list(self._adj[far].items()):
            del self._adj[x][far]
            self._ends[ex] = (near, x)
            if x in self._adj[near]:
                pairs.append((x, self._adj[near][x], ex))
            else:
                self._adj[near][x] = ex
                self._adj[x][near] = ex
        shift = self._depth[near] - self._depth[far]  # -1 for a branch, any after a swap
        for ch in self._children.pop(far):
            self._parent[ch] = near
            self._children[near].add(ch)
            self._shift_depth(ch, shift)
        g = self._graphs[self._gid[far]]
        g["nodes"].discard(far)
        for d in (self._adj, self._parent, self._depth, self._gid):
            del d[far]
        # III-D / III-E: eliminate the parallel pairs
        for x, e1, e2 in pairs:
            self._eliminate_parallel(near, x, e1, e2, new_w.get(x))
        for x, wx in new_w.items():
            ex = self._adj[near][x]
            if self._w[ex] != wx:
                self._w[ex] = wx
                self._recompute_weights_through(ex)
        for x, ex in self._adj[near].items():
            self._dirty |= self._edge_cycles.get(ex, set())
        self._repair(near, new_cycles=True)
        return near

    def _eliminate_parallel(self, near: Hashable, x: Hashable, e1: int, e2: int, named: float | None) -> None:
        if e2 in self._branches:
            keep, drop = e2, e1
        elif e1 in self._branches:
            keep, drop = e1, e2
        else:
            keep, drop = (e1, e2) if self._w[e1] <= self._w[e2] else (e2, e1)
        wk = named if named is not None else min(self._w[e1], self._w[e2])
        D = (1 << keep) | (1 << drop)
        odd = self._odd_witnesses(D)
        assert odd, "a 2-cycle must be odd for some witness"
        # remove the cycle whose witness has the largest lower bound: the merged
        # witnesses S_j + S_k then keep lower bounds >= their own cycles' weights
        k = max(odd, key=lambda c: (self._lower_bound(c), self._cw[c], c))
        for mcyc in list(self._edge_cycles.get(drop, ())):
            if mcyc != k:
                self._set_C(mcyc, self._C[mcyc] ^ D)
        self._merge_S(odd, k)
        self._drop_cycle(k)
        # the coordinate of a removed edge is irrelevant to every remaining cycle
        self._toggle_S(self._wits_on(drop), [drop], functional_changed=False)
        for mcyc in list(self._edge_cycles.get(drop, ())):
            raise AssertionError("dropped edge still in a cycle")
        self._drop_edge(drop)
        self._adj[near][x] = keep
        self._adj[x][near] = keep
        self._ends[keep] = (near, x)
        if self._w[keep] != wk:
            self._w[keep] = wk
            self._recompute_weights_through(keep)

    def _fuse_graphs(self, u: Hashable, v: Hashable, new_w: dict[Hashable, float]) -> Hashable:
        gu, gv = self._graphs[self._gid[u]], self._graphs[self._gid[v]]
        s, a = (u, v) if gu["rank"] <= gv["rank"] else (v, u)
        gs, ga = self._gid[s], self._gid[a]
        # invert the tree path from the absorbed root to a
        path = [a]
        while self._parent[path[-1]] is not None:
            path.append(self._parent[path[-1]])
        for child, par in zip(path, path[1:]):
            self._children[par].discard(child)
            self._children[child].add(par)
            self._parent[par] = child
        self._parent[a] = None
        # a merges into s
        for x, ex in list(self._adj[a].items()):
            del self._adj[x][a]
            self._ends[ex] = (s, x)
            self._adj[s][x] = ex
            self._adj[x][s] = ex
            self._dirty |= self._edge_cycles.get(ex, set())
        moved = self._graphs[ga]["nodes"] - {a}
        for ch in self._children.pop(a):
            self._parent[ch] = s
            self._children[s].add(ch)
        for d in (self._adj, self._parent, self._depth, self._gid):
            del d[a]
        for x in moved:
            self._gid[x] = gs
        self._graphs[gs]["nodes"] |= moved
        del self._graphs[ga]
        stack = [ch for ch in self._children[s] if ch in moved]
        for ch in stack:
            self._depth[ch] = self._depth[s] + 1
        while stack:
            x = stack.pop()
            for ch in self._children[x]:
                self._depth[ch] = self._depth[x] + 1
                stack.append(ch)
        lighter = False
        for x, wx in new_w.items():
            ex = self._adj[s][x]
            if wx < self._w[ex]:
                lighter = True
            if self._w[ex] != wx:
                self._w[ex] = wx
                self._recompute_weights_through(ex)
        # a cut vertex adds no cycle: the bases concatenate (eqs. 18-20)
        self._repair(s, new_cycles=lighter)
        return s

    def _cycleset(self, center: Hashable, searched: Iterable[int] = ()) -> set[int]:
        """Witnesses that may have a lighter odd cycle through ``center`` (CycleSet(n_f)).

        A cycle through the center lighter than ``length(C_k)`` lies in the ball of
        radius ``length(C_k) / 2`` around it. A Dijkstra from the center builds a
        shortest-path tree of the ball and the parity potentials of all witnesses
        at once (one GF(2) vector over witness ids per node). A cycle D through
        the center is the sum of the fundamental closed walks of its non-tree
        edges, and each of them weighs at most ``length(D)`` (Horton's argument:
        its tree paths are shortest paths). So if no non-tree edge of the ball
        whose fundamental walk is lighter than ``length(C_k)`` is odd for S_k, no
        odd cycle through the center can replace C_k. The remaining witnesses are
        returned; ``_ball_search`` decides for them, reading the lightest odd
        fundamental walk off the same tree (``self._ball``).

        The ball need not reach ``length(C_k) / 2`` for a cycle C_k untouched by
        this operation that has private edges (on no other basis cycle). A cycle Z
        that replaces C_k has C_k in its representation, so it is odd on each
        private edge (each alone is a witness of C_k), i.e. contains them all. Let M
        be Z's stretch from its first private edge to its last: it avoids the
        center, so it is a walk of the graph before the operation. M closes with
        either arc of C_k between its ends, and every private edge is the same
        functional on closed walks, so one arc holds all the private edges and the
        other, G, none: G lies within one stretch of C_k between consecutive private
        edges, and M + G is a closed walk of the old graph odd for S_k, so it weighs
        at least length(C_k) (up to REL_TOL: C_k was a lightest odd cycle). The rest
        of Z joins the center to M's two ends, so ``w(Z) >= w(C_k) - gap + d1 + d2``,
        ``gap`` the longest stretch between consecutive private edges and d1, d2 the
        distances from the center to the two nearest private edges. Once the ball
        shows ``d1 + d2 >= gap`` plus a margin (``_private_gap``; an edge not reached
        yet is at least the radius away), C_k is certified (``_gap_need``). The
        heaviest cycles are checked first, at most 2 + 1/8 of the nodes settled so
        far: checking them stays a small part of the ball.
        ``searched``: witnesses that ``_repair`` searches from the center anyway; the
        ball covers them, as it covers the ones it finds.

        A non-tree edge met at distance d closes a walk of at least 2d, so once the
        ball is large the witnesses of cycles lighter than that are masked off before
        an edge's odd witnesses are read one by one (by binary order of magnitude of
        their weights, ``_levels``): on large random walks the edges far out are odd
        for dozens of witnesses of small cycles, which cannot be found there.
        """
        rel = REL_TOL
        wm = self._edge_wmask
        cw = self._cw
        adj = self._adj
        wgt = self._w
        inf = math.inf
        heappop, heappush = heapq.heappop, heapq.heappush
        # undecided heavy cycles, heaviest need first: (-need, k, final). A cycle's need is the
        # radius at which it is decided: length(C_k) / 2 by the parity test below, or sooner
        # by its private edges (``_private_gap``), which the ball checks once it gets there
        order = self._heaviest_first()
        nxt = next(order, None)
        use_gaps = not self._paper_scope_only
        changed = self._dirty | self._old_w.keys() | self._s_changed | self._lb.keys() if use_gaps else ()
        needs: list[tuple[float, int, bool]] = []
        found_mask = 0
        # the searches of found witnesses, and of those searched anyway, reuse the ball: cover them
        found_w = max((cw[k] for k in searched), default=0.0)
        dist = {center: 0.0}  # tentative distances
        settled: dict[Hashable, float] = {}  # the ball: node -> distance
        pot: dict[Hashable, int] = {}
        tree_edge: dict[Hashable, int] = {}
        nontree: list[tuple[Hashable, Hashable, int, int]] = []
        heap: list = [(0.0, 0, center, 0)]  # (distance, tie-break, node, potential)
        seq = 1
        out: set[int] = set()
        radius = 0.0
        stale = True
        limit = 0.0
        count = 0
        # cycles are pulled heaviest first, at most 2 + an eighth of the nodes settled so far, so that
        # checking them stays a small part of the ball's work (a corridor has hundreds, all short)
        pulled = 0
        recheck = inf
        # a non-tree edge met at distance d closes a walk of at least 2d, so only the witnesses of
        # cycles heavier than that can still be found there: once the ball has _LIVE_FROM nodes,
        # the bits of the lighter ones are masked off before the loop over an edge's odd bits, by
        # binary order of magnitude (``_levels``), again each time 2d passes a power of two (at
        # 10,000 maps an edge far out is odd for about 20 witnesses, nearly all of light cycles)
        live = -1  # witnesses that may still be found (all, until the cut starts)
        levels = self._levels
        cut_at = inf
        while heap:
            d, _, x, px = heappop(heap)
            if x in settled:
                continue
            if stale or d + d >= limit or count >= recheck:
                recheck = inf
                while True:
                    if needs and (needs[0][1] in out or (-needs[0][0] <= d and needs[0][2])):
                        heappop(needs)  # found (its search decides), or decided by the parity test
                        continue
                    top = -needs[0][0] if needs else 0.0
                    if needs and top <= d:  # the ball reached a cycle's need: check its private edges
                        _, k, _ = heappop(needs)
                        need = self._gap_need(k, settled, d)
                        if need is not None:
                            heappush(needs, (-need, k, need == cw[k] / 2))
                        continue
                    if top <= d and found_w <= d + d and nxt is not None and nxt[0] / 2 > d:
                        # the ball could stop here, but for the next heaviest cycle
                        if pulled >= 2 + count // 8:
                            recheck = 8 * (pulled - 1)
                            top = nxt[0] / 2  # not checked (yet): the parity test decides it at cw/2
                            break
                        pulled += 1
                        w_k, k = nxt
                        nxt = next(order, None)
                        gap = self._private_gap(k) if use_gaps and k not in changed else None
                        if gap is None or gap[0] >= w_k:
                            heappush(needs, (-w_k / 2, k, True))
                        else:
                            heappush(needs, (-gap[0] / 2, k, False))
                        continue
                    break
                limit = max(top + top, found_w) * (1 + rel)
                stale = False
            radius = d
            if d + d >= limit:
                break
            settled[x] = d
            pot[x] = px
            count += 1
            if count == _LIVE_FROM or d >= cut_at:
                if d > 0.0:
                    # cycles no heavier than 1.99 d cannot be found any more; those of magnitude
                    # 2**(keep - 1) .. 2**keep with 2**keep above it are kept
                    keep = math.frexp(_LIVE_CUT * d / (1 + rel))[1]
                    mask = 0
                    for level, m in levels.items():
                        if level >= keep:
                            mask |= m
                    live = mask & ~found_mask
                    # where `keep` goes up by one (a hair later, so that rounding cannot make it stay)
                    cut_at = math.ldexp(1.0 + rel, keep) / _LIVE_CUT * (1.0 + 1e-9)
                else:  # the center (frexp(0) has exponent 0): every cycle can still be found
                    cut_at = 0.0
            te = tree_edge.get(x)
            for y, ex in adj[x].items():
                dy = settled.get(y)
                if dy is not None:
                    if ex != te:
                        odd_all = px ^ pot[y] ^ wm.get(ex, 0)
                        if odd_all:
                            nontree.append((x, y, ex, odd_all))
                            odd = odd_all & live
                            if odd:
                                walk = d + wgt[ex] + dy  # the fundamental closed walk's weight
                                for k in bits(odd):
                                    if walk < cw[k] * (1 + rel):
                                        out.add(k)
                                        found_mask |= 1 << k
                                        live &= ~(1 << k)
                                        if cw[k] > found_w:
                                            found_w = cw[k]
                                        stale = True
                    continue
                nd = d + wgt[ex]
                if nd < dist.get(y, inf):
                    dist[y] = nd
                    tree_edge[y] = ex
                    heappush(heap, (nd, seq, y, px ^ wm.get(ex, 0)))
                    seq += 1
        else:
            radius = inf  # the whole component is in the ball
        self.stats["filter_settled"] += count
        self._ball = {
            "center": center, "dist": settled, "tree_edge": tree_edge,
            "nontree": nontree, "radius": radius, "combo": {},
        }
        return out

    def _private_gap(self, k: int) -> _Gap | None:
        """C_k's private edges (on no other basis cycle) and the longest stretch of C_k
        between two of them, plus a margin of (m + 8) REL_TOL length(C_k) for m private
        edges (the argument in ``_cycleset`` needs 2 REL_TOL): ``(gap, ends of the
        private edges, the set of those nodes)``, or None if C_k has fewer than two
        (cached until C_k, its weight or the privacy of one of its edges changes)."""
        gaps = self._gaps
        raw = gaps[k] if k in gaps else gaps.setdefault(k, self._private_stretches(k))
        if raw is None:
            return None
        longest, ends, nodes = raw
        return longest + (len(ends) + 8) * REL_TOL * self._cw[k], ends, nodes

    def _private_stretches(self, k: int) -> _Gap | None:
        """``_private_gap`` without the margin (what the cache holds)."""
        ec, adj, w = self._edge_cycles, self._adj, self._w
        nodes = self._cobj[k].nodes
        n = len(nodes)
        ends: list[tuple[Hashable, Hashable]] = []
        gap = first = longest = 0.0
        for i in range(n):
            x = nodes[i]
            y = nodes[i + 1] if i + 1 < n else nodes[0]
            e = adj[x][y]
            if len(ec[e]) == 1:
                if not ends:
                    first = gap
                elif gap > longest:
                    longest = gap
                ends.append((x, y))
                gap = 0.0
            else:
                gap += w[e]
        if len(ends) < 2:
            return None
        if gap + first > longest:
            longest = gap + first
        return longest, tuple(ends), frozenset(x for e in ends for x in e)

    def _gap_need(self, k: int, settled: Mapping[Hashable, float], d: float) -> float | None:
        """None if the ball (nodes settled, every other node at least ``d`` away) shows
        that no cycle through its center can replace C_k; else the radius to wait for."""
        gap, ends, ends_nodes = self._private_gap(k)  # type: ignore[misc]
        if settled.keys().isdisjoint(ends_nodes):
            return None  # every private edge at least d away, and d >= gap / 2
        first = second = math.inf  # the two nearest private edges' distances
        for a, b in ends:
            da = settled.get(a, math.inf)
            db = settled.get(b, math.inf)
            de = da if da < db else db
            if de < second:
                if de < first:
                    first, second = de, first
                else:
                    second = de
        if second < math.inf:
            return None if first + second >= gap else self._cw[k] / 2
        return None if first + d >= gap else min(self._cw[k] / 2, gap - first)

    def _ball_search(self, k: int, bound: float) -> tuple[float, list[int]] | None:
        """Lightest odd cycle of S_k through the ball's center lighter than ``bound``.

        Same result as ``min_odd_cycle`` from the center, read off the ball's
        shortest-path tree alone: an odd cycle D through the center is the sum of
        the fundamental closed walks of its non-tree edges, each weighing at most
        ``length(D)`` (Horton's argument, as in ``_cycleset``), and at least one of
        them is odd for S_k. So the lightest odd fundamental walk of the ball's
        non-tree edges has an odd loop no heavier than the lightest odd cycle
        through the center, and every cycle lighter than ``bound`` lies in the ball
        (``_repair`` calls this only when ``2 * radius >= bound``). An earlier
        version went on with a Dijkstra over the walks' other parity layer, seeded
        by these edges; it never settled a node (a seed ``dist[x] + w`` is never
        below half of the best walk ``dist[x] + w + dist[y]``, since
        ``dist[y] <= dist[x] + w``) and was removed. The edges are listed in the
        order their node x was settled and each walk weighs at least ``2 dist[x]``
        (``dist[x] <= dist[y] + w``), so the scan stops at the first x farther than
        half the best walk so far.
        """
        ball = self._ball
        assert ball is not None, "_ball_search runs on the ball _cycleset just built"
        dist, nontree = ball["dist"], ball["nontree"]
        wgt, S = self._w, self._S[k]
        # S_k as a sum of the witnesses the potentials were computed for
        M = ball["combo"].get(k, 1 << k)
        rel = REL_TOL
        best = bound
        lim = best - rel * best
        meet = None
        cut = _LIVE_CUT
        for x, y, e, odd in nontree:
            dx = dist[x]
            if dx * cut >= lim:
                break  # the edges come in the order their x was settled, and each walk weighs >= 2 dist[x]
            if not (odd & M).bit_count() & 1:
                continue
            walk = dx + wgt[e] + dist[y]
            if walk < lim:
                best = walk
                lim = best - rel * best
                meet = (x, e, y)
        if meet is None:
            return None
        tree_edge, ends, center = ball["tree_edge"], self._ends, ball["center"]
        walk_edges = [meet[1]]
        for node in (meet[0], meet[2]):
            while node != center:
                pe = tree_edge[node]
                walk_edges.append(pe)
                a_, b_ = ends[pe]
                node = b_ if a_ == node else a_
        cyc = lightest_odd_loop(walk_edges, ends, wgt, S)
        assert cyc is not None, "odd walk without an odd cycle"
        if cyc[0] >= bound - rel * bound:
            return None
        return cyc

    def _heaviest_first(self) -> Iterator[tuple[float, int]]:
        """The cycles ``(weight, id)``, heaviest first, read lazily off the max-heap
        (best-first over its array, skipping stale entries): the k heaviest cost
        O(k log k), not O(N)."""
        h = self._maxheap
        cw = self._cw
        seen: set[int] = set()  # a cycle may have several entries, one of them current
        frontier = [(h[0][0], 0)] if h else []
        heappop, heappush = heapq.heappop, heapq.heappush
        n = len(h)
        while frontier:
            negw, i = heappop(frontier)
            c = h[i][1]
            if c not in seen and cw.get(c) == -negw:
                seen.add(c)
                yield -negw, c
            j = 2 * i + 1
            if j < n:
                heappush(frontier, (h[j][0], j))
                if j + 1 < n:
                    heappush(frontier, (h[j + 1][0], j + 1))

    def _replace(self, k: int, mask: int, w: float) -> set[int]:
        """``C_k := C'`` with ``<C', S_k> = 1``; keep S the dual basis (``S_j += S_k``
        for every other witness odd on C'). Returns those witnesses."""
        odd = self._odd_witnesses(mask) - {k}
        self._set_C(k, mask, w)
        self._merge_S(odd, k)
        if self._ball is not None:  # S_j += S_k: so do their potentials
            combo = self._ball["combo"]
            mk = combo.get(k, 1 << k)
            for j in odd:
                combo[j] = combo.get(j, 1 << j) ^ mk
        self.stats["cycles_replaced"] += 1
        return odd

    def _split_non_simple(self) -> None:
        """A contraction can turn a basis cycle into a closed walk through n_f twice
        (a figure eight), or a parallel-pair update into two loops: replace it by its
        lightest loop that is odd for its witness, whatever the weights' magnitudes."""
        for c in sorted(self._dirty):
            if c not in self._C:
                continue
            es = self._edges_of(c)
            if len(decompose(es, self._ends)) == 1:
                continue  # a simple cycle
            best = lightest_odd_loop(es, self._ends, self._w, self._S[c])
            if best is None:
                raise AssertionError("a cycle odd for its witness has an odd loop")
            self._replace(c, mask_of(best[1]), best[0])

    def _repair(self, center: Hashable, new_cycles: bool) -> None:
        """Restore the certificate: each C_k a lightest cycle odd for S_k (section III-F)."""
        tol = REL_TOL
        self._ball = None
        self._split_non_simple()
        local = {c for c in self._s_changed if c in self._C}
        full: set[int] = set()
        if not self._paper_scope_only:
            for c in set(self._old_w) | set(self._lb):
                if c in self._C and self._cw[c] > self._lower_bound(c) * (1 + tol):
                    full.add(c)
        local -= full
        if new_cycles and self._C:
            local |= self._cycleset(center, local) - full
        while full or local:
            searched_all = bool(full)  # a search from the witness's own edges: every odd cycle
            if full:
                k = min(full)
                full.discard(k)
                sk = self._S[k]
                sources: list[Hashable] = []
                cover: set[Hashable] = set()
                for e in sk:
                    a, b = self._ends[e]
                    if a not in cover and b not in cover:
                        cover.add(a)
                        sources.append(a)
            else:
                k = min(local)
                local.discard(k)
                sk = self._S[k]
                sources = [center]
            self.stats["reexamined"] += 1
            ball = self._ball
            if (
                sources == [center]
                and ball is not None
                and ball["center"] == center
                and 2.0 * ball["radius"] >= self._cw[k]
            ):
                res = self._ball_search(k, self._cw[k])
            else:
                res = min_odd_cycle(self._adj, self._w, self._ends, sources, sk, self._cw[k], self.stats)
            if res is None:  # certified: a lightest odd cycle of S_k (up to REL_TOL)
                # a global search bounds every odd cycle by C_k's weight; a local one only those
                # through the center: the others keep their bound, which C_k's may exceed by
                # up to REL_TOL (taking C_k's weight there is how the bound crept up)
                self._lb[k] = self._cw[k] if searched_all else min(self._lower_bound(k), self._cw[k])
                continue
            w, es = res
            # lb is about the odd cycles of S_k that avoid the center: the search only
            # looked at cycles through it (or everywhere, for a witness in `full`), so
            # the bound they had before still holds; w (the lightest found) can only be
            # lower. Keeping the larger bound keeps witnesses later merged with S_k local
            # (a search through the center) instead of searched from all their edges.
            self._lb[k] = max(w, self._lower_bound(k))
            odd = self._replace(k, mask_of(es), w)
            for j in odd:
                if self._paper_scope_only or self._cw[j] <= self._lower_bound(j) * (1 + tol):
                    local.add(j)
                else:
                    local.discard(j)
                    full.add(j)
