"""Adversarial tests of mrslam.mcb.CycleBasis.

Random operation sequences (Hypothesis state machines) on small graphs with
arbitrary, non-geometric weights -- ties, mixed magnitudes, fusions whose
``weights`` raise or lower edges, root fusions, cross-graph fusions in various
priority orders -- checked after every step against an independent model of the
graph and against networkx's minimum cycle basis; rejected calls must leave the
basis unchanged; copies must be independent. The bugs this file found are kept
as regression tests at the end of the file (fixed in the engine).
"""

from __future__ import annotations

import math
import os
import random

import networkx as nx
import pytest
from hypothesis import HealthCheck, event, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

from mcb_helpers import chain, gf2_rank, nx_mcb_weight, three_routes

from mrslam.errors import MrslamError
from mrslam.mcb import CycleBasis, depina

MAX_NODES = 15


# ----------------------------------------------------------------- oracles


def weight_tol(G: nx.Graph) -> float:
    """Absolute tolerance for comparing totals: round-off of sums of the edge weights."""
    wmax = max((d["weight"] for _, _, d in G.edges(data=True)), default=1.0)
    return 1e-9 * wmax * max(1, G.number_of_edges())


def assert_minimum(b: CycleBasis, model: nx.Graph | None = None, oracle: str = "networkx") -> None:
    """Everything the claim promises after an operation (weights only: ties allowed)."""
    b.check()
    G = b.graph()
    if model is not None:
        assert set(G.nodes) == set(model.nodes)
        assert {frozenset(e) for e in G.edges} == {frozenset(e) for e in model.edges}
        for u, v in model.edges:
            assert G[u][v]["weight"] == model[u][v]["weight"], (u, v, G[u][v]["weight"], model[u][v]["weight"])
    n, m, c = G.number_of_nodes(), G.number_of_edges(), nx.number_connected_components(G)
    cycles = b.cycles()
    assert len(cycles) == m - n + c
    index = {frozenset(e): i for i, e in enumerate(G.edges)}
    vecs = []
    for cyc in cycles:
        assert len(set(cyc.nodes)) == len(cyc.nodes) >= 3, cyc.nodes
        assert len(cyc.edges) == len(cyc.nodes)
        v = 0
        for x, y in cyc.edges:
            assert G.has_edge(x, y), (x, y)
            v |= 1 << index[frozenset((x, y))]
        vecs.append(v)
        assert math.isclose(cyc.weight, math.fsum(G[x][y]["weight"] for x, y in cyc.edges), rel_tol=1e-12)
    assert gf2_rank(vecs) == len(cycles)
    tol = weight_tol(G)
    ours = math.fsum(cyc.weight for cyc in cycles)
    ref = nx_mcb_weight(G) if oracle == "networkx" else math.fsum(x.weight for x in depina(G))
    assert math.isclose(ours, ref, rel_tol=1e-9, abs_tol=tol), (ours, ref)
    assert math.isclose(b.weight(), ours, rel_tol=1e-9, abs_tol=tol), (b.weight(), ours)
    # per-graph weights add up
    assert math.isclose(math.fsum(b.weight(r) for r in b.graphs()), ours, rel_tol=1e-9, abs_tol=tol)


def snapshot(b: CycleBasis):
    G = b.graph()
    chords, C, S = b.matrices()
    return (
        sorted((repr(sorted(map(repr, (u, v)))), d["weight"], d["kind"]) for u, v, d in G.edges(data=True)),
        sorted(map(repr, G.nodes)),
        sorted((repr(sorted(map(repr, c.edge_set()), key=repr)), c.weight) for c in b.cycles()),
        [(repr(n), repr(b.parent(n)), repr(b.root(n)), b.depth(n)) for n in b.nodes()],
        b.weight(),
        [repr(r) for r in b.graphs()],
        [repr(sorted(b.members(r), key=repr)) for r in b.graphs()],
        repr(chords),
        C.tolist(),
        S.tolist(),
    )



# ------------------------------------------------------------ weight strategies
TIES = st.sampled_from([1.0, 2.0, 3.0])
MAGNITUDES = st.sampled_from([1e-3, 3e-3, 1e-2, 0.1, 0.5, 1.0, 2.0, 10.0, 100.0, 1e3]) | st.floats(
    min_value=1e-3, max_value=1e3, allow_nan=False, allow_infinity=False
)
GENERIC = st.floats(min_value=0.05, max_value=20.0, allow_nan=False, allow_infinity=False)
NEAR_TIES = st.sampled_from([1.0, 1.0 + 1e-7, 1.0 - 1e-7, 2.0, 2.0 + 1e-7, 3.0 - 1e-7])

