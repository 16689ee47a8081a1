"""The benchmark scripts' command lines: help, and bad options as one line (no traceback, exit 2).

The scripts' full runs are benchmarks, run by hand; ``bench_localmaps`` also has a
short real run in test_localmap.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest


def default_sigint() -> None:
    """In a child about to be sent Ctrl-C: SIGINT at its default. A shell starts background
    jobs with SIGINT ignored, the children inherit that, and Python then installs no
    KeyboardInterrupt handler, so the Ctrl-C tests failed when the suite ran in the background."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
_ENV = dict(os.environ, PYTHONPATH=str(SCRIPTS.parent) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def script(name, *args, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPTS / name), *map(str, args)], cwd=cwd, env=_ENV,
                          capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)


NAMES = ["bench_mcb.py", "bench_regional.py", "bench_localmaps.py", "bench_viewer.py", "calibrate_odometry.py",
         "study_cycleset_radius.py", "study_covariance_bounds.py", "screenshot.py"]


@pytest.mark.parametrize("name", NAMES)
def test_help_explains_every_option(name, tmp_path):
    proc = script(name, "--help", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    options = [ln.split()[0] for ln in proc.stdout.splitlines() if ln.strip().startswith("--")]
    assert options, proc.stdout
    for chunk in proc.stdout.split("options:")[1].split("\n  -")[1:]:
        first, *rest = chunk.split("\n")
        has_help = "  " in first.strip() or bool(rest and rest[0].strip())
        assert has_help, f"{name}: an option without help: -{first.strip()}"


@pytest.mark.parametrize(
    "name, args, needle",
    [
        ("bench_mcb.py", ["--sizes", "-5"], "--sizes"),
        ("bench_mcb.py", ["--sizes", "3"], "at least 50"),
        ("bench_mcb.py", ["--updates", "-3"], "--updates"),
        ("bench_mcb.py", ["--sizes", "100", "--json", "no/such/dir/x.json"], "no such directory"),
        ("bench_mcb.py", ["--sizes", "100", "--json", "."], "is a directory"),
        ("bench_regional.py", ["--robots", "0"], "--robots"),
        ("bench_regional.py", ["--sensor-range", "-5"], "--sensor-range"),
        ("bench_regional.py", ["--centres", "0"], "--centres"),
        ("bench_regional.py", ["--hops", "-1"], "--hops"),
        ("bench_regional.py", ["--size", "nan"], "--size"),
        ("bench_localmaps.py", ["--repeat", "0"], "--repeat"),
        ("bench_localmaps.py", ["--json", "no/such/dir/x.json"], "no such directory"),
        ("bench_viewer.py", ["--repeat", "0"], "--repeat"),
        ("bench_viewer.py", ["--steps", "0"], "--steps"),
        ("calibrate_odometry.py", ["--scales", "-1"], "--scales"),
        ("study_cycleset_radius.py", ["--sizes", "10"], "at least 50"),
        ("study_cycleset_radius.py", ["--updates", "0"], "--updates"),
        ("study_covariance_bounds.py", ["--seconds", "-1"], "--seconds"),
        ("study_covariance_bounds.py", ["--bounds", "1e-8", "x", "1e6"], "--bounds"),
        ("calibrate_odometry.py", ["nosuch.toml"], "configuration file not found"),
        # a value the config refuses is its one-line error (they were tracebacks: dataclasses.replace
        # skipped the checks), and so is one the study cannot draw
        ("bench_regional.py", ["--robots", "2000"], "robots: must be in [1, 1000], got 2000"),
        ("bench_regional.py", ["--distance", "1e12", "--robots", "1"], "poses per robot"),
        ("calibrate_odometry.py", ["synthetic", "--scales", "1e300"], "outside [0.01, 1000]"),
        ("calibrate_odometry.py", ["synthetic", "--scales", "1e-9"], "outside [0.01, 1000]"),
        ("study_covariance_bounds.py", ["--bounds", "1e3", "1e-8", "1e6"], "LOW must be below HIGH"),
        ("study_covariance_bounds.py", ["--bounds", "1e-3", "1e-2", "0.5"], "COND must be above 1"),
        # condition 1 asks for three equal random eigenvalues: it ran its whole time and drew nothing
        ("study_covariance_bounds.py", ["--bounds", "1e-3", "1", "1"], "COND must be above 1"),
        ("study_covariance_bounds.py", ["--seed", "-1"], "--seed"),  # was numpy's traceback
        ("bench_regional.py", ["--hops", "0"], "--hops"),  # 1-pose regions: errors 0, ratio nan
        ("bench_viewer.py", ["nosuch"], "configuration file not found"),
        ("bench_regional.py", ["--json", "-"], "--json -: the table goes to standard output"),
        ("bench_regional.py", ["--json", "nosuch/r.json"], "no such directory"),
        ("screenshot.py", ["nosuch.rrd", "out.png"], "nosuch.rrd: no such recording file"),
        ("screenshot.py", ["a.rrd", "out.png", "--size", "10x10"], "--size"),
        ("screenshot.py", ["a.rrd", "out.png", "--step", "-1"], "--step"),
    ],
)
def test_bad_options_are_one_line(name, args, needle, tmp_path):
    proc = script(name, *args, cwd=tmp_path)
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and not ln.startswith("usage:") and not ln.startswith(" ")]
    assert "Traceback" not in proc.stderr and len(lines) == 1, proc.stderr
    assert needle in lines[0], (needle, lines[0])


