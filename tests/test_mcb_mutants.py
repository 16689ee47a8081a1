"""Tests from a mutation run of mrslam.mcb (basis.py, _search.py, cycle.py, depina.py).

Each test kills hand-made mutants the rest of the suite (test_mcb.py,
test_mcb_adversarial.py) let live; its docstring names them (module, the
change, and why it matters). Every one passes on the code as it is and fails on
its mutant. Some mutants only make an update do more (or less counted) work but
leave the basis exact; those are killed through ``CycleBasis.stats`` or the
``counters`` of ``min_odd_cycle`` where the bound asserted is a documented
locality property (the meet-in-the-middle stop at half the bound, the ball of
radius ``length(C_k) / 2``) or the documented meaning of a counter.
"""

from __future__ import annotations

import math

import networkx as nx
import pytest

from mcb_helpers import chain
from test_mcb import bad_input_basis, snapshot, strip_basis

from mrslam.errors import MrslamError
from mrslam.mcb import CycleBasis, depina
from mrslam.mcb._search import MAX_WEIGHT, REL_TOL, min_odd_cycle


def _graph(edges):
    """adj, weight, ends of an edge list ``[(u, v, w), ...]`` (edge ids = positions)."""
    adj: dict = {}
    ends, weight = {}, {}
    for e, (u, v, w) in enumerate(edges):
        ends[e], weight[e] = (u, v), w
        adj.setdefault(u, {})[v] = e
        adj.setdefault(v, {})[u] = e
    return adj, weight, ends


def _square():
    """The docstring example of min_odd_cycle: unit square a-b-c-d, diagonal a-c of 1.5."""
    return _graph([("a", "b", 1.0), ("b", "c", 1.0), ("c", "d", 1.0), ("d", "a", 1.0), ("a", "c", 1.5)])


def _hexagon() -> CycleBasis:
    """The CycleBasis docstring example: a hexagon of unit branches a..f closed by f-a."""
    b = CycleBasis()
    chain(b, list("abcdef"), [1.0] * 5)
    b.add_edge("f", "a", 1.0)
    return b


# ------------------------------------------------------------- _search.min_odd_cycle


def test_min_odd_cycle_adds_its_settled_states_to_the_counters():
    """Kills _search.py `settled_total += 1` -> `+= 0` (S14) and
    `counters["settled"] = counters.get("settled", 0) + settled_total` -> `= settled_total` (S15):
    the search's work must be counted, and added to what the caller's counters hold
    (CycleBasis passes its ``stats``, which other searches of the same call fill too)."""
    adj, weight, ends = _square()
    counters = {"settled": 5}
    assert min_odd_cycle(adj, weight, ends, ["a"], {3}, counters=counters) == (3.5, [4, 3, 2])
    once = counters["settled"] - 5
    assert once > 0
    min_odd_cycle(adj, weight, ends, ["a"], {3}, counters=counters)
    assert counters["settled"] == 5 + 2 * once


def test_min_odd_cycle_settles_only_within_half_the_bound():
    """Kills _search.py `if d + d >= lim: break` -> `if d >= lim: break` (S02): only slower,
    but the module promises the meet in the middle ("both ends of its middle edge within
    bound / 2 of s, so the Dijkstra stops there"). On a 400-ring of unit edges with one
    witness edge, the odd cycle is the ring (400): each node is met within 200 of the
    source in one parity, so once the ring is met no state at distance >= 200 settles:
    at most n states (the mutant goes on settling the frontier pushed before the meet,
    n + 1; a small gap, since the push guard `nd + nd < best` already bounds the search)."""
    n = 400
    adj, weight, ends = _graph([(i, (i + 1) % n, 1.0) for i in range(n)])
    counters: dict = {}
    w, cyc = min_odd_cycle(adj, weight, ends, [0], {0}, counters=counters)
    assert w == n and len(cyc) == n
    assert 0 < counters["settled"] <= n, counters
    # with a bound of 20 only the states within 10 of the source settle
    counters = {}
    assert min_odd_cycle(adj, weight, ends, [0], {0}, bound=20.0, counters=counters) is None
    assert 0 < counters["settled"] <= 2 * (2 * 10 + 1), counters