BAD_WEIGHTS = [0, 0.0, -0.0, -1.0, -1e-300, float("nan"), float("inf"), float("-inf"), "far", None, True, False, [1.0], 1j]


# ------------------------------------------------------------ the state machine
class MCBMachine(RuleBasedStateMachine):
    """Drives a CycleBasis and an independent model (networkx graph + ranks)."""

    weights = GENERIC

    def __init__(self) -> None:
        super().__init__()
        self.b = CycleBasis()
        self.model = nx.Graph()
        self.gid: dict = {}  # node -> model graph id
        self.rank: dict = {}  # model graph id -> rank tuple
        self.groot: dict = {}  # model graph id -> root
        self.seq = 0
        self.next_key = 0
        self.copies: list = []  # (copy, snapshot) pairs that must never change

    # -- helpers
    def _key(self):
        self.next_key += 1
        return self.next_key

    def _members(self, g):
        return [x for x in self.model if self.gid[x] == g]

    def _new_graph(self, priority):
        k = self._key()
        if priority is None:
            self.b.add_node(k)
        else:
            self.b.add_node(k, priority=priority)
        self.model.add_node(k)
        self.gid[k] = self.seq
        self.rank[self.seq] = (float(priority) if priority is not None else float(self.seq), self.seq)
        self.groot[self.seq] = k
        self.seq += 1
        return k

    def _model_fuse(self, u, v, named, survivor):
        """Contract v-u into the survivor in the model, following the documented rules."""
        other = v if survivor == u else u
        assert survivor in (u, v)
        s, a = survivor, other
        gs, ga = self.gid[s], self.gid[a]
        if gs != ga:
            # survivor in the higher-priority graph, whose root is kept
            assert self.rank[gs] < self.rank[ga], "survivor not in the higher-priority graph"
            for x in self._members(ga):
                self.gid[x] = gs
            del self.rank[ga]
            del self.groot[ga]
        for x in list(self.model[a]):
            if x == s:
                continue
            wa = self.model[a][x]["weight"]
            if self.model.has_edge(s, x):
                ws = self.model[s][x]["weight"]
                self.model[s][x]["weight"] = named.get(x, min(ws, wa))
            else:
                self.model.add_edge(s, x, weight=wa)
        self.model.remove_node(a)
        del self.gid[a]
        for x, w in named.items():
            self.model[s][x]["weight"] = w

    # -- rules
    @initialize(priority=st.none() | st.integers(-3, 3))
    def start(self, priority):
        self._new_graph(priority)

    @precondition(lambda self: len(self.model) < MAX_NODES and len(self.rank) < 5)
    @rule(priority=st.none() | st.integers(-3, 3) | st.floats(-10, 10))
    def new_graph(self, priority):
        self._new_graph(priority)

    @precondition(lambda self: len(self.model) < MAX_NODES - 4)
    @rule(data=st.data(), count=st.integers(2, 5))
    def grow(self, data, count):
        """A burst of nodes, each hanging from a random node, closing a chord to another."""
        for _ in range(count):
            parent = data.draw(st.sampled_from(sorted(self.model)))
            k = self._key()
            w = data.draw(self.weights)
            self.b.add_node(k, parent=parent, weight=w)
            self.model.add_edge(parent, k, weight=float(w))
            self.gid[k] = self.gid[parent]
            cands = [x for x in sorted(self.model) if self.gid[x] == self.gid[k] and not self.model.has_edge(x, k) and x != k]
            if cands and data.draw(st.booleans()):
                x = data.draw(st.sampled_from(cands))
                w = data.draw(self.weights)
                self.b.add_edge(k, x, w)
                self.model.add_edge(k, x, weight=float(w))

    @precondition(lambda self: len(self.model) < MAX_NODES)
    @rule(data=st.data())
    def add_node(self, data):
        parent = data.draw(st.sampled_from(sorted(self.model)))
        w = data.draw(self.weights)
        k = self._key()
        self.b.add_node(k, parent=parent, weight=w)
        self.model.add_edge(parent, k, weight=float(w))
        self.gid[k] = self.gid[parent]
        assert self.b.parent(k) == parent
        assert self.b.edge_kind(parent, k) == "branch"

    def _open_pairs(self):
        return [
            (u, v)
            for u in sorted(self.model)
            for v in sorted(self.model)
            if u < v and self.gid[u] == self.gid[v] and not self.model.has_edge(u, v)
        ]

    def _same_pairs(self):
        return [(u, v) for u in sorted(self.model) for v in sorted(self.model) if u != v and self.gid[u] == self.gid[v]]

    @precondition(lambda self: self._open_pairs())
    @rule(data=st.data())
    def add_edge(self, data):
        pairs = self._open_pairs()
        u, v = data.draw(st.sampled_from(pairs))
        if data.draw(st.booleans()):
            u, v = v, u
        w = data.draw(self.weights)
        self.b.add_edge(u, v, w)
        self.model.add_edge(u, v, weight=float(w))

    def _fuse(self, data, u, v):
        after = (set(self.model[u]) | set(self.model[v])) - {u, v}
        named = {}
        if after and data.draw(st.booleans()):
            for x in data.draw(st.lists(st.sampled_from(sorted(after)), unique=True, max_size=len(after))):
                named[x] = float(data.draw(self.weights))
        same = self.gid[u] == self.gid[v]
        du, dv = self.b.depth(u), self.b.depth(v)
        pu, pv = self.b.parent(u), self.b.parent(v)
        keep_root = None
        if not same:
            g = min((self.gid[u], self.gid[v]), key=lambda g: self.rank[g])
            keep_root = self.groot[g]
        s = self.b.fuse(u, v, weights=named or None)
        if same:
            # the survivor is the node nearer the root (the parent, for a branch)
            assert s in (u, v)
            assert (du if s == u else dv) <= (dv if s == u else du)
            if pu == v:
                assert s == v
            if pv == u:
                assert s == u
        self._model_fuse(u, v, named, s)
        if keep_root is not None:
            assert self.b.root(s) == keep_root
        assert (u if s == v else v) not in self.b

    @precondition(lambda self: any(self.model.degree(x) for x in self.model))
    @rule(data=st.data())
    def fuse_adjacent(self, data):
        edges = sorted(tuple(sorted(e)) for e in self.model.edges)
        u, v = data.draw(st.sampled_from(edges))
        if data.draw(st.booleans()):
            u, v = v, u
        self._fuse(data, u, v)

    @precondition(lambda self: self._same_pairs())
    @rule(data=st.data())
    def fuse_same_graph(self, data):
        u, v = data.draw(st.sampled_from(self._same_pairs()))
        self._fuse(data, u, v)

    @precondition(lambda self: len(self.model) >= 2)
    @rule(data=st.data())
    def fuse_root(self, data):
        roots = sorted(self.groot.values())
        r = data.draw(st.sampled_from(roots))
        others = sorted(x for x in self.model if x != r)
        v = data.draw(st.sampled_from(others))
        if data.draw(st.booleans()):
            self._fuse(data, r, v)
        else:
            self._fuse(data, v, r)

    @precondition(lambda self: len(self.rank) >= 2)
    @rule(data=st.data())
    def fuse_cross_graph(self, data):
        u = data.draw(st.sampled_from(sorted(self.model)))
        v = data.draw(st.sampled_from(sorted(x for x in self.model if self.gid[x] != self.gid[u])))
        self._fuse(data, u, v)

    @rule(data=st.data())
    def rejected_call(self, data):
        b = self.b
        nodes = sorted(self.model)
        x = data.draw(st.sampled_from(nodes))
        bad_w = data.draw(st.sampled_from(BAD_WEIGHTS))
        calls = [
            ("add_node", (x,), {}),
            ("add_node", (x,), {"parent": x, "weight": 1.0}),
            ("add_node", ("new",), {"parent": x}),
            ("add_node", ("new",), {"weight": 1.0}),
            ("add_node", ("new",), {"parent": "ghost", "weight": 1.0}),
            ("add_node", ("new",), {"parent": x, "weight": bad_w}),
            ("add_node", ("new",), {"parent": x, "weight": 1.0, "priority": 1}),
            ("add_node", ("new",), {"priority": float("nan")}),
            ("add_edge", (x, x, 1.0), {}),
            ("add_edge", (x, "ghost", 1.0), {}),
            ("add_edge", ("ghost", x, 1.0), {}),
            ("add_edge", (x, ["unhashable"], 1.0), {}),
            ("fuse", (x, x), {}),
            ("fuse", (x, "ghost"), {}),
            ("fuse", ("ghost", x), {}),
            ("fuse", (x, {"unhashable": 1}), {}),
        ]
        others = [y for y in nodes if y != x]
        for y in others:
            if self.gid[y] != self.gid[x]:
                calls.append(("add_edge", (x, y, 1.0), {}))
            elif self.model.has_edge(x, y):
                calls.append(("add_edge", (x, y, 1.0), {}))
                calls.append(("add_edge", (y, x, 2.0), {}))
            else:
                calls.append(("add_edge", (x, y, bad_w), {}))
            after = (set(self.model[x]) | set(self.model[y])) - {x, y}
            non = [z for z in nodes if z not in after] + ["ghost"]
            calls.append(("fuse", (x, y), {"weights": {data.draw(st.sampled_from(non)): 1.0}}))
            if after:
                good = sorted(after)
                wts = {z: 1.0 for z in good}
                wts[data.draw(st.sampled_from(good))] = bad_w
                calls.append(("fuse", (x, y), {"weights": wts}))
                wts2 = {z: 1.5 for z in good}
                wts2[data.draw(st.sampled_from(non))] = 1.0  # good names plus one bad one
                calls.append(("fuse", (x, y), {"weights": wts2}))
        method, args, kwargs = data.draw(st.sampled_from(calls))
        before = snapshot(b)
        stats_before = dict(b.stats)
        with pytest.raises(MrslamError):
            getattr(b, method)(*args, **kwargs)
        assert snapshot(b) == before, (method, args, kwargs)
        assert b.stats == stats_before
        b.check()

    @precondition(lambda self: len(self.copies) < 3)
    @rule(data=st.data())
    def copy_and_diverge(self, data):
        """A copy is independent in both directions: mutate the copy now and keep it
        frozen while the original goes on."""
        before = snapshot(self.b)
        c = self.b.copy()
        assert snapshot(c) == before
        c.check()
        nodes = sorted(self.model)
        if len(nodes) >= 2:
            u, v = data.draw(st.sampled_from([(u, v) for u in nodes for v in nodes if u < v]))
            c.fuse(u, v)
        c.add_node("copy-only", parent=c.nodes()[0], weight=1.0)
        c.check()
        assert snapshot(self.b) == before
        assert "copy-only" not in self.b
        self.copies.append((c, snapshot(c)))

    @invariant()
    def minimum_basis(self):
        event(f"cycles>={5 * (len(self.b.cycles()) // 5)}")
        assert_minimum(self.b, self.model)
        assert self.b.graphs() == [self.groot[g] for g in sorted(self.rank, key=self.rank.get)]
        for g, r in self.groot.items():
            assert self.b.members(r) == set(self._members(g))
            assert self.b.root(r) == r and self.b.parent(r) is None

    @invariant()
    def copies_unchanged(self):
        for c, snap in self.copies:
            assert snapshot(c) == snap


