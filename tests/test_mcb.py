"""Invariant, property and regression tests of mrslam.mcb, with networkx as the oracle."""

from __future__ import annotations

import math
import random
import re

import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mcb_helpers import chain, gf2_rank, nx_mcb_weight

from mrslam.errors import MrslamError
from mrslam.mcb import Cycle, CycleBasis, depina
from mrslam.mcb.random_graphs import SlamWorld, slam_graph


# ----------------------------------------------------------------- helpers


def edge_vectors(G: nx.Graph, cycles: list[Cycle]) -> list[int]:
    index = {frozenset(e): i for i, e in enumerate(G.edges())}
    out = []
    for c in cycles:
        v = 0
        for e in c.edges:
            v |= 1 << index[frozenset(e)]
        out.append(v)
    return out


def assert_minimum_basis(b: CycleBasis, *, oracle: str = "depina") -> None:
    """Everything the issue asks after every operation."""
    b.check()
    G = b.graph()
    cycles = b.cycles()
    n, m, c = G.number_of_nodes(), G.number_of_edges(), nx.number_connected_components(G)
    assert len(cycles) == m - n + c
    for cyc in cycles:
        assert len(set(cyc.nodes)) == len(cyc.nodes) >= 3
        for u, v in cyc.edges:
            assert G.has_edge(u, v)
        assert math.isclose(cyc.weight, sum(G[u][v]["weight"] for u, v in cyc.edges), rel_tol=1e-9)
    assert gf2_rank(edge_vectors(G, cycles)) == len(cycles)
    ref = nx_mcb_weight(G) if oracle == "networkx" else sum(x.weight for x in depina(G))
    assert math.isclose(b.weight(), ref, rel_tol=1e-9, abs_tol=1e-9), (b.weight(), ref)


def snapshot(b: CycleBasis):
    G = b.graph()
    return (
        sorted((repr(sorted(map(repr, (u, v)))), d["weight"], d["kind"]) for u, v, d in G.edges(data=True)),
        sorted(map(repr, G.nodes)),
        sorted((repr(sorted(map(repr, c.nodes))), c.weight) for c in b.cycles()),
        [(repr(n), repr(b.parent(n)), repr(b.root(n))) for n in b.nodes()],
        b.weight(),
        [repr(r) for r in b.graphs()],
        [m.tolist() for m in b.matrices()[1:]],
    )



# ---------------------------------------------------------- the paper's figures
def fig2_basis() -> CycleBasis:
    """Fig. 2: branches e1 e2 e3 e4 e6, chords e5 (n2-n5) and e7 (n6-n1)."""
    b = CycleBasis()
    chain(b, ["n1", "n2", "n3", "n4", "n5", "n6"], [1.0, 2.0, 2.0, 2.0, 1.0])  # e1 e2 e3 e4 e6
    b.add_edge("n2", "n5", 1.5)  # e5
    b.add_edge("n6", "n1", 1.0)  # e7
    return b


E = {
    "e1": ("n1", "n2"), "e2": ("n2", "n3"), "e3": ("n3", "n4"), "e4": ("n4", "n5"),
    "e5": ("n2", "n5"), "e6": ("n5", "n6"), "e7": ("n6", "n1"),
}


def named(*names: str) -> frozenset:
    return frozenset(frozenset(E[n]) for n in names)


def test_fig2_fundamental_and_minimum_basis():
    b = fig2_basis()
    G = b.graph()
    assert {frozenset(e) for e in b.chords()} == {frozenset(E["e5"]), frozenset(E["e7"])}
    # the fundamental basis w.r.t. the tree
    tree = nx.Graph([(u, v) for u, v, d in G.edges(data=True) if d["kind"] == "branch"])
    fundamental = set()
    for u, v in b.chords():
        path = nx.shortest_path(tree, u, v)
        fundamental.add(frozenset(frozenset(p) for p in zip(path, path[1:])) | {frozenset((u, v))})
    assert fundamental == {named("e7", "e1", "e2", "e3", "e4", "e6"), named("e5", "e2", "e3", "e4")}
    # the minimum basis
    assert {c.edge_set() for c in b.cycles()} == {named("e7", "e1", "e5", "e6"), named("e5", "e2", "e3", "e4")}
    assert b.weight() == pytest.approx(4.5 + 7.5)
    assert_minimum_basis(b, oracle="networkx")
    chords, C, S = b.matrices()
    assert C.shape == S.shape == (2, 2)


def test_fig3_fusion_sequence():
    """Fig. 3 a-e: fuse n1 and n6: chord n1n6 (a-b), swap with n5n6 (c), contraction
    into n1f with a chord-chord pair n1f-n4 (d), one chord eliminated (e)."""
    b = CycleBasis()
    chain(b, ["n1", "n2", "n3", "n4", "n5", "n6"], [2.0, 2.0, 2.0, 1.5, 1.5])
    b.add_edge("n1", "n4", 3.0)
    b.add_edge("n4", "n6", 2.5)
    assert_minimum_basis(b)
    survivor = b.fuse("n1", "n6")
    assert survivor == "n1"  # the node nearer the root (n_1f)
    assert "n6" not in b
    G = b.graph()
    assert set(G.nodes) == {"n1", "n2", "n3", "n4", "n5"}
    assert G["n1"]["n4"]["kind"] == "chord"  # one of the two parallel chords is left
    assert G["n1"]["n4"]["weight"] == pytest.approx(2.5)  # the smaller of the two
    assert G["n1"]["n5"]["kind"] == "chord"  # the swapped branch n5n6 became a chord
    assert G["n4"]["n5"]["kind"] == "branch"
    assert b.parent("n5") == "n4"
    assert len(b.cycles()) == 2
    assert {c.edge_set() for c in b.cycles()} == {
        frozenset({frozenset(("n1", "n2")), frozenset(("n2", "n3")), frozenset(("n3", "n4")), frozenset(("n1", "n4"))}),
        frozenset({frozenset(("n1", "n4")), frozenset(("n4", "n5")), frozenset(("n5", "n1"))}),
    }
    assert_minimum_basis(b, oracle="networkx")


