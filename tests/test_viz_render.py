"""What the viewer shows, looked at: recordings rendered by rerun's headless viewer.

The other viewer tests read back what was logged; these read the pixels the
viewer paints (``mrslam.viz.render``), so they catch what the data cannot show,
such as which way up the map is drawn. They need a graphics adapter (a GPU or
Mesa's lavapipe; ``.ci/run`` installs lavapipe where it can) and are skipped,
with the reason, where there is none.
"""

from __future__ import annotations

import io

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
PIL = pytest.importorskip("PIL.Image")  # rerun-sdk depends on pillow

from mrslam.viz import layout as L
from mrslam.viz import log as V
from mrslam.viz.bridge import open_recording
from mrslam.viz.render import RenderError, can_render, render

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def renderer():
    ok, why = can_render()
    if not ok:
        pytest.skip(f"no headless rendering here: {why}")


def _centre(img: np.ndarray, rgb: tuple[int, int, int]) -> np.ndarray:
    """Mean (row, column) of the pixels within 40 of ``rgb`` in every channel."""
    near = np.all(np.abs(img[..., :3].astype(int) - np.array(rgb)) < 40, axis=-1)
    assert near.sum() > 20, f"no {rgb} blob in the picture"
    rows, cols = np.nonzero(near)
    return np.array([rows.mean(), cols.mean()])


def _axes_recording(path, *, static=True):
    """Three marks through mrslam's own set-up (its blueprint and ``log_static``): red at
    (0, 40), green at the origin, blue at (40, 0), in the map's metres under ``world``."""
    sinks = open_recording(save=path, name="axes")
    rec = sinks.recording
    if static:
        V.log_static(rec, robots=[1])
    for name, xy, rgb in (("up", (0, 40), (255, 0, 0)), ("origin", (0, 0), (0, 255, 0)), ("right", (40, 0), (0, 0, 255))):
        rec.log(f"{L.WORLD}/test/{name}", rr.Points2D([xy], radii=4.0, colors=[rgb]), static=True)
    rec.disconnect()
    return path


def test_the_map_view_draws_y_up_and_x_right(renderer, tmp_path):
    png = render(_axes_recording(tmp_path / "axes.rrd"), view="Global map", size=(900, 700))
    img = np.asarray(PIL.open(io.BytesIO(png)).convert("RGB"))
    up, origin, right = (_centre(img, c) for c in ((255, 0, 0), (0, 255, 0), (0, 0, 255)))
    assert up[0] < origin[0] - 20, "y = 40 m is drawn below y = 0: the map is upside down"
    assert abs(up[1] - origin[1]) < 5
    assert right[1] > origin[1] + 20 and abs(right[0] - origin[0]) < 5


def test_without_the_flip_rerun_draws_y_down(renderer, tmp_path):
    """The control: the flip that log_static logs is what turns the map (rerun's 2D views
    draw y downwards by themselves), so the test above can fail."""
    png = render(_axes_recording(tmp_path / "plain.rrd", static=False), view="Global map", size=(900, 700))
    img = np.asarray(PIL.open(io.BytesIO(png)).convert("RGB"))
    up, origin = _centre(img, (255, 0, 0)), _centre(img, (0, 255, 0))
    assert up[0] > origin[0] + 20


def test_render_names_the_views_when_asked_for_another(renderer, tmp_path):
    with pytest.raises(ValueError, match=r"no view named 'Map'; the views are \[.*'Global map'"):
        render(_axes_recording(tmp_path / "axes.rrd"), view="Map", timeout=60)


def test_render_refuses_a_missing_file_before_starting_a_viewer(tmp_path):
    with pytest.raises(FileNotFoundError, match="no recording at"):
        render(tmp_path / "none.rrd")


def test_render_error_is_a_runtime_error_and_an_mrslam_error():
    from mrslam.errors import MrslamError

    assert issubclass(RenderError, RuntimeError) and issubclass(RenderError, MrslamError)