# MCB_ADVERSARIAL_SCALE=k runs k times as many examples, randomised (for long soak runs);
# the default is a fixed, derandomised sample so the suite is reproducible.
SCALE = int(os.environ.get("MCB_ADVERSARIAL_SCALE", "1"))
SETTINGS = dict(
    deadline=None, stateful_step_count=40, suppress_health_check=list(HealthCheck), derandomize=SCALE == 1
)


class GenericWeights(MCBMachine):
    weights = GENERIC


class TieWeights(MCBMachine):
    weights = TIES


class MagnitudeWeights(MCBMachine):
    weights = MAGNITUDES


class WideMagnitudeWeights(MCBMachine):
    """1e-4 .. 1e4: a ratio of 1e8, still inside the engine's relative tolerance."""

    weights = st.sampled_from([1e-4, 1e-2, 1.0, 1e2, 1e4]) | st.floats(min_value=1e-4, max_value=1e4)


class NearTieWeights(MCBMachine):
    weights = NEAR_TIES


TestGenericWeights = GenericWeights.TestCase
TestGenericWeights.settings = settings(max_examples=60 * SCALE, **SETTINGS)
TestTieWeights = TieWeights.TestCase
TestTieWeights.settings = settings(max_examples=60 * SCALE, **SETTINGS)
TestMagnitudeWeights = MagnitudeWeights.TestCase
TestMagnitudeWeights.settings = settings(max_examples=60 * SCALE, **SETTINGS)
TestWideMagnitudeWeights = WideMagnitudeWeights.TestCase
TestWideMagnitudeWeights.settings = settings(max_examples=30 * SCALE, **SETTINGS)
TestNearTieWeights = NearTieWeights.TestCase
TestNearTieWeights.settings = settings(max_examples=25 * SCALE, **SETTINGS)