def test_min_odd_cycle_a_tie_with_the_bound_is_not_an_improvement():
    """Kills _search.py `rel = REL_TOL` -> `rel = 0.0` (S11): the bound is strict *with a
    relative tolerance*, so a cycle within REL_TOL of it (3.5 against 3.5 * (1 + 1e-14))
    is a tie, not an improvement (the docstring; else the repair replaces cycles by
    round-off-equal ones)."""
    adj, weight, ends = _square()
    assert min_odd_cycle(adj, weight, ends, ["a"], {3}, bound=3.5 * (1 + REL_TOL / 100)) is None
    assert min_odd_cycle(adj, weight, ends, ["a"], {3}, bound=3.5 * (1 + 100 * REL_TOL)) == (3.5, [4, 3, 2])


def test_min_odd_cycle_a_later_source_cannot_replace_a_lighter_loop_by_a_heavier_cycle():
    """Kills _search.py `if cyc_best[0] < best:` -> `if cyc_best[0] > best:` (S12): the first
    source s1 reaches the odd triangle T (3) only through a tail (the walk weighs 5); the
    bound must drop to the triangle's 3, else the second source's own odd square Q (4, in
    another component) is taken though it is heavier: the result must be the global minimum."""
    tri = [("t0", "t1", 1.0), ("t1", "t2", 1.0), ("t2", "t0", 1.0)]  # edges 0..2
    tail = [("s1", "t0", 1.0)]  # edge 3
    sq = [("s2", "q1", 1.0), ("q1", "q2", 1.0), ("q2", "q3", 1.0), ("q3", "s2", 1.0)]  # edges 4..7
    adj, weight, ends = _graph(tri + tail + sq)
    witness = {1, 5}  # one edge of T (t1-t2), one of Q (q1-q2)
    w, cyc = min_odd_cycle(adj, weight, ends, ["s1", "s2"], witness)
    assert w == 3.0 and sorted(cyc) == [0, 1, 2]


# ------------------------------------------------------------- CycleBasis.stats


def test_every_call_resets_the_stats_add_node_too():
    """Kills basis.py add_node without `self._reset_stats()`, for a new root (B08) and for a
    child (B09): ``stats`` "counts the local work of the last call (reset by each)", so
    after an add_node (which does no search) every counter is 0, not the previous add_edge's."""
    b = _hexagon()
    assert b.stats["filter_settled"] > 0
    b.add_node("g", parent="a", weight=1.0)
    assert b.stats == dict.fromkeys(b.stats, 0)
    b.add_edge("g", "c", 1.5)
    assert b.stats["filter_settled"] > 0
    b.add_node("other")
    assert b.stats == dict.fromkeys(b.stats, 0)


def test_a_replacement_is_counted():
    """Kills basis.py `self.stats["cycles_replaced"] += 1` -> `pass` (B106) and
    `self.stats["reexamined"] += 1` -> `pass` (B105): the docstring example's shortcut a-d
    replaces the hexagon (6) by a 5.5 cycle; one replacement, and the witnesses the repair
    re-examined (the new chord's and the hexagon's) are counted."""
    b = _hexagon()
    (hexagon,) = b.cycles()
    b.add_edge("a", "d", 2.5)
    assert hexagon not in b.cycles() and sorted(c.weight for c in b.cycles()) == [5.5, 5.5]
    assert b.stats["cycles_replaced"] == 1
    assert b.stats["reexamined"] >= 2
    assert b.stats["filter_settled"] > 0 and b.stats["settled"] > 0


def test_witnesses_updated_counts_witnesses_not_calls(monkeypatch):
    """Kills basis.py `self.stats["witnesses_updated"] += len(targets)` -> `+= 1` (B56): the
    counter is the number of witness updates; a new chord whose cycle crosses several
    witnesses updates them all in one step. A spy on _toggle_S counts the same thing."""
    spied = {"updates": 0, "calls": 0}
    real = CycleBasis._toggle_S

    def spy(self, targets, edges, functional_changed):
        if targets and edges:
            spied["updates"] += len(targets)
            spied["calls"] += 1
        return real(self, targets, edges, functional_changed)

    b = strip_basis(12)
    monkeypatch.setattr(CycleBasis, "_toggle_S", spy)
    b.add_edge((3, 0), (8, 2), 4.0)  # its cycle runs along the strip, across several squares
    assert spied["updates"] > spied["calls"], spied  # some step updated several witnesses at once
    assert b.stats["witnesses_updated"] == spied["updates"]


