"""How far could a better certificate shrink the CycleSet ball? (a study, not a target)

The median update of ``CycleBasis`` on random-walk graphs is dominated by the
CycleSet Dijkstra, whose radius is half the heaviest basis cycle that could still
change (README, "Against the issue's targets"). This script measures, on the
revisits of ``scripts/bench_mcb.py``, that radius and what it would be with the
lambda certificate below, computed exactly here by brute force (so it is an upper
bound on what a maintained version of it could gain; maintaining it is not free).

lambda_k(x) is the weight of the lightest closed walk through node x that is odd
for witness S_k. For ``add_edge(u, v, w)`` (or a fusion of u and v: w = 0), let
P be a shortest u-v path, delta = w(P), eps = delta - w. The new chord e enters
the witnesses with S_k' = S_k + <S_k, P>{e} (the engine does exactly that), so a
cycle e + P' through e is odd for S_k' iff P + P' is odd for S_k: a closed walk
of G through u and v of weight w(P') + delta. So C_k can only be replaced if
lambda_k(u) < length(C_k) + eps and lambda_k(v) < length(C_k) + eps; every other
witness is certified without a search. (Also, adding e lowers any lambda_k(x)
by at most 2 eps, and not at all where max(lambda_k(u), lambda_k(v)) - 2 eps
stays above it: the basis of a maintained version.)

The test holds for any functional sigma that is odd on C_k and even on every
other basis cycle at most as heavy (the proof only needs sigma to vanish on the
span of the lighter cycles), not just for S_k. In particular for sigma = {f}, f an
edge of C_k on no other basis cycle as light ("semi-private"), where lambda has a
closed form from two Dijkstras: w(f) + d(x, f_a) + d(x, f_b) in G - f.

Columns: eps (median, m); the filter's radius today (since 2026-12-15 with the
private-edge certificate of ``CycleBasis._cycleset``, README item 4, which the
other columns do not use) and the share of the graph's maps inside it (medians);
the radius if every witness the lambda test clears were
skipped ("lambda, all"), if only single-edge witnesses could carry it ("lambda,
1-edge"), and with the semi-private edge's closed form ("semi-private"); "wrong"
counts add_edge revisits where that last test cleared a cycle the exact update then
replaced (it must be 0).

usage: python scripts/study_cycleset_radius.py [--family slam] [--sizes 300 3000] [--updates 40]
"""

from __future__ import annotations

import heapq
import math
import os
import random
import statistics
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from bench_mcb import revisit_pairs  # noqa: E402

from mrslam.argtypes import int_at_least, run_script, script_parser  # noqa: E402
from mrslam.mcb.random_graphs import build_incrementally, corridor_graph, slam_graph  # noqa: E402


def distances(b, source) -> dict:
    """Shortest-path distances from ``source`` in the basis's graph."""
    adj, w = b._adj, b._w
    dist = {source: 0.0}
    heap = [(0.0, 0, source)]
    seq, done = 1, {}
    while heap:
        d, _, x = heapq.heappop(heap)
        if x in done:
            continue
        done[x] = d
        for y, e in adj[x].items():
            nd = d + w[e]
            if nd < dist.get(y, math.inf):
                dist[y] = nd
                heapq.heappush(heap, (nd, seq, y))
                seq += 1
    return done


def odd_walk(b, k, x, bound: float) -> float:
    """lambda_k(x) if below ``bound``, else ``bound``: a Dijkstra in the two-layer cover."""
    S, adj, w = b._S[k], b._adj, b._w
    dist = {(x, 0): 0.0}
    heap = [(0.0, 0, x, 0)]
    seq, done = 1, set()
    while heap:
        d, _, y, layer = heapq.heappop(heap)
        if (y, layer) in done:
            continue
        if d >= bound:
            return bound
        if y == x and layer == 1:
            return d
        done.add((y, layer))
        for z, e in adj[y].items():
            nl = layer ^ (e in S)
            nd = d + w[e]
            if nd < dist.get((z, nl), math.inf):
                dist[(z, nl)] = nd
                heapq.heappush(heap, (nd, seq, z, nl))
                seq += 1
    return bound


def semi_private_edge(b, k):
    """An edge of C_k on no other basis cycle as light as C_k (or None), the lightest such."""
    L = b._cw[k]
    best = None
    for f in b._edges_of(k):
        if all(j == k or b._cw[j] > L * (1 + 1e-9) for j in b._edge_cycles[f]):
            if best is None or b._w[f] < b._w[best]:
                best = f
    return best