# ------------------------------------------------------ deterministic shapes
def random_weights(rng: random.Random, kind: str):
    if kind == "ties":
        return lambda: float(rng.choice([1, 2, 3]))
    if kind == "magnitudes":
        return lambda: 10.0 ** rng.uniform(-3, 3)
    return lambda: rng.uniform(0.1, 5.0)


def test_long_chain_deep_tree_chords_and_fusions():
    """A 150-deep tree: chords to the root and far back, fusions along the chain."""
    rng = random.Random(11)
    b = CycleBasis()
    keys = list(range(150))
    chain(b, keys, [rng.uniform(0.5, 2.0) for _ in keys[1:]])
    for u, v in [(149, 0), (100, 3), (75, 74 - 50), (140, 60), (20, 130)]:
        b.add_edge(u, v, rng.uniform(0.5, 30.0))
        assert_minimum(b)
    assert max(b.depth(k) for k in b.nodes()) == 149
    for u, v, w in [(149, 148, None), (0, 1, {2: 7.0}), (100, 3, None), (50, 51, {49: 0.01}), (140, 20, None), (0, 75, {})]:
        if u in b and v in b:
            b.fuse(u, v, weights=w or None)
            assert_minimum(b)


@pytest.mark.parametrize("kind", ["generic", "ties", "magnitudes"])
@pytest.mark.parametrize("seed", range(3))
def test_complete_graph_fused_down_to_one_node(kind, seed):
    """K8 built incrementally, then fused pairwise (with random named weights) to one node."""
    rng = random.Random(seed)
    w = random_weights(rng, kind)
    b = CycleBasis()
    b.add_node(0)
    for k in range(1, 8):
        b.add_node(k, parent=rng.randrange(k), weight=w())
    pairs = [(u, v) for u in range(8) for v in range(u + 1, 8)]
    rng.shuffle(pairs)
    for u, v in pairs:
        if v not in b.neighbors(u):
            b.add_edge(u, v, w())
    assert_minimum(b)
    assert len(b.cycles()) == 28 - 7
    while len(b) > 1:
        nodes = b.nodes()
        u, v = rng.sample(nodes, 2)
        after = sorted((set(b.neighbors(u)) | set(b.neighbors(v))) - {u, v})
        named = {x: w() for x in after if rng.random() < 0.5}
        s = b.fuse(u, v, weights=named)
        assert s in (u, v)
        for x, wx in named.items():
            assert b.edge_weight(s, x) == wx
        assert_minimum(b)
    assert b.cycles() == [] and b.weight() == 0.0  # the running total is exact
    b.check()