def test_the_screenshot_script_writes_a_png_of_one_view(renderer, tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "scripts" / "screenshot.py"
    rrd = _axes_recording(tmp_path / "axes.rrd")
    proc = subprocess.run([sys.executable, str(script), str(rrd), str(tmp_path / "map.png"), "--view", "Global map",
                           "--size", "640x480"], capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    img = PIL.open(tmp_path / "map.png")
    assert img.format == "PNG" and 100 < img.width < 640  # one view: a part of the window
    proc = subprocess.run([sys.executable, str(script), str(rrd), str(tmp_path / "x.png"), "--view", "Map"],
                          capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
    assert proc.returncode == 2 and "no view named 'Map'" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "x.png").exists()


# --- how a failing viewer is reported, with a stand-in viewer (no graphics needed) -------------


def _fake_viewer(tmp_path, monkeypatch, body: str):
    """A stand-in for rerun's viewer binary (``RERUN_CLI_PATH``): a shell script."""
    exe = tmp_path / "fake-rerun"
    exe.write_text("#!/bin/sh\n" + body)
    exe.chmod(0o755)
    monkeypatch.setenv("RERUN_CLI_PATH", str(exe))
    return exe


def _rrd(tmp_path):
    path = tmp_path / "x.rrd"
    path.write_bytes(b"RRF2" + bytes(60))
    return path


def test_a_viewer_panic_is_reported_by_its_panic_line_not_its_startup_noise(tmp_path, monkeypatch):
    _fake_viewer(tmp_path, monkeypatch, "echo 'error: XDG_RUNTIME_DIR is invalid or not set'\n"
                 "echo \"thread 'main' panicked at 'No glyph for x'\"\nexit 101\n")
    with pytest.raises(RenderError, match="the rerun viewer failed: thread 'main' panicked at 'No glyph for x'"):
        render(_rrd(tmp_path), timeout=20)


def test_no_graphics_adapter_says_what_to_install(tmp_path, monkeypatch):
    _fake_viewer(tmp_path, monkeypatch, "echo 'No graphics adapter was found for the enabled graphics backends'\nexit 102\n")
    with pytest.raises(RenderError, match="apt-get install mesa-vulkan-drivers"):
        render(_rrd(tmp_path), timeout=20)


def test_a_killed_viewer_is_named_as_killed(tmp_path, monkeypatch):
    _fake_viewer(tmp_path, monkeypatch, "kill -9 $$\n")
    with pytest.raises(RenderError, match="the rerun viewer was killed by signal 9"):
        render(_rrd(tmp_path), timeout=20)


def test_a_viewer_that_never_answers_times_out_and_is_stopped(tmp_path, monkeypatch):
    import os

    pidfile = tmp_path / "pid"
    _fake_viewer(tmp_path, monkeypatch, f"echo $$ > {pidfile}\nexec sleep 120\n")
    with pytest.raises(RenderError, match="did not answer on port"):
        render(_rrd(tmp_path), timeout=3)
    pid = int(pidfile.read_text())
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # stopped (and reaped) when render gave up


def test_sigterm_to_the_screenshot_script_stops_its_viewer(tmp_path, monkeypatch):
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    pidfile = tmp_path / "pid"
    _fake_viewer(tmp_path, monkeypatch, f"echo $$ > {pidfile}\nexec sleep 120\n")
    script = Path(__file__).resolve().parents[1] / "scripts" / "screenshot.py"
    proc = subprocess.Popen([sys.executable, str(script), str(_rrd(tmp_path)), str(tmp_path / "o.png")],
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    for _ in range(200):
        if pidfile.exists() and pidfile.read_text().strip():
            break
        time.sleep(0.05)
    pid = int(pidfile.read_text())
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=30)
    assert proc.returncode == 128 + signal.SIGTERM
    for _ in range(100):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        pytest.fail(f"the viewer (pid {pid}) outlived the script")


def test_render_refuses_a_file_that_is_no_recording_before_starting_a_viewer(tmp_path):
    path = tmp_path / "notes.rrd"
    path.write_text("hello")
    with pytest.raises(ValueError, match="is not a rerun recording"):
        render(path)
    with pytest.raises(ValueError, match="size must be"):
        render(_rrd(tmp_path), size=(0, 0))


def test_render_refuses_a_corrupt_recording_at_once_by_the_viewers_words(renderer, tmp_path):
    """Such a file starts with RRF, but the viewer never lists it: render waited for its
    whole timeout (120 s by default) and then said only "did not open". It now reads the
    viewer's own reason from its log. A truncated one is the same on rerun 0.41; 0.46
    paints what it can read of it: either way, no waiting for the timeout."""
    import time

    data = _axes_recording(tmp_path / "axes.rrd").read_bytes()
    garbled, truncated = tmp_path / "garbled.rrd", tmp_path / "truncated.rrd"
    garbled.write_bytes(data[:12] + bytes(range(256)) * 8)
    truncated.write_bytes(data[: len(data) // 2])
    t0 = time.monotonic()
    with pytest.raises(ValueError, match=r"render: .*garbled.rrd is not a readable rerun recording \(the viewer: .*Failed"):
        render(garbled, timeout=120)
    assert time.monotonic() - t0 < 60
    t0 = time.monotonic()
    try:
        assert render(truncated, timeout=120).startswith(b"\x89PNG")
    except ValueError as e:
        assert "truncated.rrd is not a readable rerun recording (the viewer: " in str(e)
    assert time.monotonic() - t0 < 60


@pytest.mark.parametrize("on_steps", [True, False], ids=["step timeline", "log_time only"])
def test_the_graph_view_draws_y_up_as_the_map_does(renderer, tmp_path, on_steps):
    """Also for a recording with no ``step`` timeline (not a replay's): render then follows
    its own timeline's latest data (it painted an empty view before)."""
    import dataclasses

    from mrslam.viz.scene import demo_scene

    # three nodes of three robots: robot 4 (red) at (0, 40), robot 3 (green) at the origin,
    # robot 1 (blue) at (40, 0); no edges
    scene = dataclasses.replace(
        demo_scene(), node_ids=["up", "origin", "right"], node_xy=np.array([[0.0, 40.0], [0.0, 0.0], [40.0, 0.0]]),
        node_robot=np.array([4, 3, 1], dtype=np.uint16), node_fused=np.zeros(3, dtype=bool),
        node_labels=["up", "origin", "right"], directed_branches=[], chords=[],
    )
    sinks = open_recording(save=tmp_path / "graph.rrd", name="graph axes")
    if on_steps:
        V.set_step(sinks.recording, step=0, submission=0)  # as the Viewer logs it: on the step timeline
    V.log_graph_view(sinks.recording, scene)
    sinks.recording.disconnect()
    png = render(tmp_path / "graph.rrd", view="Map graph (branches ->, chords -)", size=(900, 700))
    img = np.asarray(PIL.open(io.BytesIO(png)).convert("RGB"))
    up, origin, right = (_centre(img, L.robot_color(r)) for r in (4, 3, 1))
    assert up[0] < origin[0] - 10, "y = 40 m is drawn below y = 0 in the graph view"
    assert right[1] > origin[1] + 10


def test_a_port_taken_before_the_viewer_binds_it_is_retried_then_named(tmp_path, monkeypatch):
    # rerun given a port someone holds does not fail: it streams to that process
    # ("Assuming it's a Rerun Viewer"), and render's client talked to it
    import os

    pids = tmp_path / "pids"
    _fake_viewer(tmp_path, monkeypatch, f"echo $$ >> {pids}\n"
                 "echo 'INFO rerun::commands::entrypoint: A process is already listening at this address. "
                 "Assuming it is a Rerun Viewer.'\nexec sleep 120\n")
    with pytest.raises(RenderError, match="port was taken by another process 3 times in a row"):
        render(_rrd(tmp_path), timeout=60)
    started = [int(p) for p in pids.read_text().split()]
    assert len(started) == 3  # one fresh port per try
    for pid in started:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)  # each stopped (and reaped)


def test_render_gets_another_port_when_its_first_is_taken(renderer, tmp_path, monkeypatch):
    import socket

    import mrslam.viz.render as R

    held = socket.socket()
    held.bind(("127.0.0.1", 0))
    held.listen()
    ports = [held.getsockname()[1]]
    real = R._free_port
    monkeypatch.setattr(R, "_free_port", lambda: ports.pop() if ports else real())
    try:
        png = render(_axes_recording(tmp_path / "axes.rrd"), view="Global map", size=(320, 320))
    finally:
        held.close()
    assert not ports and png.startswith(b"\x89PNG")
