#!/usr/bin/env python3
"""How much slower does the viewer make a replay? (issue: at most 2x ``--viewer none``).

Runs ``python -m mrslam replay`` alternately without a viewer and with every
entity logged to an ``.rrd`` file (the same logging a spawned or served viewer
gets; a headless machine cannot spawn one), ``--repeat`` times each, and prints
the median wall time of the whole command, the median replay time the summary
reports, and their ratios.

usage: python scripts/bench_viewer.py [CONFIG] [--repeat 3] [--steps N]
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mrslam.argtypes import int_at_least, run_script, script_parser
from mrslam.config import default_config, named_config

def run(args: list[str], workdir: Path) -> tuple[float, dict]:
    env = dict(os.environ)  # the mrslam this Python imports (installed, or on the caller's PYTHONPATH)
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "mrslam", "replay", *args, "--quiet", "--json", "bench.json"],
        cwd=workdir, env=env, capture_output=True, text=True,
    )
    wall = time.perf_counter() - t0
    if proc.returncode != 0:  # the command's own one-line error, and its exit code
        print(f"{Path(sys.argv[0]).name}: mrslam replay {' '.join(args)}: {proc.stderr.strip()}", file=sys.stderr)
        sys.exit(proc.returncode)
    return wall, json.loads((workdir / "bench.json").read_text())["summary"]


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("config", nargs="?", default=None,
                    help="a config TOML or a built-in name (default: the six-robot Victoria Park)")
    ap.add_argument("--repeat", type=int_at_least(1), default=3, help="runs per variant (default: %(default)s)")
    ap.add_argument("--steps", type=int_at_least(1), default=None, help="only the protocol's first N steps")
    opts = ap.parse_args()
    config = opts.config
    # a config mrslam refuses is one line and exit code 2 now, not after a first run
    if config is None:
        default_config()
    else:
        named_config(config)  # as mrslam names it: a file of a built-in's name here wins, a folder does not
        if Path(config).is_file():
            config = str(Path(config).resolve())  # the runs happen in a scratch folder: name the file absolutely
    common = ([config] if config else []) + (["--steps", str(opts.steps)] if opts.steps is not None else [])
    variants = {"--viewer none": ["--viewer", "none"], "--save (all logging)": ["--viewer", "none", "--save", "bench.rrd"]}
    walls: dict[str, list[float]] = {k: [] for k in variants}
    replays: dict[str, list[float]] = {k: [] for k in variants}
    viewer: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(tmp)
        for _ in range(opts.repeat):
            for name, extra in variants.items():
                wall, summary = run(common + extra, workdir)
                walls[name].append(wall)
                replays[name].append(float(summary.get("seconds", float("nan"))))
                if "seconds_viewer" in summary:
                    viewer.append(float(summary["seconds_viewer"]))
        size = (workdir / "bench.rrd").stat().st_size
    base_w, base_r = (statistics.median(walls["--viewer none"]), statistics.median(replays["--viewer none"]))
    print(f"{'variant':24} {'command [s]':>12} {'replay [s]':>11}")
    for name in variants:
        w, r = statistics.median(walls[name]), statistics.median(replays[name])
        print(f"{name:24} {w:12.2f} {r:11.2f}   x{w / base_w:.2f} command, x{r / base_r:.2f} replay")
    if viewer:
        print(f"time inside the viewer hook (median): {statistics.median(viewer):.2f} s; recording {size / 1e6:.1f} MB")


if __name__ == "__main__":
    run_script(main)