def test_the_new_chords_search_counts_its_settled_nodes():
    """Kills basis.py _chord_cycle without `self.stats["settled"] += settled` (B49): the
    bidirectional Dijkstra that finds a new chord's cycle is part of add_edge's work.
    On a 40-ring the chord joins the two ends of a 39-edge path: every node settles."""
    b = CycleBasis()
    chain(b, list(range(40)), [1.0] * 39)
    e = b._new_edge(0, 39, 1.0)  # as add_edge does, before the search
    before = b.stats["settled"]
    w, edges = b._chord_cycle(e)
    assert w == 40.0 and len(edges) == 40
    assert b.stats["settled"] - before >= 38


@pytest.mark.parametrize("gap", [2, 6, 12])
def test_the_new_chords_search_stops_when_the_two_frontiers_meet(gap):
    """Kills basis.py _chord_cycle `if heaps[0][0][0] + heaps[1][0][0] >= best: break` ->
    `if max(heaps[0][0][0], heaps[1][0][0]) >= best: break` (B45, only slower): a
    bidirectional Dijkstra may stop once the two frontiers' distances add up to the best
    path, so it settles only nodes within half of it from an end (plus ties). A chord
    between two nodes ``gap`` apart on a 100-path with long tails on both sides."""
    b = CycleBasis()
    chain(b, list(range(101)), [1.0] * 100)
    u, v = 50, 50 + gap
    e = b._new_edge(u, v, 0.5)
    b._chord_cycle(e)
    near = {x for x in range(101) if min(abs(x - u), abs(x - v)) <= gap / 2}
    assert 0 < b.stats["settled"] <= len(near), (b.stats, len(near))


def test_the_cycleset_ball_has_radius_half_the_heaviest_cycle():
    """Kills basis.py _cycleset `if d + d >= limit: break` -> `if d >= limit: break` (B73,
    only slower): "a cycle through the center lighter than length(C_k) lies in the ball
    of radius length(C_k) / 2 around it", so the filter's Dijkstra settles only nodes
    nearer than half the heaviest cycle at the time (the old basis and the new chord's
    cycle). A 40-long corridor of short squares: the ball is a few squares wide."""
    base = strip_basis(40, seed=3)
    for u, v, w in [((20, 0), (21, 2), 1.3), ((10, 2), (12, 0), 2.9), ((30, 1), (31, 0), 2.0)]:
        b = base.copy()
        G = b.graph()
        heaviest = max(max(c.weight for c in b.cycles()), w + nx.dijkstra_path_length(G, u, v))
        b.add_edge(u, v, w)
        dist = nx.single_source_dijkstra_path_length(b.graph(), u)
        near = sum(1 for d in dist.values() if 2 * d < heaviest * (1 + 1e-9))
        assert 0 < b.stats["filter_settled"] <= near < len(dist) / 4, (u, v, b.stats, near)


def test_lightest_odd_loop_takes_the_lightest_odd_piece():
    """Kills _search.py lightest_odd_loop `w < best[0]` -> `w > best[0]` (S16): of the loops
    of a closed walk odd for the witness, the lightest is returned (the docstring's
    figure eight: both triangles are odd for {0, 4}; the light one, 3, not the heavy 6).
    The repair hides the mutant (a later search finds the lighter cycle); the function's
    contract does not."""
    from mrslam.mcb._search import lightest_odd_loop

    ends = [(0, 1), (1, 2), (2, 0), (0, 3), (3, 4), (4, 0)]
    weight = [1.0, 1.0, 1.0, 2.0, 2.0, 2.0]
    w, piece = lightest_odd_loop([0, 1, 2, 3, 4, 5], ends, weight, witness={0, 4})
    assert w == 3.0 and sorted(piece) == [0, 1, 2]
    w, piece = lightest_odd_loop([3, 4, 5, 0, 1, 2], ends, weight, witness={1, 3})
    assert w == 3.0 and sorted(piece) == [0, 1, 2]


# ------------------------------------------------------------- rejected and accepted input


