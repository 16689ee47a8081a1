"""Regional maps vs the full solve on a synthetic park with ground truth.

Replays a synthetic multi-robot park through the manager, then for a set of
centres solves 2-hop regional maps from the minimum cycle basis and from the
fundamental cycle basis of the same graph, and compares

- pose errors against ground truth, relative to the region's centre, with the
  full (global iSAM2) solve on the same poses;
- the time of a regional solve (from scratch), and of the whole ``regional_map``
  call (region selection, solve, landmarks), medians over the centres, with a full batch
  Levenberg–Marquardt solve of the whole graph (same initial values: the
  converged global estimate, which the regional solve starts from too).

A third row per park, ``all``, solves the hop region from every basis edge
among its nodes, whatever the cycles: the most a region of those nodes can
know, for reference. Its regions can hold a few more poses than the cycle rows'
(every node with an edge in the region is solved), and more constraints inside a
region are not always a smaller error relative to its centre (README's table has
``minimum`` a little better at 8, 12 and 14 m).

One park per ``--sensor-range`` (the sensor range sets how much maps overlap,
hence how many loop closures and cycles a region holds).

Usage: python scripts/bench_regional.py [--robots 8] [--distance 2600] [--size 700]
       [--trees 10000] [--sensor-range 8 10 12 14] [--centres 20] [--hops 2] [--seed 0]
       [--json bench_regional.json]
"""

from __future__ import annotations


import numpy as np

import mrslam
from mrslam.argtypes import check_output, int_at_least, machine, positive_float, run_script, script_parser, write_json
from mrslam.backend.se2 import compose, inverse
from mrslam.backend.solver import as_xyt, batch_solve
from mrslam.config import default_config
from mrslam.protocol import load_stream

#: Regional maps compared: from the MCB, from the fundamental basis of the same spanning
#: tree, and from every basis edge among the region's nodes (the most those nodes can know).
BASES = ("minimum", "fundamental", "all")

__all__ = ["park_config", "relative_errors", "evaluate", "run_world", "main"]


def park_config(robots=4, distance=5200.0, size=500.0, trees=5000, sensor_range=8.0, seed=0):
    """The synthetic config with a park of the given size (every map each run gives).

    Built through the config's own checks: a park it refuses (``robots=2000``) is a
    ``ConfigError`` naming the setting, one line from the command line.
    """
    park = {"robots": robots, "distance": float(distance), "size": [float(size), float(size)],
            "trees": trees, "sensor_range": float(sensor_range), "seed": seed}
    overrides = {f"data.synthetic.{k}": v for k, v in park.items()}
    return default_config("synthetic", overrides={**overrides, "protocol.maps_per_robot": []})


def relative_errors(poses, truth, center):
    """Translation error (m) of each pose relative to ``center``, against ground truth."""
    c = as_xyt(poses[center])
    tc = truth[center]
    out = {}
    for k, p in poses.items():
        if k == center:
            continue
        est = compose(inverse(c), as_xyt(p))
        true = compose(inverse(tc), truth[k])
        out[k] = float(np.hypot(*(est[:2] - true[:2])))
    return out


def evaluate(manager, truth, centres, hops=2):
    """Rows of regional-vs-global measurements for each centre."""
    gm = manager.global_map()
    rows = []
    for c in centres:
        row = {"center": str(c)}
        for basis in BASES:
            # a solve from scratch (cache=False), timed alone and as the whole call
            reg = manager.regional_map(c, hops=hops, covariances=False, cycle_basis=basis, cache=False)
            err = relative_errors(reg.poses, truth, reg.center)
            glob = relative_errors({k: gm.poses[k] for k in reg.poses}, truth, reg.center)
            row[basis] = {
                "poses": len(reg.poses), "cycles": len(reg.cycles), "seconds": reg.seconds,
                "total_seconds": reg.total_seconds,
                "error": float(np.mean(list(err.values()))) if err else 0.0,
                "global_error": float(np.mean(list(glob.values()))) if glob else 0.0,
            }
        rows.append(row)
    return rows


