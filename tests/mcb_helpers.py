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