# ----------------------------------------------------------- named regressions
def theta_basis() -> CycleBasis:
    """Three paths p-q of weight 1 (P1 = p x1 x2 q), 2 (p y q) and 3 (p z q)."""
    b = CycleBasis()
    chain(b, ["p", "x1", "x2", "q"], [0.3, 0.4, 0.3])
    b.add_node("y", parent="p", weight=1.0)
    b.add_edge("y", "q", 1.0)
    b.add_node("z", parent="p", weight=1.5)
    b.add_edge("z", "q", 1.5)
    return b


def test_regression_weight_increase_theta_graph():
    """The paper's III-F only searches cycles through n_f. A fusion on P1 that
    makes its edges heavier turns P2+P3, which avoids n_f, into a basis cycle:
    the paper's scope keeps {P1+P2, P1+P3} (25) instead of {P2+P3, P1+P2} (17)."""
    paper = theta_basis()
    paper._paper_scope_only = True
    assert paper.weight() == pytest.approx(3.0 + 4.0)
    paper.fuse("x1", "x2", weights={"p": 5.0, "q": 5.0})
    paper.check()
    with pytest.raises(AssertionError, match=r"weighs 25\.0, a minimum one 17\.0"):
        paper.check(minimum=True)  # the invariants hold; minimality is the batch comparison's
    G = paper.graph()
    assert sum(c.weight for c in depina(G)) == pytest.approx(17.0)
    assert paper.weight() == pytest.approx(25.0)  # not minimum: the case the issue asks to keep

    ours = theta_basis()
    ours.fuse("x1", "x2", weights={"p": 5.0, "q": 5.0})
    assert_minimum_basis(ours, oracle="networkx")
    assert ours.weight() == pytest.approx(17.0)
    assert frozenset({"p", "y", "q", "z"}) in {frozenset(c.nodes) for c in ours.cycles()}


@pytest.mark.parametrize("across_graphs", [False, True])
def test_regression_weight_increases_below_the_tolerance_add_up(across_graphs):
    """A review's case (helper-64): each fusion raises the edge x-B by 0.9e-12 of the cycles
    through it, below REL_TOL, so none of them alone called for the global search, and the
    cycle A-y-B-z, which avoids the fused node x, was never looked at again: 3,000 fusions
    later the basis weighed 4.0000000108 against networkx's 4.0000000054 and
    check(minimum=True) failed. The reference for "C_k got heavier" is now kept across
    operations (CycleBasis._floor), so the increases cannot add up past REL_TOL."""
    b = CycleBasis()
    b.add_node("A")
    b.add_node("x", parent="A", weight=0.5)
    b.add_node("B", parent="x", weight=0.5)  # P1 = A-x-B = 1
    b.add_node("y", parent="A", weight=0.5)
    b.add_edge("y", "B", 0.5)  # P2 = A-y-B = 1
    b.add_node("z", parent="A", weight=0.5)
    b.add_edge("z", "B", 0.5)  # P3 = A-z-B = 1: the basis is {P1+P2, P1+P3}
    w = 0.5
    worst = 0.0
    for i in range(300):
        if across_graphs:
            b.add_node(("r", i))  # a one-map graph, fused into x
        else:
            b.add_node(("leaf", i), parent="x", weight=1.0)
        w += 1.8e-12
        b.fuse("x", ("r", i) if across_graphs else ("leaf", i), weights={"B": w})
        worst = max(worst, b.weight() / nx_mcb_weight(b.graph()) - 1.0)
    assert worst < 2e-12, worst  # before: 1.35e-10 after these 300 (and growing linearly)
    assert frozenset({"A", "y", "B", "z"}) in {frozenset(c.nodes) for c in b.cycles()}
    b.check(minimum=True)


def test_a_basis_pickled_before_the_floor_gap_cache_and_weight_levels_existed_loads():
    import pickle

    b = CycleBasis()
    b.add_node("A")
    b.add_node("B", parent="A", weight=1.0)
    b.add_node("C", parent="B", weight=1.0)
    b.add_edge("C", "A", 1.5)
    b.add_node("E", parent="A", weight=3.0)
    b.add_edge("E", "C", 2.0)
    back = pickle.loads(pickle.dumps(b))
    assert back._floor == b._floor == b._cw
    state = dict(b.__dict__)
    del state["_floor"], state["_gaps"], state["_levels"], state["_level"]  # as a pickle from before them
    old = CycleBasis.__new__(CycleBasis)
    old.__setstate__(state)
    assert old._floor == old._cw and old._floor is not old._cw
    assert old._gaps == {}  # the private-gap cache starts empty
    assert old._levels == b._levels and old._level == b._level  # rebuilt from the weights
    old.check()
    old.add_node("D", parent="C", weight=1.0)
    old.add_edge("D", "A", 1.0)
    assert_minimum_basis(old, oracle="networkx")


def test_regression_branch_chord_pair_keeps_heavier_branch():
    """Branch-chord elimination keeps the branch; a heavier named weight must be
    able to push the basis onto a cycle that avoids the fused node."""
    b = CycleBasis()
    chain(b, ["r", "a", "m", "c"], [1.0, 0.5, 0.5])
    b.add_edge("r", "m", 1.2)      # r-m chord; fusing m into a makes r-a / r-m parallel
    b.add_node("d", parent="r", weight=1.5)
    b.add_edge("d", "c", 1.5)
    assert_minimum_basis(b)
    s = b.fuse("a", "m", weights={"r": 6.0})
    assert s == "a"
    assert b.edge_kind("a", "r") == "branch"
    assert b.edge_weight("a", "r") == 6.0
    assert_minimum_basis(b, oracle="networkx")


