"""Oracles and builders shared by the cycle-basis tests (test_mcb, test_mcb_adversarial)."""

from __future__ import annotations

import math

import networkx as nx

from mrslam.mcb import CycleBasis


def nx_mcb_weight(G: nx.Graph) -> float:
    """Total weight of networkx's minimum cycle basis, summed over the components."""
    parts = []
    for comp in nx.connected_components(G):
        H = G.subgraph(comp)
        if H.number_of_edges() < H.number_of_nodes():
            continue
        for c in nx.minimum_cycle_basis(H, weight="weight"):
            parts.extend(H[c[i]][c[(i + 1) % len(c)]]["weight"] for i in range(len(c)))
    return math.fsum(parts)


def gf2_rank(vectors: list[int]) -> int:
    """Rank over GF(2) of vectors given as Python ints."""
    basis: list[int] = []
    for v in vectors:
        for b in basis:
            v = min(v, v ^ b)
        if v:
            basis.append(v)
    return len(basis)


def chain(b: CycleBasis, keys, weights, root=True) -> None:
    """Add ``keys`` as a path of branches of the given weights (the first as a new root)."""
    if root:
        b.add_node(keys[0])
    for p, k, w in zip(keys, keys[1:], weights):
        b.add_node(k, parent=p, weight=w)


def three_routes(W: float) -> CycleBasis:
    """Three A–B routes of W + 2, W + 1 and W (two branches each half): a minimum basis
    keeps the two lightest cycles, 2W + 1 and 2W + 2 (4W + 3 in all), however large W is."""
    b = CycleBasis()
    b.add_node("A")
    b.add_node("x3", parent="A", weight=(W + 2) / 2)
    b.add_node("B", parent="x3", weight=(W + 2) / 2)
    b.add_node("x2", parent="A", weight=(W + 1) / 2)
    b.add_edge("x2", "B", (W + 1) / 2)
    b.add_node("x1", parent="A", weight=W / 2)
    b.add_edge("x1", "B", W / 2)
    return b