def run_world(a, sensor_range):
    """Replay one park and measure it: (summary line, table rows, batch seconds, summary)."""
    cfg = park_config(a.robots, a.distance, a.size, a.trees, sensor_range, a.seed)
    stream = load_stream(cfg)
    res = mrslam.replay(cfg, stream=stream)
    mgr = res.manager
    s = res.summary
    root = mgr.graphs()[0]
    nodes = sorted((n for n in mgr.basis.graph() if mgr.root_of(n) == root), key=str)
    rng = np.random.default_rng(a.seed)
    centres = [nodes[i] for i in sorted(rng.choice(len(nodes), min(a.centres, len(nodes)), replace=False))]
    # the first regional_map after the replay is a cold call (several times a later one's
    # time, only part of it the manager's tree table): timed apart, so that it does not
    # land on whichever row happens to come first
    first = mgr.regional_map(centres[0], hops=a.hops, covariances=False, cache=False).total_seconds
    rows = evaluate(mgr, stream.truth, centres, a.hops)
    keys = [k for k in mgr.global_map().poses if mgr.root_of(k) == root]
    factors = [f for f in mgr.factors.values() if mgr.root_of(f.a) == root]
    initial = {k: mgr.estimate(k) for k in keys}
    batch = min(batch_solve(factors, initial)[1] for _ in range(3))
    line = (
        f"sensor range {sensor_range:g} m: maps {s['maps']}, basis nodes {s['nodes']}, cycles {s['cycles']}, "
        f"graphs {s['graphs']}; {s['fusions_accepted']} fusions, {s['loop_closures']} loop closures "
        f"({s['chords']} chords), {s['fusions_rejected']} rejected; submit {s['seconds_submit']:.1f} s; "
        f"full batch solve ({len(keys)} poses, {len(factors)} factors) {batch * 1e3:.1f} ms; "
        f"first regional_map after the replay {first * 1e3:.1f} ms (cold; timed apart)"
    )
    s = {**s, "first_regional_map_seconds": first}
    return line, rows, batch, s


def main(argv=None):
    ap = script_parser(__doc__)
    ap.add_argument("--robots", type=int_at_least(1), default=8, help="robots in the park (default: %(default)s)")
    ap.add_argument("--distance", type=positive_float, default=2600.0,
                    help="metres each robot drives (default: %(default)s)")
    ap.add_argument("--size", type=positive_float, default=700.0,
                    help="side of the square park in metres (default: %(default)s)")
    ap.add_argument("--trees", type=int_at_least(1), default=10000, help="trees in the park (default: %(default)s)")
    ap.add_argument("--sensor-range", type=positive_float, nargs="+", default=[8.0, 10.0, 12.0, 14.0],
                    help="one park per sensor range, metres (default: %(default)s)")
    ap.add_argument("--centres", type=int_at_least(1), default=20,
                    help="random region centres per park (default: %(default)s)")
    ap.add_argument("--hops", type=int_at_least(1), default=2, help="region size in cycle-graph hops (default: %(default)s)")
    ap.add_argument("--seed", type=int_at_least(0), default=0, help="seed of the park and the centres (default: %(default)s)")
    ap.add_argument("--json", default=None,
                    help="also write every park's summary and per-centre rows there as JSON "
                         "(replaced after every park; default: no file)")
    a = ap.parse_args(argv)
    if a.json is not None:
        check_output(ap, a.json)
    results = []
    report: dict = {"arguments": {k: v for k, v in vars(a).items() if k != "json"}, "machine": machine(), "parks": []}
    for sr in a.sensor_range:
        line, rows, batch, summary = run_world(a, sr)
        print(line, flush=True)
        results.append((sr, rows, batch))
        report["parks"].append({"sensor_range": sr, "summary": summary, "batch_seconds": batch, "rows": rows})
        if a.json is not None:  # after every park: an interrupted run keeps the parks it measured
            write_json(a.json, report)

    def mean(rows, basis, field):
        return float(np.mean([r[basis][field] for r in rows]))

    def median(rows, basis, field):  # times: one call slowed by the machine does not move it
        return float(np.median([r[basis][field] for r in rows]))

    centres = sorted({len(rows) for _, rows, _ in results})
    print(f"\n{a.robots} robots x {a.distance:g} m in a {a.size:g} m park with {a.trees} trees; "
          f"{a.hops}-hop regions around {'/'.join(map(str, centres))} random centres; "
          "solve = the region's fresh iSAM2, call = all of regional_map (selection, solve, landmarks); "
          "sizes and errors are means over the centres, times medians\n")
    print("| sensor range (m) | cycle basis | poses per region | cycles per region | regional error (m) | "
          "global error, same poses (m) | ratio | regional solve (ms) | whole call (ms) | "
          "speed-up vs batch (solve / call) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for sr, rows, batch in results:
        for basis in BASES:
            err, gerr = mean(rows, basis, "error"), mean(rows, basis, "global_error")
            sec, call = median(rows, basis, "seconds"), median(rows, basis, "total_seconds")
            print(f"| {sr:g} | {basis} | {mean(rows, basis, 'poses'):.1f} | {mean(rows, basis, 'cycles'):.1f} | "
                  f"{err:.3f} | {gerr:.3f} | {err / gerr if gerr else float('nan'):.2f} | {sec * 1e3:.1f} | "
                  f"{call * 1e3:.1f} | {_times(batch / sec)} / {_times(batch / call)} |")
    if a.json is not None:
        print(f"\nwrote {a.json}")
    return results


def _times(ratio):
    """A speed-up as text: 24x, 3.1x, 0.40x (never a bare 0x)."""
    return f"{ratio:.0f}x" if ratio >= 10 else f"{ratio:.1f}x" if ratio >= 1 else f"{ratio:.2f}x"


if __name__ == "__main__":
    run_script(main)