def test_a_weight_of_exactly_max_weight_is_accepted():
    """Kills basis.py `if x > MAX_WEIGHT:` -> `if x >= MAX_WEIGHT:` (B03) and depina.py
    `x > MAX_WEIGHT` -> `x >= MAX_WEIGHT` (D05): both document weights "at most MAX_WEIGHT"."""
    b = CycleBasis()
    chain(b, [0, 1, 2], [MAX_WEIGHT, 1.0])
    b.add_edge(2, 0, MAX_WEIGHT)
    b.check()
    assert b.weight() == 2 * MAX_WEIGHT + 1.0 == math.fsum(c.weight for c in depina(b.graph()))
    G = nx.cycle_graph(3)
    nx.set_edge_attributes(G, MAX_WEIGHT, "weight")
    assert [c.weight for c in depina(G)] == [3 * MAX_WEIGHT]


@pytest.mark.parametrize("call", ["add_edge", "fuse"])
def test_equal_keys_that_are_not_the_same_object_are_one_node(call):
    """Kills basis.py `if u is v or u == v:` -> `if u is v:` in add_edge (B10) and in fuse
    (B11): 1 and 1.0 are the same key (the dicts find node 1 for both), so add_edge(1, 1.0)
    is a self-loop and fuse(1, 1.0) a fusion with itself; both must be refused and change
    nothing."""
    b = bad_input_basis()
    b.add_node(1, parent="a", weight=1.0)
    b.add_node(2, parent=1, weight=1.0)
    before = snapshot(b)
    stats = dict(b.stats)
    with pytest.raises(MrslamError, match="self-loop" if call == "add_edge" else "itself"):
        b.add_edge(1, 1.0, 1.0) if call == "add_edge" else b.fuse(1, 1.0)
    assert snapshot(b) == before and b.stats == stats
    b.check()


def test_an_infinite_weight_is_reported_as_not_finite():
    """Kills basis.py `math.isnan(x) or math.isinf(x) or x <= 0.0` -> without `isinf` (B04):
    inf was still refused, but as "at most 1e+300 (sums of weights must stay finite)"
    instead of the documented "not finite and positive"."""
    b = bad_input_basis()
    for call in (lambda: b.add_node("q", parent="a", weight=math.inf),
                 lambda: b.add_edge("a", "c", math.inf)):
        with pytest.raises(MrslamError, match="weight must be finite and > 0, got inf"):
            call()


def test_cycles_are_listed_lightest_first():
    """Kills basis.py _cids sort key `(self._cw[c], c)` -> `(-self._cw[c], c)` (B63):
    ``cycles()`` documents "lightest first" (the tests compare sets, the order went unseen)."""
    b = strip_basis(6, seed=1)
    b.add_edge((0, 0), (5, 2), 9.0)
    ws = [c.weight for c in b.cycles()]
    assert len(set(ws)) > 2 and ws == sorted(ws)
    root = b.graphs()[0]
    assert [c.weight for c in b.cycles(root)] == ws


@pytest.mark.parametrize("bad", ["zero", "self-loop", "multigraph"])
def test_depina_refuses_what_its_docstring_lists(bad):
    """Kills depina.py `x <= 0.0` -> `x < 0.0` (D04), the self-loop check dropped (D07) and
    `G.is_directed() or G.is_multigraph()` -> `G.is_directed()` (D08): "Raises ValueError:
    a directed graph or a multigraph, a self-loop, ... a weight that is not finite and
    positive"."""
    G = nx.MultiGraph() if bad == "multigraph" else nx.Graph()
    G.add_edges_from([(0, 1), (1, 2), (2, 0)], weight=1.0)
    if bad == "zero":
        G[0][1]["weight"] = 0.0
        match = r"^edge \(0, 1\) has weight 0.0; weights must be finite, > 0"
    elif bad == "self-loop":
        G.add_edge(2, 2, weight=1.0)
        match = "^self-loop at 2"
    else:
        G.add_edge(0, 1, weight=2.0)
        match = "simple undirected"
    with pytest.raises(ValueError, match=match):
        depina(G)