def test_regression_contraction_figure_eight():
    """A basis cycle through both fused nodes becomes a closed walk through n_f
    twice (a figure eight); it must be replaced by a simple cycle."""
    b = CycleBasis()
    chain(b, ["a", "b", "c", "d", "e", "f"], [1.0] * 5)
    b.add_edge("f", "a", 1.0)
    b.add_edge("b", "e", 2.9)
    assert_minimum_basis(b)
    b.fuse("b", "e")
    assert_minimum_basis(b, oracle="networkx")


# ------------------------------------------------------------ graph fusions
def test_cross_graph_fusion_concatenates_and_inverts_path():
    b = CycleBasis()
    chain(b, ["a0", "a1", "a2", "a3"], [1.0, 1.0, 1.0])
    b.add_edge("a3", "a0", 1.2)
    b.add_node("b0", priority=5)
    chain(b, ["b0", "b1", "b2", "b3", "b4"], [1.0, 1.1, 0.9, 1.3], root=False)
    b.add_edge("b4", "b1", 1.7)
    before = {c.edge_set(): c.weight for c in b.cycles()}
    assert b.graphs() == ["a0", "b0"]
    s = b.fuse("b3", "a2")  # argument order does not matter: graph a has priority
    assert s == "a2"
    assert b.graphs() == ["a0"]
    assert b.root("b0") == "a0"
    # the tree path b0 -> b3 is inverted and hangs from a2
    assert b.parent("b2") == "a2" and b.parent("b1") == "b2" and b.parent("b0") == "b1"
    assert b.parent("b4") == "a2"
    after = {c.edge_set(): c.weight for c in b.cycles()}
    rename = lambda es: frozenset(frozenset("a2" if x == "b3" else x for x in e) for e in es)
    assert {rename(k): w for k, w in before.items()} == after
    assert_minimum_basis(b, oracle="networkx")


def test_priority_ranks_graphs_smaller_first():
    b = CycleBasis()
    b.add_node("x", priority=3)
    b.add_node("y", priority=1)
    b.add_node("z")  # default: order of creation (2)
    assert b.graphs() == ["y", "z", "x"]
    assert b.fuse("x", "y") == "y"
    assert b.root("x" if "x" in b else "y") == "y"


def test_fuse_roots_and_branch_and_chord_ends():
    b = CycleBasis()
    chain(b, list("abcdefg"), [1.0, 1.2, 0.9, 1.1, 1.3, 0.8])
    b.add_edge("g", "a", 1.4)
    b.add_edge("f", "b", 1.9)
    b.add_edge("e", "c", 1.6)
    assert b.fuse("b", "a") == "a"  # a root and its child: joined by a branch
    assert_minimum_basis(b)
    assert b.fuse("c", "e") == "c"  # joined by a chord
    assert_minimum_basis(b)
    assert b.fuse("g", "a") == "a"  # the root with a chord neighbour
    assert_minimum_basis(b, oracle="networkx")


# ------------------------------------------------------------- properties
def run_world(seed: int, ops: int, oracle_every: int = 5) -> SlamWorld:
    rng = random.Random(seed)
    w = SlamWorld(seed=seed, robots=rng.randint(1, 3), park=rng.uniform(12.0, 35.0), p_edge_fuse=0.06)
    for t in range(ops):
        w.random_op()
        assert_minimum_basis(w.basis, oracle="networkx" if t % oracle_every == 0 else "depina")
    return w


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(min_value=0, max_value=2**31 - 1))
def test_property_slam_sequences_stay_minimum(seed):
    run_world(seed, ops=60)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(min_value=0, max_value=2**31 - 1))
def test_property_slam_sequences_stay_minimum_with_light_witnesses_cut_from_the_first_node(seed):
    """The CycleSet ball masks off the witnesses of cycles too light to be found at its
    distance once it holds ``_LIVE_FROM`` nodes (128, more than these graphs have): from the
    first node here, so that the cut and its weight-level index run on every operation. A cut
    at 4d instead of 2d, or one level too many cut, fails this within a few seeds."""
    import mrslam.mcb.basis as basis_module

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(basis_module, "_LIVE_FROM", 1)
        run_world(seed, ops=60)


def test_the_light_witness_cut_keeps_every_cycle_at_the_center():
    """Cut from the first node, the center (distance 0) must keep every cycle: its binary
    exponent is 0 (math.frexp), and taking that for the cut lost the cycles under 0.5."""
    import mrslam.mcb.basis as basis_module

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(basis_module, "_LIVE_FROM", 1)
        b = CycleBasis()
        chain(b, list("abcdef"), [0.01] * 5)
        b.add_edge("f", "a", 0.01)  # a hexagon of 0.06
        b.add_edge("a", "d", 0.025)  # a shortcut splits it into two of 0.055
        assert sorted(round(c.weight, 12) for c in b.cycles()) == [0.055, 0.055]
        assert_minimum_basis(b, oracle="networkx")


def test_revisits_of_a_large_random_walk_stay_minimum():
    """Revisits anywhere in a 600-map random walk, each on a copy of the basis: balls of
    hundreds of nodes, so the light-witness cut runs at its default size."""
    from mrslam.mcb.random_graphs import build_incrementally

    G = slam_graph(600, seed=5)
    base = build_incrementally(G)
    pos = G.nodes(data="pos")
    rng = random.Random(5)
    nodes = list(G)
    done = 0
    while done < 16:
        i, j = rng.sample(nodes, 2)
        d = math.dist(pos[i], pos[j])
        if d >= 3.0 or G.has_edge(i, j):
            continue
        b = base.copy()
        if done % 2:
            b.fuse(i, j)
        else:
            b.add_edge(i, j, max(d, 0.05))
        assert b.stats["filter_settled"] > 0
        assert_minimum_basis(b)
        done += 1


@settings(max_examples=15, deadline=None)
@given(st.integers(min_value=0, max_value=2**31 - 1))
def test_property_generic_weights_give_depinas_cycle_set(seed):
    w = SlamWorld(seed=seed, robots=2, park=20.0)
    for _ in range(50):
        w.random_op()
        G = w.basis.graph()
        assert {c.edge_set() for c in w.basis.cycles()} == {c.edge_set() for c in depina(G)}