@pytest.mark.parametrize("named", ["none", "raise", "lower", "mixed"])
def test_fusion_creating_many_parallel_pairs_at_once(named):
    """u and v share five neighbours (through branches and chords): the contraction
    leaves five parallel pairs, branch-chord and chord-chord."""
    b = CycleBasis()
    b.add_node("r")
    b.add_node("u", parent="r", weight=1.0)
    b.add_node("v", parent="r", weight=1.3)
    for i in range(5):
        b.add_node(("x", i), parent="u" if i % 2 else "v", weight=1.0 + 0.1 * i)
    for i in range(5):
        b.add_edge("v" if i % 2 else "u", ("x", i), 1.5 + 0.2 * i)
    for i in range(4):
        b.add_edge(("x", i), ("x", i + 1), 0.7 + 0.3 * i)
    assert_minimum(b)
    wts = {
        "none": {},
        "raise": {("x", i): 20.0 + i for i in range(5)},
        "lower": {("x", i): 0.01 * (i + 1) for i in range(5)} | {"r": 0.02},
        "mixed": {("x", 0): 50.0, ("x", 2): 0.05, ("x", 4): 3.0, "r": 9.0},
    }[named]
    m0 = b.graph().number_of_edges()
    s = b.fuse("u", "v", weights=wts)
    G = b.graph()
    assert G.number_of_edges() == m0 - 6  # u, v not adjacent; six shared neighbours (r, x0..x4)
    assert_minimum(b)
    for x, wx in wts.items():
        assert b.edge_weight(s, x) == wx


