"""Benchmark of the incremental minimum cycle basis (issue: mrslam.mcb).

For SLAM-like graphs of n nodes (N ~ n/5 loop closures; ``slam_graph``: a random
walk at constant place density, closures between places close in space), the
basis is built incrementally in time order. Then revisits at random places of
the graph (two non-adjacent maps less than 3 m apart) are applied, each to a
fresh copy of that n-node basis, alternately as ``add_edge`` (a loop closure)
and as ``fuse`` (the two maps are the same place). Each timed update is
followed by a read of ``weight()``; ``stats`` gives the local work.
Baselines, measured in the same run on the same final graph: our batch
``depina`` and networkx's ``minimum_cycle_basis`` (at the ``--networkx`` sizes,
by default 100 and 300, where it takes under a minute). Prints a table and
writes JSON (after every size, with the arguments and the machine).

Columns: n nodes; N basis cycles; add_edge and fuse: median milliseconds per
update; depina: milliseconds of one batch run (median of 5 up to n = 1,000);
networkx: seconds of one run; nx/upd and dp/upd: those baselines over the median
update (the mean of the add_edge and fuse medians); settled: nodes settled by
an add_edge's Dijkstras (median); reexam: witnesses it re-examined (median).

usage: python scripts/bench_mcb.py [--sizes 100 300 1000 3000 10000] [--updates 40] [--json bench_mcb.json]
"""

from __future__ import annotations

import math
import random
import statistics
import time

import networkx as nx

from mrslam.argtypes import check_output, int_at_least, machine, run_script, script_parser, write_json
from mrslam.mcb import depina
from mrslam.mcb.random_graphs import build_incrementally, corridor_graph, slam_graph


def revisit_pairs(G: nx.Graph, rng: random.Random, count: int) -> list[tuple[int, int, float]]:
    """Pairs of places close in space (< 3 m) but not adjacent: candidate revisits."""
    pos = nx.get_node_attributes(G, "pos")
    cell: dict[tuple[int, int], list[int]] = {}
    for i, (x, y) in pos.items():
        cell.setdefault((int(x // 3), int(y // 3)), []).append(i)
    out = []
    for i, (x, y) in pos.items():
        cx, cy = int(x // 3), int(y // 3)
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for j in cell.get((cx + dx, cy + dy), ()):
                    if j < i and not G.has_edge(i, j):
                        d = math.hypot(x - pos[j][0], y - pos[j][1])
                        if d < 3.0:
                            out.append((i, j, max(d, 0.05)))
    rng.shuffle(out)
    return out[:count]


def measure(n: int, updates: int, seed: int, nx_sizes: set[int], family: str = "slam") -> dict:
    G = (slam_graph if family == "slam" else corridor_graph)(n, seed=seed)
    t0 = time.perf_counter()
    base = build_incrementally(G)
    build_s = time.perf_counter() - t0
    rng = random.Random(seed)
    pairs = revisit_pairs(G, rng, 2 * updates)
    times = {"add_edge": [], "fuse": []}
    stats = {"add_edge": [], "fuse": []}
    for t, (i, j, d) in enumerate(pairs):
        kind = "add_edge" if t % 2 == 0 else "fuse"
        b = base.copy()  # every update starts from the same n-node basis
        t1 = time.perf_counter()
        if kind == "add_edge":
            b.add_edge(i, j, d)
        else:
            b.fuse(i, j)
        b.weight()
        times[kind].append(time.perf_counter() - t1)
        stats[kind].append(dict(b.stats))
    last = b
    H = base.graph()
    reps = 5 if n <= 1000 else 1  # about 10 ms at 300: one run is at the mercy of the machine
    dp = []
    for _ in range(reps):
        t = time.perf_counter()
        ref = depina(H)
        dp.append(time.perf_counter() - t)
    assert abs(sum(c.weight for c in ref) - base.weight()) < 1e-6 * max(1.0, base.weight()), "basis is not minimum"
    ref_last = depina(last.graph())
    assert abs(sum(c.weight for c in ref_last) - last.weight()) < 1e-6 * max(1.0, last.weight()), "update not minimum"
    nx_s = None
    if n in nx_sizes:
        t = time.perf_counter()
        nx.minimum_cycle_basis(H, weight="weight")
        nx_s = time.perf_counter() - t
    row = {
        "n": H.number_of_nodes(),
        "n_target": n,
        "family": family,
        "cycles": len(base.cycles()),
        "max_cycle_weight": max(c.weight for c in base.cycles()),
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
    ap = script_parser(__doc__)
    ap.add_argument("--sizes", type=int_at_least(50), nargs="+", default=[100, 300, 1000, 3000, 10000],
                    help="graph sizes n (maps), at least 50 (default: %(default)s)")
    ap.add_argument("--updates", type=int_at_least(1), default=40,
                    help="timed add_edge and as many fuse updates per size (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the graphs and revisits (default: %(default)s)")
    ap.add_argument("--networkx", type=int_at_least(50), nargs="*", default=[100, 300],
                    help="sizes at which to time networkx (about 6.6 s at 300, 250 s at 1,000 here; "
                         "default: %(default)s)")
    ap.add_argument("--family", choices=["slam", "corridor"], default="slam",
                    help="slam: random walk at constant density (largest cycles grow with n); "
                         "corridor: out and back along a corridor (all cycles short)")
    ap.add_argument("--json", default="bench_mcb.json", help="where to write the JSON (default: %(default)s, replaced)")
    args = ap.parse_args()
    check_output(ap, args.json)
    rows: list[dict] = []
    report = {
        "arguments": {k: v for k, v in vars(args).items() if k != "json"},
        "machine": machine(),
        "rows": rows,
    }
    # medians of the timed updates; N = basis cycles; settled = nodes the update's Dijkstras
    # settled (median); reexam = witnesses re-examined (median)
    hdr = (f"{'n':>6} {'N':>5} {'add_edge ms':>11} {'fuse ms':>9} {'depina ms':>10} {'networkx s':>10} "
           f"{'nx/upd':>8} {'dp/upd':>7} {'settled':>8} {'reexam':>6}")
    print(hdr)
    for n in args.sizes:
        r = measure(n, args.updates, args.seed, set(args.networkx), args.family)
        rows.append(r)
        upd = statistics.median([r["add_edge_median_s"], r["fuse_median_s"]])
        r["update_median_s"] = upd
        nxs = r["networkx_s"]
        print(
            f"{r['n']:>6} {r['cycles']:>5} {r['add_edge_median_s']*1e3:>11.2f} {r['fuse_median_s']*1e3:>9.2f} "
            f"{r['depina_s'] * 1e3:>10.1f} {('%10.2f' % nxs) if nxs else '        --':>10} "
            f"{('%8.0f' % (nxs / upd)) if nxs else '      --':>8} {r['depina_s'] / upd:>7.0f} "
            f"{r['add_edge_settled_median'] + r['add_edge_filter_settled_median']:>8.0f} "
            f"{r['add_edge_reexamined_median']:>6.0f}",
            flush=True,
        )
        if r["add_edge_count"] < args.updates or r["fuse_count"] < args.updates:
            print(f"       (n={r['n']}: only {r['add_edge_count']} add_edge and {r['fuse_count']} fuse revisits "
                  f"in this graph, not {args.updates})", flush=True)
        write_json(args.json, report)  # after every size: an interrupted run keeps the rows it measured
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
    print("max basis cycle weight by n: " + ", ".join(f"{r['n']}: {r['max_cycle_weight']:.0f} m" for r in rows))
    write_json(args.json, report)
    print(f"wrote {args.json}")


if __name__ == "__main__":
    run_script(main)