def test_seeded_sequences_cover_every_operation_kind():
    """The generator really exercises every kind of fusion the issue lists."""
    kinds = set()
    for seed in range(12):
        w = SlamWorld(seed=seed, robots=3, park=18.0, p_edge_fuse=0.08)
        for _ in range(60):
            b = w.basis
            n_graphs = len(b.graphs())
            op = w.random_op()
            if op[0] == "fuse":
                kinds.add("cross" if len(w.basis.graphs()) < n_graphs else "same")
            kinds.add(op[0])
        assert_minimum_basis(w.basis)
    assert {"node", "edge", "fuse", "same", "cross"} <= kinds


def test_depina_matches_networkx_on_random_graphs():
    rng = random.Random(7)
    for seed in range(25):
        G = nx.gnm_random_graph(rng.randint(4, 30), rng.randint(4, 60), seed=seed)
        for u, v in G.edges:
            G[u][v]["weight"] = rng.uniform(0.1, 5.0)
        cyc = depina(G)
        assert len(cyc) == G.number_of_edges() - G.number_of_nodes() + nx.number_connected_components(G)
        assert gf2_rank(edge_vectors(G, cyc)) == len(cyc)
        assert sum(c.weight for c in cyc) == pytest.approx(nx_mcb_weight(G), rel=1e-9)


def test_depina_on_slam_graph_and_errors():
    G = slam_graph(150, seed=2)
    assert sum(c.weight for c in depina(G)) == pytest.approx(nx_mcb_weight(G), rel=1e-9)
    H = nx.Graph()
    H.add_edge(1, 2, weight=-1.0)
    with pytest.raises(ValueError, match="weight"):
        depina(H)
    with pytest.raises(ValueError):
        depina(nx.DiGraph())
    huge = nx.cycle_graph(3)
    nx.set_edge_attributes(huge, 1e307, "weight")  # the cycle's weight would be inf
    with pytest.raises(ValueError, match=r"at most 1e\+300"):
        depina(huge)
    # the weights CycleBasis refuses (a bool, text, bytes) are refused here too: float() took them
    for bad in (True, np.bool_(True), "2.5", b"3", None, 10**400):
        odd = nx.cycle_graph(3)
        nx.set_edge_attributes(odd, 1.0, "weight")
        odd.edges[0, 1]["weight"] = bad
        with pytest.raises(ValueError, match=r"edge \(0, 1\) has"):
            depina(odd)
    ok = nx.cycle_graph(3)
    nx.set_edge_attributes(ok, np.float32(1.5), "weight")
    assert [c.weight for c in depina(ok)] == [4.5]
    # a user's report: weight="w" on a graph without it said "non-numeric weight None", and a
    # list for the graph was an AttributeError from inside
    with pytest.raises(ValueError, match=r"^edge \(0, 1\) has no 'w' attribute \(its attributes: \['weight'\]\)$"):
        depina(ok, weight="w")
    with pytest.raises(TypeError, match=r"^depina needs a networkx.Graph, got list$"):
        depina([(0, 1), (1, 2), (2, 0)])  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^depina: weight is the name of an edge attribute, got int 1$"):
        depina(ok, weight=1)  # type: ignore[arg-type]


def strip_basis(length: int, seed: int = 0) -> CycleBasis:
    """A corridor three maps wide: every basis cycle is a short square."""
    rng = random.Random(seed)
    b = CycleBasis()
    b.add_node((0, 0))
    b.add_node((0, 1), parent=(0, 0), weight=rng.uniform(0.8, 1.2))
    b.add_node((0, 2), parent=(0, 1), weight=rng.uniform(0.8, 1.2))
    for i in range(1, length):
        for j in range(3):
            b.add_node((i, j), parent=(i - 1, j), weight=rng.uniform(0.8, 1.2))
        b.add_edge((i, 0), (i, 1), rng.uniform(0.8, 1.2))
        b.add_edge((i, 1), (i, 2), rng.uniform(0.8, 1.2))
    return b


