"""A PNG of a saved recording, painted by rerun's headless viewer (no display needed).

Opens REC.rrd (``mrslam replay --save REC.rrd``) in ``rerun --headless``, puts
the time cursor at a protocol step (default: the last) and writes a picture of
the whole viewer, or of one view, to OUT.png (``mrslam.viz.render.render``).
It needs a graphics adapter: a GPU, or a software rasterizer such as Mesa's
lavapipe (Debian and Ubuntu: ``apt-get install mesa-vulkan-drivers``).

The views of mrslam's layout: "Global map", "Map graph (branches ->, chords -)",
"Fusions", "Basis cycles", "Basis weight (m)", "Basis update (ms)".

usage: python scripts/screenshot.py REC.rrd OUT.png [--view NAME] [--step N] [--size 1600x1000] [--timeout 120]
"""

from __future__ import annotations

import argparse
import os
import re
import signal
from pathlib import Path

from mrslam.argtypes import check_output, int_at_least, positive_float, run_script, script_parser
from mrslam.viz.render import SIZE_LIMITS, render, viewer_client_class  # no rerun import until render() runs


def window_size(text: str) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` in logical points, each within ``render.SIZE_LIMITS`` (64 to 8192)."""
    lo, hi = SIZE_LIMITS
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m or not all(lo <= int(v) <= hi for v in m.groups()):
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, each {lo} to {hi} (e.g. 1600x1000), got {text!r}")
    return int(m.group(1)), int(m.group(2))


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("recording", metavar="REC.rrd", help="the recording to picture (mrslam replay --save REC.rrd)")
    ap.add_argument("out", metavar="OUT.png", help="where to write the PNG")
    ap.add_argument("--view", metavar="NAME", help="picture this view only, by its name (default: the whole viewer)")
    ap.add_argument("--step", type=int_at_least(0), help="the protocol step to show (default: the last)")
    ap.add_argument("--size", type=window_size, default=(1600, 1000), metavar="WxH",
                    help="the viewer's window in logical points (default 1600x1000)")
    ap.add_argument("--timeout", type=positive_float, default=120.0,
                    help="seconds for the whole of it (default 120; a software rasterizer is slow)")
    args = ap.parse_args()
    if not os.path.isfile(args.recording):
        ap.error(f"{args.recording}: no such recording file")
    check_output(ap, args.out, "OUT.png", dash="the picture is written to a file, not standard output")

    def stop(signum, frame):  # SIGTERM / SIGHUP: unwind, so that render() stops its viewer
        raise SystemExit(128 + signum)

    # rerun (and numpy) imported before the handlers: raised inside numpy's import, the
    # SystemExit came out as an ImportError, exit code 2 instead of 143
    viewer_client_class()

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, stop)
    try:
        png = render(args.recording, view=args.view, step=args.step, size=args.size, timeout=args.timeout)
    except ValueError as exc:  # no view of that name, no step timeline
        ap.exit(2, f"{ap.prog}: error: {exc}\n")
    Path(args.out).write_bytes(png)
    print(f"wrote {args.out} ({len(png) / 1024:.0f} KiB)")


if __name__ == "__main__":
    run_script(main)