@pytest.mark.parametrize("seed", range(6))
def test_many_small_graphs_merge_in_priority_orders(seed):
    """Six small graphs with random priorities merged in a random order (sometimes
    with weights): the root kept is always the highest-priority one, and without
    weights the basis is the concatenation (total weight preserved)."""
    rng = random.Random(seed)
    b = CycleBasis()
    prios = rng.sample(range(-10, 10), 6)
    roots = []
    for g, pr in enumerate(prios):
        r = ("g", g, 0)
        roots.append(r)
        b.add_node(r, priority=pr)
        keys = [r] + [("g", g, i) for i in range(1, 5)]
        chain(b, keys, [rng.uniform(0.5, 2) for _ in range(4)], root=False)
        b.add_edge(keys[-1], r, rng.uniform(0.5, 2))
        b.add_edge(keys[1], keys[3], rng.uniform(0.5, 2))
    assert_minimum(b)
    best = {r: pr for r, pr in zip(roots, prios)}
    while len(b.graphs()) > 1:
        g1, g2 = rng.sample(b.graphs(), 2)
        u = rng.choice(sorted(b.members(g1)))
        v = rng.choice(sorted(b.members(g2)))
        expect_root = min((g1, g2), key=lambda r: best[r])
        total = b.weight()
        use_w = rng.random() < 0.5
        wts = None
        if use_w:
            nb = sorted(set(b.neighbors(u)) | set(b.neighbors(v)))
            wts = {x: rng.choice([0.01, 0.5, 5.0, 50.0]) for x in rng.sample(nb, min(2, len(nb)))}
        s = b.fuse(u, v, weights=wts)
        assert b.root(s) == expect_root
        assert s == (u if expect_root == g1 else v)
        if not use_w:
            assert b.weight() == pytest.approx(total, rel=1e-12)
        assert_minimum(b)
    assert b.graphs() == [min(roots, key=lambda r: best[r])]


@pytest.mark.parametrize("seed", range(10))
def test_generic_sequences_match_depina_cycle_sets(seed):
    """Continuous random weights (no ties): the basis is THE minimum cycle basis,
    the same cycle set as de Pina's from scratch, after every operation, including
    fusions whose named weights raise or lower edges and cross-graph fusions."""
    rng = random.Random(1000 + seed)
    b = CycleBasis()
    n = 0
    for _ in range(3):
        b.add_node(n, priority=rng.uniform(-1, 1))
        n += 1
    for step in range(70):
        nodes = b.nodes()
        op = rng.random()
        if op < 0.35 and len(nodes) < 22:
            b.add_node(n, parent=rng.choice(nodes), weight=rng.uniform(0.1, 5))
            n += 1
        elif op < 0.7:
            u = rng.choice(nodes)
            cands = [v for v in b.members(b.root(u)) if v != u and v not in b.neighbors(u)]
            if cands:
                b.add_edge(u, rng.choice(sorted(cands)), rng.uniform(0.1, 5))
        elif len(nodes) > 4:
            u, v = rng.sample(nodes, 2)
            after = sorted((set(b.neighbors(u)) | set(b.neighbors(v))) - {u, v})
            wts = {x: rng.uniform(0.05, 15) for x in after if rng.random() < 0.4}
            b.fuse(u, v, weights=wts)
        b.check()
        G = b.graph()
        assert {c.edge_set() for c in b.cycles()} == {c.edge_set() for c in depina(G)}, step
        if step % 7 == 0:
            assert_minimum(b)


@pytest.mark.parametrize("seed", range(3))
def test_dense_graph_with_many_cycles_and_weight_changes(seed):
    """35 nodes, ~100 edges (60+ cycles in one graph, beyond the 16 heaviest the
    CycleSet filter reads first), then fusions that raise and lower weights."""
    rng = random.Random(77 + seed)
    b = CycleBasis()
    b.add_node(0)
    for k in range(1, 35):
        b.add_node(k, parent=rng.randrange(max(0, k - 4), k), weight=rng.uniform(0.3, 3))
    while b.graph().number_of_edges() < 100:
        u, v = rng.sample(range(35), 2)
        if v not in b.neighbors(u):
            b.add_edge(u, v, rng.uniform(0.3, 6))
    assert len(b.cycles()) >= 60
    assert {c.edge_set() for c in b.cycles()} == {c.edge_set() for c in depina(b.graph())}
    for _ in range(12):
        u, v = rng.sample(b.nodes(), 2)
        after = sorted((set(b.neighbors(u)) | set(b.neighbors(v))) - {u, v})
        wts = {x: rng.choice([0.05, 0.2, 4.0, 12.0]) * rng.uniform(0.9, 1.1) for x in after if rng.random() < 0.5}
        b.fuse(u, v, weights=wts)
        b.check()
        assert {c.edge_set() for c in b.cycles()} == {c.edge_set() for c in depina(b.graph())}
    assert_minimum(b)


@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e3])
def test_scale_invariance_in_the_normal_range(scale):
    """Multiplying every weight by a constant multiplies the basis weight by it."""
    totals = []
    for s in (1.0, scale):
        rng = random.Random(5)
        b = CycleBasis()
        b.add_node(0)
        for k in range(1, 12):
            b.add_node(k, parent=rng.randrange(k), weight=s * rng.uniform(0.2, 3))
        for _ in range(14):
            u, v = rng.sample(range(12), 2)
            if v not in b.neighbors(u):
                b.add_edge(u, v, s * rng.uniform(0.2, 3))
        for u, v in [(1, 2), (3, 4), (5, 0)]:
            if u in b and v in b:
                nb = sorted((set(b.neighbors(u)) | set(b.neighbors(v))) - {u, v})
                b.fuse(u, v, weights={nb[0]: s * 7.0} if nb else None)
        assert_minimum(b)
        totals.append(b.weight() / s)
    assert totals[1] == pytest.approx(totals[0], rel=1e-9)