def test_locality_work_does_not_grow_with_the_graph():
    """With short basis cycles, an update's work (stats) is the same at 300 and 3,000 maps.

    Every result is checked against depina at 300 maps, one of each kind at 3,000 (a
    depina there takes about 6 s, and the other tests check exactness on many more graphs)."""
    work = {}
    for length in (100, 1000):
        base = strip_basis(length)
        assert len(base) == 3 * length
        w = []
        for i in (length // 3, length // 2, 2 * length // 3):
            checked = length == 100 or i == length // 2
            b = base.copy()
            b.add_edge((i, 0), (i + 1, 2), 1.3)
            w.append(b.stats["settled"] + b.stats["filter_settled"])
            if checked:
                assert_minimum_basis(b)
            b = base.copy()
            b.fuse((i, 0), (i + 1, 1))
            w.append(b.stats["settled"] + b.stats["filter_settled"])
            if checked:
                assert_minimum_basis(b)
        work[length] = sum(w)
    assert work[1000] <= 1.3 * work[100], work
    assert work[1000] < 0.05 * 3000 * 6, work


def ring_with_tail(ring: int, tail: int) -> CycleBasis:
    """A ring of ``ring`` unit edges (one cycle, every edge private) with a path of
    ``tail`` unit edges hanging off node ("r", 0)."""
    b = CycleBasis()
    chain(b, [("r", i) for i in range(ring)], [1.0] * (ring - 1))
    b.add_edge(("r", ring - 1), ("r", 0), 1.0)
    chain(b, [("r", 0)] + [("t", i) for i in range(tail)], [1.0] * tail, root=False)
    return b


def test_private_edges_keep_the_filter_from_searching_a_far_heavy_cycle():
    """A loop closure near a heavy cycle whose edges are all private cannot replace it
    (whatever replaces it contains all of it), so the CycleSet ball stays small:
    without the private-edge certificate it had to reach half the ring's length."""
    b = ring_with_tail(200, 12)
    b.add_edge(("t", 4), ("t", 9), 1.5)
    # 203 without it: the ball reached 100 m (half the ring) around the tail
    assert b.stats["filter_settled"] < 20, b.stats
    assert_minimum_basis(b)
    b.fuse(("t", 6), ("t", 9))
    assert b.stats["filter_settled"] < 20, b.stats
    assert_minimum_basis(b)


@pytest.mark.parametrize("across", [40, 100, 160])
def test_private_edges_do_not_hide_a_shortcut_across_the_cycle(across):
    """The certificate must not clear a cycle that the new chord shortcuts: a chord
    across the ring (its end on the ring, the other side 40-160 edges along it) splits it."""
    b = ring_with_tail(200, 12)
    b.add_edge(("r", 0), ("r", across), 2.0)
    assert sorted(c.weight for c in b.cycles()) == [2.0 + min(across, 200 - across), 2.0 + max(across, 200 - across)]
    assert_minimum_basis(b)
    b = ring_with_tail(200, 12)
    b.add_edge(("t", 3), ("r", across), 2.0)  # from the tail: the center is off the ring
    assert_minimum_basis(b)


@settings(max_examples=30, deadline=None)
@given(st.integers(min_value=0, max_value=2**31 - 1))
def test_property_rings_with_private_edges_stay_minimum(seed):
    """Graphs made of long rings (cycles with many private edges, the private-edge
    certificate's case) joined by paths, then loop closures and fusions anywhere, near
    and far from the rings, with random weights: minimum after every operation."""
    rng = random.Random(seed)
    b = CycleBasis()
    nodes: list = []
    for r in range(rng.randint(1, 3)):
        ring = [(r, i) for i in range(rng.randint(5, 30))]
        if nodes:
            b.add_node(ring[0], parent=rng.choice(nodes), weight=rng.uniform(0.5, 3.0))
        else:
            b.add_node(ring[0])
        for a, c in zip(ring, ring[1:]):
            b.add_node(c, parent=a, weight=rng.uniform(0.5, 2.0))
        b.add_edge(ring[-1], ring[0], rng.uniform(0.5, 2.0))
        nodes += ring
    for _ in range(12):
        if len(b) < 4:
            break
        u, v = rng.sample(b.nodes(), 2)
        G = b.graph()
        if rng.random() < 0.6:
            if not G.has_edge(u, v):
                b.add_edge(u, v, rng.choice([rng.uniform(0.2, 4.0), 1.0]))
        else:
            after = (set(G[u]) | set(G[v])) - {u, v}
            named = {x: rng.uniform(0.2, 4.0) for x in after if rng.random() < 0.3}
            b.fuse(u, v, weights=named)
        assert_minimum_basis(b)


def test_witnesses_shrink_to_a_private_edge():
    """A cycle with an edge on no other basis cycle gets that edge as its witness
    (same functional, a cut apart), so witnesses stay O(1) on corridor graphs."""
    from mrslam.mcb.random_graphs import build_incrementally, corridor_graph

    b = build_incrementally(corridor_graph(400, seed=2))
    assert len(b.cycles()) > 50
    for c, S in b._S.items():
        private = [e for e in S if b._edge_cycles.get(e) == {c}]
        assert len(S) == 1 and private, (c, S)
    b.check()
    b.fuse(100, 299)
    b.add_edge(50, 348, 2.05)
    b.check()
    assert max(len(S) for S in b._S.values()) == 1


def _state(b):
    g = b.graph()
    return (sorted((repr(u), repr(v), d["weight"], d["kind"]) for u, v, d in g.edges(data=True)),
            sorted((c.weight, c.edges) for c in b.cycles()), b.weight(), sorted(map(repr, b.graphs())))


@pytest.mark.parametrize("seed", [1, 2])
def test_copies_stay_independent_through_random_operations(seed):
    """Copies taken along a random SLAM run are untouched by the original's later
    operations and vice versa (copy shares no container that is changed in place)."""
    w = SlamWorld(seed=seed, robots=3, park=20.0)
    copies = []
    for step in range(240):
        w.random_op()
        if step % 40 == 39:
            c = w.basis.copy()
            copies.append((c, _state(c)))
            # the copy lives on as its own basis: its operations must not reach the original
            before = _state(w.basis)
            c2 = w.basis.copy()
            nodes = c2.nodes()
            c2.fuse(nodes[1], nodes[-1])
            assert _state(w.basis) == before
    for c, state in copies:
        assert _state(c) == state
        c.check()
    w.basis.check()


def test_copy_is_independent():
    a = strip_basis(20)
    b = a.copy()
    b.fuse((5, 0), (6, 1))
    b.add_edge((10, 0), (11, 2), 1.1)
    assert (6, 1) in a and (6, 1) not in b
    a.check()
    b.check()
    assert a.weight() != b.weight()


# --------------------------------------------------------------- bad input
def bad_input_basis() -> CycleBasis:
    b = CycleBasis()
    chain(b, list("abcde"), [1.0, 1.0, 1.0, 1.0])
    b.add_edge("e", "a", 1.5)
    b.add_edge("b", "d", 1.2)
    b.add_node("z")
    chain(b, ["z", "y"], [1.0], root=False)
    return b


BAD_CALLS = [
    ("add_node", ("a",), {}, ValueError, "already exists"),
    ("add_node", ("q",), {"parent": "a"}, ValueError, "weight"),
    ("add_node", ("q",), {"weight": 1.0}, ValueError, "parent"),
    ("add_node", ("q",), {"parent": "nope", "weight": 1.0}, KeyError, "nope"),
    ("add_node", ("q",), {"parent": "a", "weight": 0.0}, ValueError, "weight"),
    ("add_node", ("q",), {"parent": "a", "weight": -2.0}, ValueError, "weight"),
    ("add_node", ("q",), {"parent": "a", "weight": float("nan")}, ValueError, "weight"),
    ("add_node", ("q",), {"parent": "a", "weight": float("inf")}, ValueError, "weight"),
    ("add_node", ("q",), {"parent": "a", "weight": "far"}, ValueError, "weight"),
    ("add_node", ("q",), {"parent": "a", "weight": "1"}, ValueError, "weight '1' is not a number"),
    ("add_node", ("q",), {"priority": "2"}, ValueError, "priority '2' is not a number"),
    ("add_node", (None,), {}, ValueError, "None cannot be a node key"),
    ("add_node", (None,), {"parent": "a", "weight": 1.0}, ValueError, "None cannot be a node key"),
    # a NaN key passed every lookup (dicts match it by identity) but failed the basis' == tests:
    # check() broke and fuse(b, nan) looped forever in _shift_depth
    ("add_node", (float("nan"),), {}, ValueError, "not equal to itself"),
    ("add_node", (np.float64("nan"),), {"parent": "a", "weight": 1.0}, ValueError, "not equal to itself"),
    ("add_node", (["x"],), {}, ValueError, r"must be hashable, got \['x'\] \(list\)"),
    ("add_edge", ("a", "a", 1.0), {}, ValueError, "self-loop"),
    ("add_edge", ("a", "z", 1.0), {}, ValueError, "different graphs"),
    ("add_edge", ("a", "ghost", 1.0), {}, KeyError, "ghost"),
    ("add_edge", ("a", "c", float("nan")), {}, ValueError, "weight"),
    ("add_edge", ("a", "c", 0), {}, ValueError, "weight"),
    ("add_edge", ("a", "c", 1e307), {}, ValueError, r"at most 1e\+300"),  # sums overflowed mid-update
    ("add_node", ("q",), {"parent": "a", "weight": 1e301}, ValueError, r"at most 1e\+300"),
    ("fuse", ("a", "c"), {"weights": {"b": 1.5e300}}, ValueError, r"at most 1e\+300"),
    ("add_edge", ("a", "b", 1.0), {}, ValueError, "adjacent"),
    ("fuse", ("a", "a"), {}, ValueError, "itself"),
    ("fuse", ("a", "ghost"), {}, KeyError, "ghost"),
    ("fuse", ("a", "c"), {"weights": {"z": 1.0}}, ValueError, "not adjacent"),
    ("fuse", ("a", "c"), {"weights": {"b": -1.0}}, ValueError, "weight"),
    ("fuse", ("a", "c"), {"weights": {"b": 1.0, "d": float("inf")}}, ValueError, "weight"),
    ("fuse", ("a", "c"), {"weights": {"b": "1"}}, ValueError, "not a number"),
    ("fuse", ("a", "c"), {"weights": "c"}, ValueError, "weights must map neighbours"),
    ("fuse", ("a", "c"), {"weights": 5}, ValueError, "weights must map neighbours"),
    ("add_edge", ("a", "c", "1.5"), {}, ValueError, "not a number"),
    ("root", ("ghost",), {}, KeyError, "ghost"),
    ("parent", ("ghost",), {}, KeyError, "ghost"),
]


@pytest.mark.parametrize("method,args,kwargs,exc,match", BAD_CALLS, ids=[f"{c[0]}-{i}" for i, c in enumerate(BAD_CALLS)])
def test_bad_input_is_rejected_and_leaves_the_basis_unchanged(method, args, kwargs, exc, match):
    b = bad_input_basis()
    before = snapshot(b)
    with pytest.raises(exc, match=match) as info:
        getattr(b, method)(*args, **kwargs)
    assert isinstance(info.value, MrslamError)
    assert snapshot(b) == before
    b.check()
    # and the basis still works afterwards
    b.add_node("ok", parent="c", weight=1.0)
    b.add_edge("ok", "e", 1.0)
    assert_minimum_basis(b)


def test_unknown_key_error_names_the_key():
    b = bad_input_basis()
    with pytest.raises(KeyError) as info:
        b.fuse("a", ("robot", 9))
    assert "('robot', 9)" in str(info.value)


def _basis_of(G: nx.Graph) -> CycleBasis:
    """A CycleBasis holding G (a BFS tree, then the other edges as chords)."""
    b = CycleBasis()
    root = min(G)
    b.add_node(root)
    for p, k in nx.bfs_edges(G, root):
        b.add_node(k, parent=p, weight=G[p][k]["weight"])
    tree = {frozenset(e) for e in nx.bfs_edges(G, root)}
    for u, v, w in G.edges(data="weight"):
        if frozenset((u, v)) not in tree:
            b.add_edge(u, v, w)
    return b


@pytest.mark.parametrize("kind", ["geometric", "grid ties", "ring far ends", "star"])
def test_a_new_chords_cycle_is_a_shortest_path_between_its_ends_plus_the_chord(kind):
    # the bidirectional search must return the lightest cycle through the chord, simple;
    # a wrong one would not break exactness (the repair finds the lighter cycle), only speed
    rng = random.Random(7)
    if kind == "geometric":
        G = nx.random_geometric_graph(60, 0.25, seed=3)
        G = G.subgraph(max(nx.connected_components(G), key=len)).copy()
        for u, v in G.edges:
            G[u][v]["weight"] = math.dist(G.nodes[u]["pos"], G.nodes[v]["pos"]) + 1e-3
    elif kind == "grid ties":
        G = nx.convert_node_labels_to_integers(nx.grid_2d_graph(7, 7))
        nx.set_edge_attributes(G, 1.0, "weight")
    elif kind == "ring far ends":
        G = nx.cycle_graph(40)
        nx.set_edge_attributes(G, 1.0, "weight")
    else:
        G = nx.star_graph(50)
        nx.set_edge_attributes(G, 2.0, "weight")
    base = _basis_of(G)
    pairs = [(u, v) for u in G for v in G if u < v and not G.has_edge(u, v)]
    for u, v in rng.sample(pairs, min(40, len(pairs))):
        b = base.copy()
        w = rng.uniform(0.1, 3.0)
        e = b._new_edge(u, v, w)
        weight, edges = b._chord_cycle(e)
        expected = nx.shortest_path_length(G, u, v, weight="weight") + w
        assert math.isclose(weight, expected, rel_tol=1e-12), (kind, u, v, weight, expected)
        H = nx.Graph()
        for f in edges:
            H.add_edge(*b._ends[f])
        assert e in edges and len(set(edges)) == len(edges)
        assert nx.is_connected(H) and all(d == 2 for _, d in H.degree), "not a simple cycle"


def test_regression_cross_graph_fusion_that_lightens_an_edge_off_the_basis_cycle():
    # mutation run (M24): a cross-graph fusion that makes an edge lighter must repair; the triangle
    # y-t-q (6.3) must replace y-p-q (7.0) although it is not the basis cycle through the lighter edge.
    # Only a tie-weight state machine caught the mutant, after ~340 s
    b = CycleBasis()
    b.add_node("a", priority=0)
    b.add_node("y", priority=1)
    b.add_node("p", parent="y", weight=1.0)
    b.add_node("q", parent="p", weight=1.0)
    b.add_node("t", parent="y", weight=1.0)
    b.add_edge("t", "q", 1.2)
    b.add_edge("y", "q", 5.0)
    b.fuse("a", "y", weights={"t": 0.1})
    b.check()
    assert math.isclose(b.weight(), 9.6)  # the mutant kept 10.3
    assert math.isclose(b.weight(), sum(c.weight for c in depina(b.graph())))


def test_the_exact_total_keeps_the_small_terms_a_float_sum_loses():
    # mutation run (M17): without its partials the running total is a plain float sum; the drift tests missed it
    from mrslam.mcb.basis import _ExactSum

    s = _ExactSum()
    for x in (1e16, 1.0, -1e16):
        s.add(x)
    assert s.value() == 1.0


# ------------------------------------------------- interrupted updates, copies, check()
def _interrupted(monkeypatch, basis: CycleBasis, call) -> None:
    """Run ``call(basis)`` with an interrupt where a Ctrl-C can land: inside the repair."""

    def interrupt(self, *args, **kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(CycleBasis, "_repair", interrupt)
        with pytest.raises(KeyboardInterrupt):
            call(basis)


def _theta_with_tail() -> CycleBasis:
    b = theta_basis()
    for i, parent in enumerate(["q"] + list(range(9))):
        b.add_node(i, parent=parent, weight=1.0)
    return b


def test_an_interrupted_update_refuses_every_later_call(monkeypatch):
    # a user's report: a fuse interrupted after the weights changed left cycles weighing 12
    # and 13 reported as 3 and 4; check() passed, and later calls went on from that state
    from mrslam.errors import IncompleteUpdateError

    b = _theta_with_tail()
    b.add_node("Z")
    before = b.copy()
    _interrupted(monkeypatch, b, lambda b: b.fuse("x1", "Z", weights={"p": 5.0, "x2": 5.0}))
    message = r"fuse\('x1', 'Z'\) stopped part-way \(KeyboardInterrupt\), so the basis is inconsistent"
    for read in (b.weight, b.cycles, b.graph, b.chords, b.copy, lambda: len(b), lambda: "p" in b,
                 lambda: b.root("p"), lambda: b.add_edge(9, 5, 1.0), lambda: b.add_node("new")):
        with pytest.raises(IncompleteUpdateError, match=message):
            read()
    with pytest.raises(AssertionError, match=r"stopped part-way \(KeyboardInterrupt\): the basis is inconsistent"):
        b.check()
    # the copy taken before is untouched and goes on as a minimum basis
    before.fuse("x1", "Z", weights={"p": 5.0, "x2": 5.0})
    before.check(minimum=True)
    assert_minimum_basis(before, oracle="networkx")
    # so does an add_edge or add_node stopped part-way
    for call in (lambda b: b.add_edge(0, 9, 2.0), ):
        c = _theta_with_tail()
        _interrupted(monkeypatch, c, call)
        with pytest.raises(IncompleteUpdateError, match=r"add_edge\(0, 9\) stopped part-way"):
            c.weight()


def test_a_manager_rolls_an_interrupted_update_back(monkeypatch):
    # the manager restores its copy into the same object: the flag must not survive that
    from mrslam.keys import MapKey
    from mrslam.runner import demo_run

    manager, _ = demo_run()
    basis = manager.basis
    weight, cycles = basis.weight(), [c.edge_set() for c in basis.cycles()]

    def interrupt(self, *args, **kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(CycleBasis, "_repair", interrupt)
        with pytest.raises(KeyboardInterrupt):
            with manager._transaction():
                basis.fuse(MapKey(1, 0), MapKey(1, 2))
    assert manager.basis is basis and basis.weight() == weight
    assert [c.edge_set() for c in basis.cycles()] == cycles
    basis.check(minimum=True)


def test_copy_copy_is_an_independent_copy():
    # a user's report: copy.copy shared the tables; the original then held the copy's
    # hexagon, and one more call on it reused an edge id ("edge 0-5 corrupt")
    import copy

    b = CycleBasis()
    chain(b, list(range(6)), [1.0] * 5)
    s = copy.copy(b)
    s.add_edge(0, 5, 1.0)
    assert b.cycles() == [] and len(s.cycles()) == 1
    b.add_edge(0, 3, 1.0)
    b.check(minimum=True)
    s.check(minimum=True)
    assert [c.weight for c in b.cycles()] == [4.0] and [c.weight for c in s.cycles()] == [6.0]


def test_check_sees_a_stale_cycle_weight_and_a_missing_cycle_object():
    import dataclasses

    b = CycleBasis()
    chain(b, list(range(6)), [1.0] * 5)
    b.add_edge(0, 5, 1.0)
    (c,) = b._cobj
    good = b._cobj[c]
    b._cobj[c] = dataclasses.replace(good, weight=3.0)  # the edges sum to 6
    with pytest.raises(AssertionError, match="Cycle weight stale"):
        b.check()
    del b._cobj[c]
    with pytest.raises(AssertionError, match="cycle object missing"):  # was a KeyError
        b.check()
    b._cobj[c] = good
    b.check(minimum=True)



def test_cycles_compare_as_edge_sets_so_two_bases_compare_as_sets():
    # a user's report: on a 300-node walk the basis and depina had 90 equal edge sets but
    # only 42 equal Cycle objects (another start node or direction), so set(...) == set(...)
    # was False for identical bases
    from mrslam.mcb.random_graphs import build_incrementally, slam_graph

    b = build_incrementally(slam_graph(300, seed=3))
    ours, batch = b.cycles(), depina(b.graph())
    assert set(ours) == set(batch) and len(set(ours)) == len(ours) == len(batch)
    assert sum(c.nodes != d.nodes for c, d in zip(sorted(ours, key=hash), sorted(batch, key=hash))) > 0
    c = ours[0]
    flipped = Cycle(c.nodes[::-1], tuple((y, x) for x, y in c.edges[::-1]), c.weight)
    assert flipped == c and hash(flipped) == hash(c) and flipped != ours[1]


@pytest.mark.parametrize("seed", range(6))
def test_cycles_within_is_the_basis_cycles_inside_the_nodes_found_locally(seed):
    """cycles_within(nodes) == the cycles of cycles() whose nodes are all in nodes, same order,
    on random balls and random subsets after every few SLAM-like operations."""
    rng = random.Random(seed)
    w = SlamWorld(seed=seed, robots=2, park=20.0, p_edge_fuse=0.06)
    b = w.basis
    for step in range(120):
        w.random_op()
        if step % 10:
            continue
        G = b.graph()
        center = rng.choice(b.nodes())
        ball = set(nx.single_source_shortest_path_length(G, center, cutoff=rng.randint(0, 4)))
        some = set(rng.sample(b.nodes(), rng.randint(0, len(b))))
        for nodes in (ball, some, set(b.nodes())):
            expected = [c for c in b.cycles() if set(c.nodes) <= nodes]
            got = b.cycles_within(nodes)
            assert [c.nodes for c in got] == [c.nodes for c in expected]
            assert all(x is y for x, y in zip(got, expected))  # the basis's own Cycle objects
    with pytest.raises(KeyError, match="unknown node 'nowhere'"):
        b.cycles_within([b.nodes()[0], "nowhere"])


def test_cycles_within_refuses_a_single_key_or_a_non_iterable_by_name():
    """``cycles_within(5)`` raised Python's own "'int' object is not iterable", and one
    string key was read as its characters (an UnknownKeyError naming 'r'): both now say
    what ``nodes`` must be. Generators and sets of string keys still work."""
    b = CycleBasis()
    b.add_node("r1:0")
    b.add_node("r1:1", parent="r1:0", weight=1.0)
    b.add_node("r1:2", parent="r1:1", weight=1.0)
    b.add_edge("r1:0", "r1:2", 1.5)
    for bad, what in ((5, "int 5"), ("r1:0", "one str 'r1:0'"), (b"r1", "one bytes b'r1'"), (None, "NoneType None")):
        with pytest.raises(TypeError, match=f"cycles_within: nodes must be an iterable of node keys, got {re.escape(what)}"):
            b.cycles_within(bad)
    assert len(b.cycles_within(k for k in ("r1:0", "r1:1", "r1:2"))) == 1
    assert len(b.cycles_within({"r1:0", "r1:1", "r1:2"})) == 1


def test_the_random_graph_helpers_check_their_sizes_first():
    """helper-73's report: slam_graph(0) and slam_graph(True) gave one node, -1 a math domain
    error, density=0 and rung_every=0 ZeroDivisionErrors, SlamWorld(robots=0) failed at its
    first op, and build_incrementally(G, upto=25) on 20 nodes raised KeyError(20) with the
    caller's basis half built."""
    from mrslam.mcb.random_graphs import build_incrementally, corridor_graph, slam_graph

    for call, message in (
        (lambda: slam_graph(0), r"slam_graph: n must be an integer >= 1, got 0"),
        (lambda: slam_graph(True), r"slam_graph: n must be an integer >= 1, got True"),
        (lambda: slam_graph(10, density=0), r"slam_graph: density must be a finite number > 0"),
        (lambda: corridor_graph(-2), r"corridor_graph: n must be an integer >= 2"),
        (lambda: corridor_graph(10, rung_every=0), r"corridor_graph: rung_every must be a finite number > 0"),
        (lambda: SlamWorld(robots=0), r"SlamWorld: robots must be an integer >= 1"),
        (lambda: build_incrementally(nx.Graph()), r"build_incrementally: G must have nodes 0\.\.n-1"),
        (lambda: build_incrementally(slam_graph(20), upto=0), r"build_incrementally: upto must be an integer >= 1"),
    ):
        with pytest.raises(ValueError, match="^" + message):
            call()
    b = CycleBasis()
    with pytest.raises(ValueError, match=r"^build_incrementally: upto 25 is more than the graph's 20 nodes$"):
        build_incrementally(slam_graph(20), upto=25, basis=b)
    assert len(b) == 0  # the caller's basis untouched
    assert slam_graph(np.int64(1)).number_of_nodes() == 1 and corridor_graph(2).number_of_nodes() == 2


def test_fusing_two_nodes_at_equal_depth_keeps_the_first():
    """The docstring said only "the node nearer the root"; at equal depth ``u`` survives,
    joined by a branch-free pair (siblings, cousins) or by a chord."""
    for u, v in (("b", "c"), ("c", "b"), ("d", "e"), ("e", "d")):
        b = CycleBasis()
        b.add_node("a")
        for parent, key in (("a", "b"), ("a", "c"), ("b", "d"), ("c", "e")):
            b.add_node(key, parent=parent, weight=1.0)
        if {u, v} == {"d", "e"}:
            b.add_edge("d", "e", 1.0)  # a chord between them
        assert b.fuse(u, v) == u
        assert_minimum_basis(b, oracle="networkx")