@pytest.mark.parametrize("name", ["bench_viewer.py", "calibrate_odometry.py"])
def test_the_scripts_name_configs_as_mrslam_does(name, tmp_path):
    # a folder named like a built-in hid it from bench_viewer ("Is a directory"), and
    # calibrate_odometry read the built-in where mrslam reads a file of that name
    (tmp_path / "synthetic").write_text("not = [toml\n")
    proc = script(name, "synthetic", cwd=tmp_path)
    assert proc.returncode == 2 and "shadows the built-in config 'synthetic'" in proc.stderr, proc.stderr
    (tmp_path / "synthetic").unlink()
    (tmp_path / "synthetic").mkdir()
    extra = ["--steps", "1", "--repeat", "1"] if name == "bench_viewer.py" else ["--scales", "1"]
    proc = script(name, "synthetic", *extra, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr


def test_screenshot_to_standard_output_says_why_not(tmp_path):
    (tmp_path / "a.rrd").write_bytes(b"RRF2" + bytes(60))
    proc = script("screenshot.py", "a.rrd", "-", cwd=tmp_path)  # it said "the table goes to standard output"
    assert proc.returncode == 2 and "OUT.png -: the picture is written to a file" in proc.stderr, proc.stderr


def test_the_radius_study_runs(tmp_path):
    proc = script("study_cycleset_radius.py", "--sizes", "120", "--updates", "4", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    row = proc.stdout.splitlines()[-1].replace("|", " ").split()
    assert row[0] == "120", proc.stdout
    now, lam_all, lam_one = (float(row[i].rstrip("m")) for i in (3, 5, 7))
    assert now > 0 and lam_all <= lam_one, proc.stdout  # single-edge witnesses only: never better


def test_ctrl_c_ends_a_script_in_one_line(tmp_path):
    """Ctrl-C printed a KeyboardInterrupt traceback in every script: one line and exit 130 now."""
    import signal
    import time

    proc = subprocess.Popen([sys.executable, str(SCRIPTS / "study_covariance_bounds.py"), "--seconds", "30"],
                            cwd=tmp_path, env=_ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL, preexec_fn=default_sigint)
    try:
        deadline = time.monotonic() + 120
        line = proc.stdout.readline()  # the table's header: the study is under way
        assert "factorization" in line, line
        time.sleep(0.5)
        assert proc.poll() is None and time.monotonic() < deadline
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, (proc.returncode, err)
    assert err.strip() == "study_covariance_bounds.py: interrupted", err


def test_the_regional_benchmark_writes_its_json(tmp_path):
    """bench_regional printed its table only (the other benchmarks write JSON too)."""
    import json

    proc = script("bench_regional.py", "--robots", "2", "--distance", "400", "--size", "120", "--trees", "800",
                  "--sensor-range", "10", "--centres", "3", "--json", "r.json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["arguments"]["centres"] == 3 and report["machine"]["cpus"] >= 1
    (park,) = report["parks"]
    assert park["sensor_range"] == 10.0 and park["summary"]["maps"] == 26 and park["batch_seconds"] > 0
    assert len(park["rows"]) == 3 and {"minimum", "fundamental", "all"} <= set(park["rows"][0])
    rows = [ln for ln in proc.stdout.splitlines() if ln.startswith("| 10 |")]
    assert len(rows) == 3 and not (tmp_path / "r.json.partial").exists()