def test_a_cross_graph_fusion_without_lighter_weights_searches_nothing():
    """Kills basis.py `self._repair(s, new_cycles=lighter)` -> `new_cycles=True` (B37) and
    `if new_cycles and self._C:` -> `if self._C:` (B97), both only slower: two graphs fused
    at one node share a cut vertex, so "the bases concatenate (eqs. 18-20)" and no cycle
    can get lighter; with no named weight (or only heavier ones, which the lower bounds
    hand to the full search) the fusion runs no CycleSet Dijkstra and no search at all."""
    for weights in (None, {"b1": 5.0}):
        b = strip_basis(8, seed=2)
        b.add_node("b0", priority=10)
        chain(b, ["b0", "b1", "b2", "b3"], [1.0, 1.1, 0.9], root=False)
        b.add_edge("b3", "b0", 1.2)
        before = sorted(c.weight for c in b.cycles())
        assert b.fuse("b0", (4, 1), weights=weights) == (4, 1)
        assert b.stats["filter_settled"] == 0
        if weights is None:
            assert b.stats["settled"] == 0 and b.stats["reexamined"] == 0
            assert sorted(c.weight for c in b.cycles()) == before
        b.check(minimum=True)


def test_witnesses_without_a_private_edge_shrink_along_a_dual_path(monkeypatch):
    """Kills basis.py _sparsify `if len(S) > 3 and ...` -> `if len(S) > 3000 and ...` (B66:
    dual paths never searched) and _dual_path's `depth + 1 < limit` dropped (B68: a "shorter"
    witness that is not shorter). Without a private edge a witness of more than 3 edges is
    replaced by a dual path "with fewer than ``limit`` edges". Seeded two-robot runs have
    such witnesses (there the mutant B66 lets them reach 9 edges where they stay at 3)."""
    from mrslam.mcb.random_graphs import SlamWorld

    calls = []
    real = CycleBasis._dual_path

    def spy(self, k, limit, max_cycles=64):
        path = real(self, k, limit, max_cycles)
        calls.append((limit, path))
        return path

    monkeypatch.setattr(CycleBasis, "_dual_path", spy)
    w = SlamWorld(seed=0, robots=2, park=15.0)
    for _ in range(80):
        w.random_op()
    w.basis.check()
    assert any(path for _, path in calls)
    for seed in (1, 2):  # more dual paths, for the limit
        w = SlamWorld(seed=seed, robots=2, park=15.0)
        for _ in range(60):
            w.random_op()
    assert len([p for _, p in calls if p]) >= 3
    for limit, path in calls:
        assert path is None or len(path) < limit, (limit, path)


def test_a_cycles_weight_is_the_exact_sum_of_its_edges():
    """Kills cycle.py cycle_from_edges `math.fsum(...)` -> `sum(...)` (C04): a Cycle's weight
    is the correctly rounded sum of its edges, the same number as the basis weight (which
    is kept exactly); a plain float sum of 1e16 + 1 + 1 loses both ones (check() compares
    with a 1e-9 tolerance and let it pass)."""
    b = CycleBasis()
    chain(b, [0, 1, 2], [1e16, 1.0])
    b.add_edge(2, 0, 1.0)
    (c,) = b.cycles()
    assert c.weight == b.weight() == 1e16 + 2
    (d,) = depina(b.graph())
    assert d.weight == 1e16 + 2


@pytest.mark.parametrize("priority", [math.inf, -math.inf])
def test_an_infinite_priority_is_refused(priority):
    """Kills basis.py `if not math.isfinite(pr):` -> `if math.isnan(pr):` (B07): add_node
    refuses a priority that is not finite ("priority must be finite"), not only a NaN,
    and changes nothing."""
    b = bad_input_basis()
    before = snapshot(b)
    with pytest.raises(MrslamError, match="priority must be finite"):
        b.add_node("q", priority=priority)
    assert snapshot(b) == before


def test_a_figure_eight_whose_second_loop_is_below_the_tolerance_is_split():
    """Kills basis.py _split_non_simple `if len(decompose(es, self._ends)) == 1:` -> `if True:`
    (B110): the repair's searches replace a figure eight by its odd loop only when the
    other loop weighs more than REL_TOL of it; "whatever the weights' magnitudes" the
    split must do it. The hexagon of test_regression_mixed_magnitudes_figure_eight_stays,
    with 1e-9 edges: after fusing b and e it is b-c-d (3e4) + a-b-f (3e-9) through b twice."""
    b = CycleBasis()
    chain(b, list("abcdef"), [1e-9, 1e4, 1e4, 1e4, 1e-9])
    b.add_edge("f", "a", 1e-9)
    b.add_edge("b", "e", 1.0)
    b.fuse("b", "e")
    assert all(len(set(c.nodes)) == len(c.nodes) for c in b.cycles()), [c.nodes for c in b.cycles()]
    b.check(minimum=True)
