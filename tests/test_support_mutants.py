"""Tests from a mutation run of viz.bridge, viz.spawn, argtypes, keys, errors, checks and backend.{g2o,se2,factors}.

Each test kills a hand-made mutant the suite let live (named in the comment above it:
module:line, the change, and why it matters); every one fails on that mutant and passes
on the code as it is. Real gtsam poses, a real CycleBasis, real rerun recordings read back
with rerun's own reader; no viewer window is opened.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
gtsam = pytest.importorskip("gtsam")

from test_viz import _report, free_ports, rrd_column

from mrslam.keys import MapKey
from mrslam.mcb import CycleBasis
from mrslam.reports import GlobalMap
from mrslam.viz import Viewer, open_recording
from mrslam.viz import layout as L


def _saved(path):
    """A recording saved to ``path`` (read back with ``rrd_column`` once disconnected)."""
    rec = rr.RecordingStream("mrslam_test")
    rec.save(path)
    return path, rec


# --- viz/bridge.py: open_recording ----------------------------------------------------------


def test_a_saved_recording_carries_the_default_blueprint(tmp_path):
    # kills viz/bridge.py:107 `rec.set_sinks(*sinks, default_blueprint=L.blueprint())` -> `rec.set_sinks(*sinks)`
    # (an .rrd written by `--save` opened on rerun's automatic layout: no map / graph / series panels)
    import rerun.chunk

    path = tmp_path / "bp.rrd"
    sinks = open_recording(save=path)
    sinks.recording.log("world/x", rr.Points2D([[0.0, 0.0]]))
    sinks.recording.disconnect()
    blueprints = rerun.chunk.RrdReader(path).blueprints()
    assert [b.application_id for b in blueprints] == ["mrslam"]


def test_serve_and_spawn_start_the_viewer_on_the_port_after_the_servers(tmp_path):
    # kills viz/bridge.py:103 `port = grpc_port + 1 if serve else grpc_port` -> `port = grpc_port`
    # (with --serve the gRPC server holds grpc_port: the viewer was never started, the recording
    # streamed to its own server instead). The stand-in "viewer" only records its port and listens;
    # it runs in a child process so that the served ports are closed with it.
    got = tmp_path / "port"
    exe = tmp_path / "viewer"
    exe.write_text(f"#!{sys.executable}\n" + textwrap.dedent(f"""
        import socket, sys, time
        port = int(next(a for a in sys.argv[1:] if a.startswith("--port=")).split("=", 1)[1])
        open({str(got)!r}, "w").write(str(port))
        with socket.socket() as s:
            s.bind(("127.0.0.1", port))
            s.listen()
            time.sleep(2)
    """))
    exe.chmod(0o755)
    grpc, web = free_ports(2)
    code = textwrap.dedent(f"""
        import os
        from mrslam.viz import bridge
        bridge.rerun_executable = lambda: {str(exe)!r}
        sinks = bridge.open_recording(spawn=True, serve=True, grpc_port={grpc}, web_port={web})
        print(sinks.serving)
        os._exit(0)  # no flush to the stand-in at exit
    """)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"http://127.0.0.1:{web}/?url=rerun+http://127.0.0.1:{grpc}/proxy"
    assert got.exists(), "the viewer was not started"
    assert got.read_text() == str(grpc + 1)


# --- viz/bridge.py: what the viewer re-logs -------------------------------------------------


class _Moving:
    """A manager's read side with real values: robot 1's six maps in a row, shifted by ``shift`` metres."""

    def __init__(self):
        self.keys = [MapKey(1, i) for i in range(6)]
        self.basis = CycleBasis()
        self.basis.add_node(self.keys[0])
        for parent, child in zip(self.keys, self.keys[1:]):
            self.basis.add_node(child, parent=parent, weight=10.0)
        self.shift = 0.0

    def global_map(self):
        poses = {k: gtsam.Pose2(10.0 * k.index + self.shift, 0.0, 0.0) for k in self.keys}
        return GlobalMap(poses, {0: np.array([5.0, 5.0])}, dict.fromkeys(self.keys, self.keys[0]), {0: self.keys[0]})


def test_a_robot_is_redrawn_when_it_moves_more_than_the_resolution_only(tmp_path):
    # kills viz/bridge.py:112 `RESOLUTION = 0.05` -> `0.5` (moves of decimetres were never redrawn)
    # kills viz/bridge.py:119 `a.dtype.kind == "f"` -> `== "i"` (float positions compared unrounded:
    # every millimetre of iSAM2 drift re-logged every robot)
    path, rec = _saved(tmp_path / "moves.rrd")
    m = _Moving()
    viewer = Viewer(rec, robots=[1])
    for submission, shift in enumerate([0.0, 0.01, 0.11, 0.12]):  # 1 cm: below 5 cm; 10 cm: above
        m.shift = shift
        viewer.on_step(_report(submission, submission, m.keys[submission]), m)
    rec.disconnect()
    assert viewer.errors == 0
    rows = rrd_column(path, f"{L.robot_path(1)}/references", "Points2D:positions")
    assert [s for s, _ in rows] == [0, 2]
    assert rows[1][1][0] == pytest.approx([0.11, 0.0])


def _world_manager():
    from test_viz import _Manager

    return _Manager()


def test_trees_are_refreshed_after_a_graph_fusion_alone():
    # kills viz/bridge.py:313 `or bool(report.graph_fusions)` dropped from the refresh rule (two robots'
    # graphs fused within a protocol step: their trees kept the old, separate positions until the next step)
    m = _world_manager()
    reads = []
    full_read = m.global_map
    m.global_map = lambda: reads.append(1) or full_read()
    viewer = Viewer(rr.RecordingStream("mrslam_test"), robots=[1, 2])
    viewer.on_step(_report(0, 0, MapKey(1, 0)), m)
    from mrslam.reports import GraphFusion

    gf = GraphFusion(MapKey(1, 0), MapKey(2, 0), ((MapKey(1, 1), MapKey(2, 3)),), 1.0)
    viewer.on_step(_report(1, 0, MapKey(2, 0), graph_fusions=[gf]), m)  # same protocol step, no node fusion
    assert len(reads) == 2 and viewer.errors == 0


def test_a_tree_refresh_redraws_the_robots_that_did_not_submit(tmp_path):
    # kills viz/bridge.py:345 `everyone = robot is None or self._stale is None` -> `robot is None`
    # (at a refresh only the submitting robot was redrawn: the others stayed where an older map had them)
    path, rec = _saved(tmp_path / "others.rrd")
    m = _world_manager()
    viewer = Viewer(rec, robots=[1, 2])
    viewer.on_step(_report(0, 0, MapKey(1, 0)), m)
    m.poses = {k: (gtsam.Pose2(p.x() + 3.0, p.y(), p.theta()) if k.robot == 2 else p) for k, p in m.poses.items()}
    viewer.on_step(_report(1, 1, MapKey(1, 1)), m)  # a new protocol step: trees and every robot re-read
    rec.disconnect()
    assert viewer.errors == 0
    rows = rrd_column(path, f"{L.robot_path(2)}/references", "Points2D:positions")
    assert [s for s, _ in rows] == [0, 1]


def test_a_robot_first_seen_in_a_step_gets_its_annotation(tmp_path):
    # kills viz/bridge.py:368 (the `report.robot not in self._robots` branch dropped): a robot the viewer
    # was not told about was drawn without its name and colour
    path, rec = _saved(tmp_path / "new_robot.rrd")
    viewer = Viewer(rec, robots=[1])
    viewer.on_step(_report(0, 0, MapKey(2, 0)), _world_manager())
    rec.disconnect()
    assert viewer.errors == 0
    contexts = rrd_column(path, L.WORLD, "AnnotationContext:context")
    classes = {e["class_id"]: e["class_description"]["info"]["label"] for e in contexts[-1][1][0]}
    assert classes == {0: "unknown", 1: "robot 1", 2: "robot 2"}


def test_the_automatic_region_is_centred_on_the_last_fusion_of_the_step():
    # kills viz/bridge.py:386 `report.fusions[-1][2]` -> `report.fusions[0][2]` (after a chain of
    # fusions the highlighted region was around a node that no longer exists)
    m = _world_manager()
    viewer = Viewer(rr.RecordingStream("mrslam_test"), robots=[1, 2], regional_hops=1)
    fusions = [(MapKey(1, 4), MapKey(1, 5), MapKey(1, 4)), (MapKey(1, 0), MapKey(1, 4), MapKey(1, 0))]
    viewer.on_step(_report(0, 0, MapKey(1, 5), fusions=fusions), m)
    assert viewer.errors == 0
    assert [c["center"] for c in m.region_calls] == [MapKey(1, 0)]


def test_zero_regional_hops_are_accepted():
    # kills viz/bridge.py:196 `regional_hops < 0` -> `regional_hops <= 0` (the documented "an int >= 0":
    # a region of the fused node alone was refused)
    m = _world_manager()
    viewer = Viewer(rr.RecordingStream("mrslam_test"), robots=[1, 2], regional_hops=0)
    assert viewer.regional_hops == 0
    viewer.on_step(_report(0, 0, MapKey(1, 5), fusions=[(MapKey(1, 0), MapKey(1, 5), MapKey(1, 0))]), m)
    assert viewer.errors == 0 and [c["hops"] for c in m.region_calls] == [0]


def test_close_without_disconnect_keeps_the_viewer_logging(tmp_path):
    # kills viz/bridge.py:263 `self._closed = True` outside `if disconnect:` (close() alone, a flush,
    # made every later step an error: the documented way to keep logging to the recording)
    path, rec = _saved(tmp_path / "flushed.rrd")
    m = _world_manager()
    warnings = []
    viewer = Viewer(rec, robots=[1, 2], warn=warnings.append)
    viewer.on_step(_report(0, 0, MapKey(1, 0)), m)
    viewer.close()
    m.landmarks = {**m.landmarks, 99: np.array([1.0, 1.0])}
    viewer.on_step(_report(1, 1, MapKey(1, 1)), m)
    viewer.close(disconnect=True)
    assert viewer.errors == 0 and warnings == []
    assert [s for s, _ in rrd_column(path, L.LANDMARKS, "Points2D:positions")] == [0, 1]


def test_close_redraws_at_the_last_steps_time_whatever_the_recordings_time_is(tmp_path):
    # kills viz/bridge.py:333 (`V.set_step(...)` dropped from _log_final): the final redraw landed at
    # whatever time the recording was set to last, e.g. by the user's own logging after the replay
    path, rec = _saved(tmp_path / "final.rrd")
    m = _world_manager()
    viewer = Viewer(rec, robots=[1, 2])
    viewer.on_step(_report(0, 0, MapKey(1, 0)), m)
    viewer.on_step(_report(1, 0, MapKey(2, 0)), m)  # same protocol step: trees not re-read
    m.landmarks = {**m.landmarks, 99: np.array([1.0, 1.0])}
    rec.set_time(L.SUBMISSION_TIMELINE, sequence=99)
    rec.log("user/note", rr.TextLog("the user's own entry"))
    viewer.close(disconnect=True)
    assert viewer.errors == 0
    rows = rrd_column(path, L.LANDMARKS, "Points2D:positions")
    assert [(s, len(v)) for s, v in rows] == [(0, 12), (1, 13)]


# --- viz/spawn.py ---------------------------------------------------------------------------

from mrslam.viz import spawn


def _executable(folder, name="rerun"):
    folder.mkdir(exist_ok=True)
    exe = folder / name
    exe.write_text("#!/bin/sh\nexit 1\n")  # never run: only found
    exe.chmod(0o755)
    return exe


def test_the_rerun_on_path_comes_first(tmp_path, monkeypatch):
    # kills viz/spawn.py:27 (the `shutil.which("rerun")` result dropped): the rerun beside this Python
    # was spawned even when the user's PATH names another one (an activated venv, a newer viewer)
    exe = _executable(tmp_path / "bin")
    monkeypatch.setenv("PATH", str(exe.parent))
    assert spawn.rerun_executable() == str(exe)


def test_no_rerun_anywhere_is_none(tmp_path, monkeypatch):
    # kills viz/spawn.py:30 `str(beside) if beside.exists() else None` -> `str(beside)` (a viewer that is not
    # installed was "found": can_spawn said yes and the spawn failed later)
    monkeypatch.setenv("PATH", str(tmp_path))  # an empty folder
    monkeypatch.setattr(spawn.sys, "executable", str(tmp_path / "venv" / "bin" / "python"))
    assert spawn.rerun_executable() is None
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setenv("WAYLAND_DISPLAY", "wayland-0")
    assert spawn.can_spawn() == (False, "the rerun viewer executable is not on PATH")


def _dead_x_display() -> str:
    return ":" + str(next(n for n in range(900, 1000) if not os.path.exists(f"/tmp/.X11-unix/X{n}")))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the display rules are Linux's")
def test_a_wayland_session_is_not_judged_by_its_x_display(tmp_path, monkeypatch):
    # kills viz/spawn.py:46 `if display and not wayland:` -> `if display:` (a Wayland session whose
    # DISPLAY names an XWayland that is not running yet was told it has no display)
    exe = _executable(tmp_path / "bin")
    monkeypatch.setenv("PATH", str(exe.parent))
    monkeypatch.setenv("DISPLAY", _dead_x_display())
    monkeypatch.setenv("WAYLAND_DISPLAY", "wayland-0")
    assert spawn.can_spawn() == (True, "")


def test_a_display_number_of_non_ascii_digits_is_no_display():
    # kills viz/spawn.py:76 `or not number.isascii()` dropped (":١" passed str.isdigit and int() and
    # was probed as display 1)
    assert spawn.x_display_problem(":\u0661") == (
        "DISPLAY=':\u0661' is not an X display (expected e.g. :0 or localhost:10.0)")


def test_a_launchd_socket_display_is_trusted():
    # kills viz/spawn.py:79 `"/" in host and not host.startswith("/")` -> `"/" in host` (macOS's
    # /private/tmp/com.apple.launchd.X/org.xquartz:0 was cut at its first "/" and probed over TCP)
    # kills viz/spawn.py:92 (the `if host.startswith("/"): return None` branch dropped: the same path
    # was probed over TCP as a host name, "Name or service not known")
    assert spawn.x_display_problem("/private/tmp/com.apple.launchd.abc/org.xquartz:0") is None


def test_a_unix_protocol_display_is_probed_on_its_socket_not_over_tcp():
    # kills viz/spawn.py:81 `or protocol == "unix"` dropped ("unix/localhost:N", X's explicit local
    # socket form, was probed at TCP port 6000 + N)
    display = _dead_x_display()
    number = display[1:]
    assert spawn.x_display_problem(f"unix/localhost{display}") == (
        f"the display DISPLAY='unix/localhost{display}' does not answer (no X server at /tmp/.X11-unix/X{number})")


# --- argtypes.py ----------------------------------------------------------------------------

import argparse
import threading

from mrslam.argtypes import output_problem, positive_float


def test_a_positive_float_refuses_zero():
    # kills argtypes.py:66 `lambda v: v > 0` -> `v >= 0` (a step length, a sigma of 0 passed the
    # command line and failed, or divided by zero, in the run)
    with pytest.raises(argparse.ArgumentTypeError, match=r"^must be a finite positive number, got '0'$"):
        positive_float("0")
    with pytest.raises(argparse.ArgumentTypeError, match="got '-0.0'"):
        positive_float("-0.0")
    assert positive_float("5e-324") == 5e-324


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_an_output_fifo_without_a_reader_is_refused_at_once(tmp_path):
    # kills argtypes.py:103 (`| O_NONBLOCK` dropped): the check of a FIFO nobody reads blocked forever
    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    answer = []
    asking = threading.Thread(target=lambda: answer.append(output_problem(fifo, "--json")), daemon=True)
    asking.start()
    asking.join(timeout=5)
    if asking.is_alive():  # release the blocked open(): a reader appears
        os.close(os.open(fifo, os.O_RDONLY | os.O_NONBLOCK))
        asking.join(timeout=10)
        pytest.fail("output_problem blocked on a FIFO without a reader")
    assert answer and answer[0].startswith(f"cannot write --json {fifo}: "), answer


# --- keys.py --------------------------------------------------------------------------------


@pytest.mark.parametrize("text", ["r1/3", "1.3", "r1m3", " r1 m 3 "])
def test_a_map_key_reads_every_separator_the_parser_takes(text):
    # kills keys.py:13 `[:/.m]` -> `[:/.]` (the separators besides ":" are not in the docstring;
    # this pins them, "r1m3" included, so that none disappears unnoticed)
    assert MapKey.parse(text) == MapKey(1, 3)


# --- errors.py ------------------------------------------------------------------------------

from mrslam.errors import first_paragraph, one_line


def test_a_message_without_text_is_named_by_its_type():
    # kills errors.py:125 `... or type(exc).__name__` dropped from first_paragraph (gtsam's bare
    # RuntimeError() made the CLI print "error: <map>: <what>:  (--debug shows ...)" with nothing to say)
    assert first_paragraph(RuntimeError()) == "RuntimeError"
    assert first_paragraph(ValueError(" \n\n ")) == "ValueError"


def test_a_missing_files_name_is_added_once():
    # kills errors.py:137 `and str(exc.filename) not in text` dropped (the usual OSError text, which
    # names the file, got it a second time: "...: 'x.toml': x.toml")
    exc = FileNotFoundError(2, "No such file or directory", "x.toml")
    assert one_line(exc) == "[Errno 2] No such file or directory: 'x.toml'"
    assert one_line(FileNotFoundError(2, "No such file or directory")) == "[Errno 2] No such file or directory"


def test_input_errors_are_value_errors_as_promised():
    # kills errors.py:96 `class SubmitError(MrslamError, ValueError)` -> `(MrslamError)` and
    # kills errors.py:49 `class DataError(MrslamError, ValueError)` -> `(MrslamError)` (the module's
    # promise "either except works": a caller's `except ValueError` let a bad map or data file through)
    from mrslam import MapManager, default_config
    from mrslam.datasets import synthetic_park
    from mrslam.datasets.victoria import read_dataset
    from mrslam.errors import ConfigError, DataError, GraphError, MrslamError, SubmitError, UnknownKeyError
    from mrslam.localmap import build_local_maps

    for cls in (ConfigError, DataError, GraphError, SubmitError):
        assert issubclass(cls, MrslamError) and issubclass(cls, ValueError), cls
    assert issubclass(UnknownKeyError, KeyError)
    with pytest.raises(ValueError, match="cannot read data file"):
        read_dataset("no/such/victoria_park.txt")
    first = build_local_maps(synthetic_park(robots=1, distance=45.0).runs[0], keep_remainder=False)[0]
    manager = MapManager(default_config("synthetic"))
    manager.submit(first)
    with pytest.raises(ValueError, match="repeated index 0"):
        manager.submit(first)


# --- checks.py ------------------------------------------------------------------------------

from mrslam.checks import apart, finite_xyt


def test_apart_never_prints_a_value_as_the_bound_prints_with_g():
    # kills checks.py:116 `and text != f"{bound:g}"` dropped (a message "1.23457 > 1.23457" for a bound
    # of 1.2345678 printed with :g; the callers' bounds today are round, apart's promise is general)
    bound = 1.2345678
    text = apart(1.23457, bound)
    assert text != f"{bound:g}" and text != f"{bound:.3g}" and float(text) == 1.23457


def test_finite_xyt_takes_three_numbers_as_a_column_or_a_row():
    # kills checks.py:174 `.reshape(-1)` dropped (a (3, 1) column, as linear algebra gives a pose,
    # or a (1, 3) row was refused as "not three finite numbers")
    assert finite_xyt(np.array([[1.0], [2.0], [0.5]]), "the pose") == (1.0, 2.0, 0.5)
    assert finite_xyt(np.array([[1.0, 2.0, 0.5]]), "the pose") == (1.0, 2.0, 0.5)


# --- backend/g2o.py -------------------------------------------------------------------------

from mrslam.backend.g2o import vertex_id, write_g2o


def test_a_robot_zero_key_has_a_vertex_id():
    # kills backend/g2o.py:45 `robot < 0` -> `robot < 1` (the documented "a robot >= 0": keys of a
    # 0-based robot numbering could not be exported)
    assert vertex_id(MapKey(0, 5)) == 5
    with pytest.raises(ValueError, match="has no vertex id"):
        vertex_id(MapKey(-1, 5))


@pytest.mark.parametrize("key", [MapKey(1.5, 0), MapKey(True, 0), MapKey(1, 2.0), MapKey(np.float64(2), 1)])
def test_a_key_of_non_integers_has_no_vertex_id(key):
    # kills backend/g2o.py:45 `not (is_integer(robot) and is_integer(index))` -> a None check only
    # (MapKey(1.5, 0) became vertex 1000000, the id of r1:0: two maps written as one vertex)
    with pytest.raises(ValueError, match="has no vertex id"):
        vertex_id(key)


def test_the_information_written_is_that_of_the_covariances_symmetric_part(tmp_path):
    # kills backend/g2o.py:131 `return 0.5 * (info + info.T)` -> `return info` (a covariance that is
    # symmetric only to the checks' 1e-9 gave an upper triangle of inv(c) read from one side, not the
    # information of what the solver uses, (c + c^T) / 2)
    a, b = MapKey(1, 0), MapKey(1, 1)
    cov = np.array([[0.25, 0.1 * (1 + 5e-10), 0.01], [0.1, 0.3, 0.02], [0.01 * (1 - 5e-10), 0.02, 0.04]])
    path = tmp_path / "asym.g2o"
    write_g2o(path, {a: (0, 0, 0), b: (1, 0, 0)}, [(a, b, (1, 0, 0), cov)])
    edge = next(line for line in path.read_text().splitlines() if line.startswith("EDGE_SE2"))
    upper = [float(v) for v in edge.split()[6:]]
    info = np.linalg.inv(0.5 * (cov + cov.T))
    want = [info[0, 0], info[0, 1], info[0, 2], info[1, 1], info[1, 2], info[2, 2]]
    assert upper == pytest.approx(want, rel=1e-13, abs=0)


def test_an_empty_export_is_an_empty_file(tmp_path):
    # kills backend/g2o.py:124 `("\n" if lines else "")` -> `"\n"` (a graph of nothing was written as
    # a blank line: a file of zero vertices and zero edges holds no line at all)
    path = tmp_path / "empty.g2o"
    assert write_g2o(path, {}, []) == (0, 0)
    assert path.read_bytes() == b""


# --- backend/factors.py ---------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["branch", "fusion", "loop"])
def test_every_factor_but_a_prior_needs_a_covariance_isam2_can_use(kind):
    # kills backend/factors.py:288 `check_covariance if kind == "prior"` -> `if kind in ("prior", "fusion")`
    # (a fusion's nearly singular covariance was stored, and broke a later Cholesky update of iSAM2)
    from mrslam.backend.factors import PoseFactor

    with pytest.raises(ValueError, match=r"covariance is ill-conditioned: smallest eigenvalue 1e-16 < 1e-12"):
        PoseFactor(kind, MapKey(1, 0), MapKey(1, 1), np.zeros(3), np.diag([1.0, 1.0, 1e-16]))
    prior = PoseFactor("prior", MapKey(1, 0), None, np.zeros(3), np.diag([1.0, 1.0, 1e-16]))
    assert prior.covariance[2, 2] == 1e-16


# --- defects the same run found (each test fails on the code before its fix) ------------------


def test_a_display_beyond_the_tcp_ports_is_not_an_x_display():
    # DISPLAY=127.0.0.1:99999999999999999999 was an OverflowError the CLI blamed on the
    # config; 127.0.0.1:70000 probed port 10464 (76000 wrapped)
    from mrslam.viz.spawn import x_display_problem

    for display in ("127.0.0.1:99999999999999999999", "127.0.0.1:70000", "localhost:59536"):
        assert x_display_problem(display) == (
            f"DISPLAY={display!r} is not an X display (display {int(display.rsplit(':')[1])} has no TCP port: "
            "6000 + N > 65535)"
        )


def test_port_zero_is_no_viewer_url():
    # port 0 probed port 80 ("no viewer at 127.0.0.1:80")
    from mrslam.viz.spawn import viewer_listening

    assert viewer_listening("rerun+http://127.0.0.1:0/proxy") == (
        False, "not a viewer URL (port 0); expected e.g. rerun+http://127.0.0.1:9876/proxy")


def test_asking_about_a_dangling_symlink_keeps_it(tmp_path):
    # output_problem deleted the symlink and left an empty file where it pointed
    from mrslam.argtypes import output_problem

    (tmp_path / "out").mkdir()
    link = tmp_path / "link.json"
    link.symlink_to(tmp_path / "out" / "real.json")
    assert output_problem(link, "--json") is None
    assert link.is_symlink() and not (tmp_path / "out" / "real.json").exists()


@pytest.mark.parametrize("value", [["1", "2", "0.5"], [True, False, True], np.array([1, 0, 1], dtype=bool)])
def test_a_pose_of_text_or_bools_is_refused(value):
    # finite_xyt took text and bools (float() converts them); write_g2o wrote them as vertices
    from fractions import Fraction

    from mrslam.checks import finite_xyt

    with pytest.raises(ValueError, match=r"^p must be three finite numbers \(x, y, theta\), got "):
        finite_xyt(value, "p")
    assert finite_xyt([Fraction(1, 2), 2, np.float32(0.5)], "p") == (0.5, 2.0, 0.5)


def test_wrap_angle_never_gives_minus_pi():
    # just above pi the mod rounded to 2 pi: -pi, outside the documented (-pi, pi]
    from mrslam.backend.se2 import wrap_angle

    for theta in (np.nextafter(np.pi, 4), -np.pi, np.pi, 3 * np.pi, np.nextafter(-np.pi, -4)):
        assert -np.pi < wrap_angle(theta) <= np.pi, theta
    assert wrap_angle(np.nextafter(np.pi, 4)) == np.pi


def test_g2o_refuses_a_self_loop_and_ids_beyond_64_bits(tmp_path):
    # a self-loop edge was written (PoseFactor refuses one), and MapKey(10**15, 0) became
    # vertex 10**21, which gtsam.readG2o cannot parse
    import gtsam

    from mrslam.backend.g2o import MAX_ROBOT, vertex_id, write_g2o
    from mrslam.keys import MapKey

    a = MapKey(1, 0)
    with pytest.raises(ValueError, match=r"^g2o: edge r1:0–r1:0 is a self-loop"):
        write_g2o(tmp_path / "x.g2o", {a: gtsam.Pose2()}, [(a, a, gtsam.Pose2(), np.eye(3))])
    assert not (tmp_path / "x.g2o").exists()
    with pytest.raises(ValueError, match=r"the id must fit in 64 bits"):
        vertex_id(MapKey(10**15, 0))
    top, below = MapKey(MAX_ROBOT, 999_999), MapKey(MAX_ROBOT, 999_998)
    path = tmp_path / "top.g2o"
    write_g2o(path, {top: gtsam.Pose2(), below: gtsam.Pose2(1, 0, 0)}, [(top, below, gtsam.Pose2(1, 0, 0), np.eye(3))])
    graph, initial = gtsam.readG2o(str(path))
    assert (graph.size(), initial.size()) == (1, 2)