def test_fuse_the_two_roots_of_two_graphs_and_down_to_two_nodes():
    b = CycleBasis()
    chain(b, "abcd", [1.0, 2.0, 3.0])
    b.add_edge("d", "a", 1.5)
    b.add_edge("b", "d", 0.5)
    b.add_node("p", priority=-1)  # higher priority than a's graph
    chain(b, "pqr", [1.0, 1.0], root=False)
    b.add_edge("r", "p", 2.0)
    assert b.fuse("a", "p", weights={"q": 0.1, "b": 9.0}) == "p"
    assert b.graphs() == ["p"] and b.parent("p") is None
    assert_minimum(b)
    for u, v in [("p", "d"), ("q", "r"), ("c", "b")]:
        b.fuse(u, v)
        assert_minimum(b)
    assert len(b) == 3 - 0 or len(b) <= 3
    while len(b) > 2:
        u, v = b.nodes()[:2]
        b.fuse(u, v)
        assert_minimum(b)
    assert len(b) == 2 and b.cycles() == []


def test_copy_is_independent_both_ways_and_deep():
    b = CycleBasis()
    chain(b, range(10), [1.0 + 0.1 * i for i in range(9)])
    for u, v in [(9, 0), (2, 7), (4, 8)]:
        b.add_edge(u, v, 1.7)
    b.add_node("x", priority=-5)
    b.add_node("y", parent="x", weight=1.0)
    snap_b = snapshot(b)
    c = b.copy()
    c.fuse(2, 7, weights={3: 40.0})
    c.fuse("y", 4)
    c.add_edge(0, 5, 0.1)
    assert snapshot(b) == snap_b
    b.check()
    snap_c = snapshot(c)
    b.fuse(0, 9, weights={8: 0.01})
    b.add_node("z", parent="x", weight=2.0)
    b.fuse(3, 5)
    assert snapshot(c) == snap_c
    assert_minimum(b)
    assert_minimum(c)
    assert b.graphs() == ["x", 0] and c.graphs() == ["x"]


# ------------------------------------------------------------ regressions
# Minimal reproductions of defects this file found (fixed since): exact running
# total, relative tolerances, non-simple cycles split, NaN keys, bad numbers.


def test_regression_total_weight_drift_with_large_weights():
    b = CycleBasis()
    chain(b, [0, 1, 2, 3], [0.1, 0.2, 0.3])
    b.add_edge(3, 0, 0.3)                       # a 0.9 square
    b.add_node(10, parent=0, weight=3.3e16 + 4)
    b.add_node(11, parent=10, weight=1.1e16)
    b.add_edge(11, 0, 1.3e16)                   # a heavy triangle
    b.fuse(10, 11)                              # removes the heavy triangle
    assert b.weight() == pytest.approx(0.9)     # got 0.0
    b.check()                                   # AssertionError: total stale


def test_regression_total_weight_drift_empty_basis_not_zero():
    b = CycleBasis()
    chain(b, [0, 1, 2], [0.8, 0.1])
    b.fuse(0, 2)                 # III-A chord (1.0) -> cycle 1.9 -> contraction 0.9 -> pair removed
    assert b.cycles() == []
    assert b.weight() == 0.0     # got 1.1102230246251565e-16 (= 1.9 + (0.9 - 1.9) - 0.9)


@pytest.mark.parametrize("scale", [1e-10, 1e-12])
def test_regression_tiny_weights_basis_not_minimum(scale):
    # add_edge: the first odd cycle met is kept, not the lightest (20 vs 18 in units of scale)
    b = CycleBasis()
    chain(b, list(range(6)), [scale] * 5)
    b.add_node(6, parent=0, weight=10 * scale)
    b.add_edge(6, 5, scale)
    b.add_edge(3, 6, scale)
    assert b.weight() / scale == pytest.approx(nx_mcb_weight(b.graph()) / scale, rel=1e-9)


def test_regression_tiny_weights_theta_regression():
    s = 1e-12
    b = CycleBasis()
    chain(b, ["p", "x1", "x2", "q"], [0.3 * s, 0.4 * s, 0.3 * s])
    b.add_node("y", parent="p", weight=s)
    b.add_edge("y", "q", s)
    b.add_node("z", parent="p", weight=1.5 * s)
    b.add_edge("z", "q", 1.5 * s)
    b.fuse("x1", "x2", weights={"p": 5 * s, "q": 5 * s})
    assert b.weight() / s == pytest.approx(17.0)   # got 25


