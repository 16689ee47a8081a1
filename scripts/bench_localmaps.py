#!/usr/bin/env python3
"""Benchmark: how long building local maps takes (Victoria Park and the synthetic parks).

Each case builds its maps as ``mrslam replay`` does with that built-in config (its
segment length, ``keep_remainder`` and ``odometry_sigma_scale``; for Victoria Park also
the protocol's limit when the config drops the maps no robot is dealt; a synthetic
park's every map, which is what the shipped configs deal: their ``maps_per_robot`` is
empty). Prints a table
and writes the numbers as JSON (with the arguments and the runs each case got). Not a
timed test: run it by hand,

    python scripts/bench_localmaps.py                 # Victoria Park + default synthetic park
    python scripts/bench_localmaps.py --large         # also the 520-map synthetic_large config
    python scripts/bench_localmaps.py --json out.json --repeat 5
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

from mrslam.argtypes import check_output, int_at_least, machine, run_script, script_parser, write_json
from mrslam.config import default_config
from mrslam.datasets import synthetic_park, victoria_park
from mrslam.localmap import build_local_maps


def _timed(fn, repeat: int):
    times, result = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return result, times


def _short(maps, segment_length: float) -> tuple[int, float]:
    """How many maps are full-length, and the metres of the shorter (remainder) ones."""
    full = [m for m in maps if m.distance >= segment_length]
    return len(full), round(sum(m.distance for m in maps if m.distance < segment_length), 2)


def bench_victoria_park(repeat: int) -> dict:
    cfg = default_config("victoria_park")
    lm, counts = cfg.local_maps, tuple(cfg.protocol.maps_per_robot)
    limit = sum(counts) if counts and cfg.protocol.remainder == "drop" else None  # as protocol.load_stream
    data, load_times = _timed(victoria_park, repeat)
    maps, build_times = _timed(
        lambda: build_local_maps(data, lm.segment_length, keep_remainder=lm.keep_remainder,
                                 odometry_sigma_scale=lm.odometry_sigma_scale, max_maps=limit),
        repeat,
    )
    full, remainder = _short(maps, lm.segment_length)
    return {
        "case": "victoria_park",
        "runs": repeat,
        "poses": data.num_poses,
        "trees": int(len(data.tree_ids)),
        "observations": int(len(data.observations)),
        "distance_m": round(data.distance, 1),
        "segment_length_m": cfg.local_maps.segment_length,
        "maps": len(maps),
        "full_maps": full,
        "remainder_m": remainder,
        "trees_per_map_mean": round(statistics.mean(len(m.tree_ids) for m in maps), 2),
        "load_s_min": min(load_times),
        "build_s_min": min(build_times),
        "build_s_median": statistics.median(build_times),
    }


def bench_synthetic(name: str, repeat: int) -> dict:
    cfg = default_config(name)
    park, gen_times = _timed(lambda: synthetic_park(**cfg.data.synthetic.park_arguments()), repeat)

    lm = cfg.local_maps

    def build():
        return [
            build_local_maps(run, lm.segment_length, robot=r, keep_remainder=lm.keep_remainder,
                             odometry_sigma_scale=lm.odometry_sigma_scale)
            for r, run in enumerate(park.runs, start=1)
        ]

    maps_by_robot, build_times = _timed(build, repeat)
    maps = [m for ms in maps_by_robot for m in ms]
    full, remainder = _short(maps, lm.segment_length)
    return {
        "case": name,
        "runs": repeat,
        "poses": sum(r.num_poses for r in park.runs),
        "trees": int(len(set().union(*(set(r.tree_ids.tolist()) for r in park.runs)))),
        "observations": sum(len(r.observations) for r in park.runs),
        "distance_m": round(sum(r.distance for r in park.runs), 1),
        "segment_length_m": cfg.local_maps.segment_length,
        "maps": len(maps),
        "full_maps": full,
        "remainder_m": remainder,
        "trees_per_map_mean": round(statistics.mean(len(m.tree_ids) for m in maps), 2),
        "load_s_min": min(gen_times),
        "build_s_min": min(build_times),
        "build_s_median": statistics.median(build_times),
    }


def main(argv=None) -> int:
    parser = script_parser(__doc__)
    parser.add_argument("--repeat", type=int_at_least(1), default=3,
                        help="runs per case, min and median reported (default: %(default)s; "
                             "synthetic_large runs max(1, repeat // 3) times)")
    parser.add_argument("--large", action="store_true", help="also the synthetic_large config (520 maps)")
    parser.add_argument("--json", type=Path, default=Path("bench_localmaps.json"),
                        help="where to write the JSON (default: %(default)s, replaced)")
    args = parser.parse_args(argv)
    check_output(parser, args.json)

    rows = [bench_victoria_park(args.repeat), bench_synthetic("synthetic", args.repeat)]
    if args.large:
        rows.append(bench_synthetic("synthetic_large", max(1, args.repeat // 3)))

    header = f"{'case':<16}{'poses':>7}{'trees':>7}{'obs':>7}{'km':>7}{'maps':>6}{'trees/map':>10}{'load s':>8}{'build s':>9}{'median s':>10}"
    print(header)
    print("-" * len(header))
    for r in rows:
        print(
            f"{r['case']:<16}{r['poses']:>7}{r['trees']:>7}{r['observations']:>7}{r['distance_m'] / 1000:>7.2f}"
            f"{r['maps']:>6}{r['trees_per_map_mean']:>10.1f}{r['load_s_min']:>8.3f}{r['build_s_min']:>9.3f}"
            f"{r['build_s_median']:>10.3f}"
        )
    report = {
        "arguments": {"repeat": args.repeat, "large": args.large, "json": str(args.json)},
        "machine": machine(),
        "repeat": args.repeat,  # runs per case: each row's "runs" (synthetic_large: max(1, repeat // 3))
        "results": rows,
    }
    write_json(args.json, report)
    print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    run_script(main)