def edge_walk(b, f, x, bound: float) -> float:
    """Lightest closed walk through x that uses edge f an odd number of times:
    w(f) + d(x, f_a) + d(x, f_b) in G - f (capped at ``bound``)."""
    adj, w = b._adj, b._w
    fa, fb = b._ends[f]
    total = w[f]
    for end in (fa, fb):
        dist = {x: 0.0}
        heap = [(0.0, 0, x)]
        seq, done, found = 1, set(), None
        while heap:
            d, _, y = heapq.heappop(heap)
            if y in done:
                continue
            if total + d >= bound:
                return bound
            if y == end:
                found = d
                break
            done.add(y)
            for z, e in adj[y].items():
                if e == f:
                    continue
                nd = d + w[e]
                if nd < dist.get(z, math.inf):
                    dist[z] = nd
                    heapq.heappush(heap, (nd, seq, z))
                    seq += 1
        if found is None:
            return bound
        total += found
    return min(total, bound)


def study(n: int, family: str, updates: int, seed: int) -> dict:
    G = (slam_graph if family == "slam" else corridor_graph)(n, seed=seed)
    base = build_incrementally(G)
    order = sorted(base._cw, key=base._cw.get, reverse=True)
    rows = {"eps": [], "now": [], "now_share": [], "all": [], "all_share": [], "one": [], "one_share": [],
            "semi": [], "semi_share": []}
    semi = {k: semi_private_edge(base, k) for k in order}
    wrong = 0
    for t, (u, v, d) in enumerate(revisit_pairs(G, random.Random(seed), 2 * updates)):
        w = d if t % 2 == 0 else 0.0
        b = base.copy()
        if t % 2 == 0:
            b.add_edge(u, v, d)
        else:
            b.fuse(u, v)
        du = distances(base, u)
        delta = du[v]
        eps = delta - w
        new_cycle = delta + w
        radius_all = radius_one = radius_semi = 0.0
        one_open = semi_open = all_open = True
        for k in order:
            L = base._cw[k]
            if L <= new_cycle:  # not heavier than the new cycle: nothing lighter can replace it
                break
            f = semi[k]
            by_edge = f is not None and (edge_walk(base, f, u, L + eps) >= L + eps or edge_walk(base, f, v, L + eps) >= L + eps)
            if by_edge and t % 2 == 0 and b._C.get(k) != base._C[k]:
                wrong += 1  # the certificate said C_k stays, and the exact update replaced it
            if semi_open and not by_edge:
                radius_semi, semi_open = L / 2, False
            if all_open or one_open:
                cleared = odd_walk(base, k, u, L + eps) >= L + eps or odd_walk(base, k, v, L + eps) >= L + eps
                if one_open and not (cleared and len(base._S[k]) == 1):
                    radius_one, one_open = L / 2, False
                if all_open and not cleared:
                    radius_all, all_open = L / 2, False
            if not (semi_open or one_open or all_open):
                break
        now = b._ball["radius"] if b._ball is not None else 0.0
        total = len(du)
        for key, r in (("now", now), ("all", radius_all), ("one", radius_one), ("semi", radius_semi)):
            rows[key].append(r)
            rows[f"{key}_share"].append(sum(1 for x in du.values() if x <= r) / total)
        rows["eps"].append(eps)
    return {"n": G.number_of_nodes(), "N": len(base._cw), "wrong": wrong,
            **{k: statistics.median(v) for k, v in rows.items()}}


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--sizes", type=int_at_least(50), nargs="+", default=[300, 3000],
                    help="graph sizes n (maps), at least 50 (default: %(default)s)")
    ap.add_argument("--updates", type=int_at_least(1), default=40,
                    help="add_edge and as many fuse revisits per size (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the graphs and revisits (default: %(default)s)")
    ap.add_argument("--family", choices=["slam", "corridor"], default="slam",
                    help="slam: random walk at constant density; corridor: out and back (default: %(default)s)")
    args = ap.parse_args()
    print(f"{'n':>6} {'N':>5} {'eps':>6} | {'radius now':>10} {'share':>6} | {'lambda, all':>11} {'share':>6} | "
          f"{'lambda, 1-edge':>14} {'share':>6} | {'semi-private':>12} {'share':>6} {'wrong':>5}")
    for n in args.sizes:
        r = study(n, args.family, args.updates, args.seed)
        print(f"{r['n']:>6} {r['N']:>5} {_m(r['eps'], 6)} | {_m(r['now'], 10)} {r['now_share']:>6.0%} | "
              f"{_m(r['all'], 11)} {r['all_share']:>6.0%} | {_m(r['one'], 14)} {r['one_share']:>6.0%} | "
              f"{_m(r['semi'], 12)} {r['semi_share']:>6.0%} {r['wrong']:>5}", flush=True)


def _m(metres: float, width: int) -> str:
    """A radius in metres, right-aligned; ``inf`` (no unit) when the ball is the whole component."""
    return f"{metres:.1f}m".rjust(width) if math.isfinite(metres) else "inf".rjust(width)


if __name__ == "__main__":
    run_script(main)