def test_regression_mixed_magnitudes_figure_eight_stays():
    b = CycleBasis()
    chain(b, list("abcdef"), [1e-6, 1e4, 1e4, 1e4, 1e-6])
    b.add_edge("f", "a", 1e-6)
    b.add_edge("b", "e", 1.0)   # basis: abef (1.000003) and the hexagon (30000.000003)
    b.check()
    b.fuse("b", "e")            # the hexagon becomes a-b-f + b-c-d-b through b twice
    assert all(len(set(c.nodes)) == len(c.nodes) for c in b.cycles())  # ('a','b','c','d','b')
    b.check()


@pytest.mark.parametrize("method", ["add_edge", "fuse"])
def test_regression_nan_key_self_loop_not_rejected(method):
    # a NaN node once passed the self-loop check (nan != nan); with a NaN node check()
    # also failed and fuse(b, nan) looped forever, so NaN keys are refused at add_node
    b = CycleBasis()
    n = float("nan")
    b.add_node("a")
    b.add_node("c", parent="a", weight=1.0)
    b.add_node("d", parent="c", weight=1.0)
    b.add_edge("a", "d", 1.0)
    before = snapshot(b)
    with pytest.raises(MrslamError, match="not equal to itself"):
        b.add_node(n, parent="a", weight=1.0)
    with pytest.raises(MrslamError):
        getattr(b, method)(n, n, *([1.0] if method == "add_edge" else []))
    assert snapshot(b) == before
    b.check()


@pytest.mark.parametrize("priority", ["high", 10**400], ids=["str", "huge-int"])
def test_regression_bad_priority_is_not_a_graph_error(priority):
    b = CycleBasis()
    b.add_node("a")
    before = snapshot(b)
    try:
        with pytest.raises(MrslamError):
            b.add_node("q", priority=priority)
    finally:
        assert snapshot(b) == before


@pytest.mark.parametrize("method", ["add_node", "add_edge", "fuse"])
def test_regression_huge_int_weight_raises_overflow_error(method):
    b = CycleBasis()
    chain(b, "abc", [1.0, 1.0])
    before = snapshot(b)
    call = {
        "add_node": lambda: b.add_node("q", parent="a", weight=10**400),
        "add_edge": lambda: b.add_edge("a", "c", 10**400),
        "fuse": lambda: b.fuse("a", "b", weights={"c": 10**400}),
    }[method]
    try:
        with pytest.raises(MrslamError):
            call()
    finally:
        assert snapshot(b) == before


@pytest.mark.parametrize("W", [1e6, 1e10])
def test_regression_weights_apart_by_more_than_the_tolerance_are_not_ties(W):
    # three A-B routes of W+2, W+1 and W (halves): the basis must keep the two lightest
    # cycles (2W+1, 2W+2), 4W+3 in all; with a relative tolerance of 1e-9 the update
    # took 1e-10-close weights for ties and kept 4W+4, depina the true 4W+3
    b = three_routes(W)
    b.check()
    assert b.weight() == 4 * W + 3 == sum(c.weight for c in depina(b.graph()))
    assert sorted(c.weight for c in b.cycles()) == [2 * W + 1, 2 * W + 2]


def test_regression_min_odd_cycle_returns_nothing_not_lighter_than_its_bound():
    # a 40,002-edge ring: the search's running sums (adding 1.1e-16 to 1.0 rounds it away)
    # put the ring below the bound, its exact (fsum) weight is the bound: it was returned
    from mrslam.mcb._search import min_odd_cycle

    n, tiny = 20000, 1.1e-16
    ring = ["s", "a"] + [("m", i) for i in range(2 * n - 1)] + ["b"]
    ws = [1.0] + [tiny] * (len(ring) - 2) + [1.0]
    ends, w, adj = {}, {}, {}
    for e in range(len(ring)):
        u, v = ring[e], ring[(e + 1) % len(ring)]
        ends[e], w[e] = (u, v), ws[e]
        adj.setdefault(u, {})[v] = e
        adj.setdefault(v, {})[u] = e
    bound = math.fsum(ws)
    assert min_odd_cycle(adj, w, ends, ["s"], {0}, bound) is None
    found = min_odd_cycle(adj, w, ends, ["s"], {0}, bound * (1 + 1e-9))
    assert found is not None and found[0] == bound and len(found[1]) == len(ring)
