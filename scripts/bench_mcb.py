"""Benchmark of the incremental minimum cycle basis (issue: mrslam.mcb).

For SLAM-like graphs of n nodes (N ~ n/5 loop closures; ``slam_graph``: a random
walk at constant place density, closures between places close in space), the
basis is built incrementally in time order, then the walk goes on and each new
loop closure is applied either as ``add_edge`` or as ``fuse`` (the two maps are
the same place). Each timed update is followed by a read of ``weight()``.
Baselines, measured in the same run on the same final graph: our batch
``depina`` and networkx's ``minimum_cycle_basis`` (only where it takes under
a minute). Prints a table and writes JSON.

usage: python scripts/bench_mcb.py [--sizes 100 300 1000 3000 10000] [--updates 40] [--json bench_mcb.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import networkx as nx

from mrslam.mcb import depina
from mrslam.mcb.random_graphs import build_incrementally, slam_graph

NX_LIMIT_S = 60.0


def measure(n: int, updates: int, seed: int, nx_sizes: set[int]) -> dict:
    extra = 60 * updates // 10 + 200
    G = slam_graph(n + extra, cycles=(n + extra) // 5, seed=seed)
    t0 = time.perf_counter()
    b = build_incrementally(G, upto=n)
    build_s = time.perf_counter() - t0
    alias: dict = {}

    def find(x):
        while x in alias:
            x = alias[x]
        return x

    times = {"add_edge": [], "fuse": []}
    stats = {"add_edge": [], "fuse": []}
    i = n
    while (len(times["add_edge"]) < updates or len(times["fuse"]) < updates) and i < n + extra:
        b.add_node(i, parent=find(i - 1), weight=G[i - 1][i]["weight"])
        for j in sorted(G[i]):
            u, v = find(i), find(j)
            if j >= i - 1 or u == v or v in b.neighbors(u):
                continue
            kind = "fuse" if len(times["fuse"]) < len(times["add_edge"]) else "add_edge"
            if len(times[kind]) >= updates:
                kind = "add_edge" if kind == "fuse" else "fuse"
            t = time.perf_counter()
            if kind == "add_edge":
                b.add_edge(u, v, G[i][j]["weight"])
            else:
                s = b.fuse(u, v)
                alias[v if s == u else u] = s
            b.weight()
            times[kind].append(time.perf_counter() - t)
            stats[kind].append(dict(b.stats))
        i += 1
    H = b.graph()
    reps = 3 if n <= 1000 else 1
    dp = []
    for _ in range(reps):
        t = time.perf_counter()
        ref = depina(H)
        dp.append(time.perf_counter() - t)
    assert abs(sum(c.weight for c in ref) - b.weight()) < 1e-6 * max(1.0, b.weight()), "basis is not minimum"
    nx_s = None
    if n in nx_sizes:
        t = time.perf_counter()
        nx.minimum_cycle_basis(H, weight="weight")
        nx_s = time.perf_counter() - t
    row = {
        "n": H.number_of_nodes(),
        "n_target": n,
        "cycles": len(b.cycles()),
        "build_s": build_s,
        "depina_s": statistics.median(dp),
        "networkx_s": nx_s,
    }
    for kind in ("add_edge", "fuse"):
        row[f"{kind}_median_s"] = statistics.median(times[kind])
        row[f"{kind}_p90_s"] = sorted(times[kind])[int(0.9 * (len(times[kind]) - 1))]
        row[f"{kind}_count"] = len(times[kind])
        for key in ("settled", "filter_settled", "reexamined", "witnesses_updated"):
            row[f"{kind}_{key}_median"] = statistics.median(s[key] for s in stats[kind])
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 300, 1000, 3000, 10000])
    ap.add_argument("--updates", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--networkx", type=int, nargs="*", default=[100, 300],
                    help="sizes at which to time networkx (about 6.6 s at 300, 250 s at 1,000 here)")
    ap.add_argument("--json", default="bench_mcb.json")
    args = ap.parse_args()
    rows = []
    hdr = (f"{'n':>6} {'N':>5} {'add_edge':>9} {'fuse':>9} {'depina':>8} {'networkx':>9} "
           f"{'nx/upd':>8} {'dp/upd':>7} {'settled':>8} {'reexam':>6}")
    print(hdr)
    for n in args.sizes:
        r = measure(n, args.updates, args.seed, set(args.networkx))
        rows.append(r)
        upd = statistics.median([r["add_edge_median_s"], r["fuse_median_s"]])
        r["update_median_s"] = upd
        nxs = r["networkx_s"]
        print(
            f"{r['n']:>6} {r['cycles']:>5} {r['add_edge_median_s']*1e3:>7.2f}ms {r['fuse_median_s']*1e3:>7.2f}ms "
            f"{r['depina_s']:>7.3f}s {('%8.2fs' % nxs) if nxs else '       --':>9} "
            f"{('%8.0f' % (nxs / upd)) if nxs else '      --':>8} {r['depina_s'] / upd:>7.0f} "
            f"{r['add_edge_settled_median'] + r['add_edge_filter_settled_median']:>8.0f} "
            f"{r['add_edge_reexamined_median']:>6.0f}",
            flush=True,
        )
    by_n = {r["n_target"]: r for r in rows}
    if 300 in by_n and 3000 in by_n:
        for kind in ("add_edge", "fuse"):
            g = by_n[3000][f"{kind}_median_s"] / by_n[300][f"{kind}_median_s"]
            print(f"growth of the median {kind} from n=300 to n=3000: {g:.2f}x (target <= 3x)")
    if 300 in by_n and by_n[300]["networkx_s"]:
        r = by_n[300]
        print(f"n=300: networkx / median update = {r['networkx_s'] / r['update_median_s']:.0f}x (target >= 1000x); "
              f"depina / median update = {r['depina_s'] / r['update_median_s']:.0f}x (target >= 50x); "
              f"networkx / depina = {r['networkx_s'] / r['depina_s']:.0f}x (target >= 10x)")
    with open(args.json, "w") as f:
        json.dump({"rows": rows}, f, indent=2)
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
