"""Pictures of a recording without a display: a headless rerun viewer, screenshotted.

rerun's viewer can run without a window (``rerun --headless``) and answer
screenshot requests from the SDK (``rerun.experimental.ViewerClient``, an
experimental API). :func:`render` starts one, opens a saved recording, moves the
``step`` timeline to the step asked for and returns the picture as PNG bytes, of
the whole viewer or of one view. It needs a graphics adapter: a GPU, or a
software rasterizer such as Mesa's lavapipe (Debian: ``mesa-vulkan-drivers``);
:func:`can_render` tells whether one is there.

Examples
--------
>>> ok, why = can_render()  # False and a reason on a machine with no graphics adapter
>>> ok or bool(why)
True
"""

from __future__ import annotations

import functools
import os
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path

from ..errors import MrslamError
from . import layout as L
from .spawn import rerun_executable

__all__ = ["render", "can_render", "RenderError"]

#: How the graphics stack reports that it has no adapter, and what to do about it.
_NO_ADAPTER_HINT = (
    "no graphics adapter for rerun's headless viewer: it needs a GPU or a software "
    "rasterizer (on Debian and Ubuntu: apt-get install mesa-vulkan-drivers)"
)


class RenderError(MrslamError, RuntimeError):
    """The headless viewer could not start, or did not paint in time (the message says which)."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Headless:
    """A ``rerun --headless`` process in its own process group (killed whole at exit)."""

    def __init__(self, size: tuple[int, int]):
        exe = rerun_executable()
        if exe is None:
            raise RenderError("no rerun executable on PATH or beside this Python (pip install rerun-sdk)")
        self.port = _free_port()
        self.log = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(
            [exe, "--headless", "--port", str(self.port), "--hide-welcome-screen",
             "--window-size", f"{int(size[0])}x{int(size[1])}"],
            stdin=subprocess.DEVNULL, stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True,
        )

    def output(self) -> str:
        self.log.seek(0)
        return self.log.read().decode("utf-8", "replace")

    def failure(self) -> str:
        """Why the process ended: one line, from what it printed."""
        text = self.output()
        if "No graphics adapter" in text or "Failed to get render context" in text:
            return _NO_ADAPTER_HINT
        lines = [ln.strip() for ln in text.splitlines() if "panicked" in ln or "Error" in ln or "error" in ln]
        return (lines[0] if lines else f"rerun --headless exited with code {self.proc.returncode}")[:300]

    def client(self, deadline: float):
        from rerun.experimental import ViewerClient

        while True:
            if self.proc.poll() is not None:
                raise RenderError(self.failure())
            try:
                client = ViewerClient.connect(f"rerun+http://127.0.0.1:{self.port}/proxy")
                client.get_state()
                return client
            except Exception:
                if time.monotonic() > deadline:
                    raise RenderError(f"the headless viewer did not answer on port {self.port} in time") from None
                time.sleep(0.25)

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
                self.proc.wait(timeout=10)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self.log.close()


@functools.lru_cache(maxsize=1)
def can_render() -> tuple[bool, str]:
    """Whether :func:`render` can work here, and if not, why (one line). Cached: the probe
    starts a headless viewer once (a second or two).

    Examples
    --------
    >>> ok, why = can_render()
    >>> isinstance(ok, bool) and isinstance(why, str)
    True
    """
    try:
        viewer = _Headless((64, 64))
    except RenderError as e:
        return False, str(e)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:  # it fails at its first frame when there is no adapter
            if viewer.proc.poll() is not None:
                return False, viewer.failure()
            if "wgpu adapter backend" in viewer.output():
                break
            time.sleep(0.2)
        else:
            return False, "the headless viewer found no graphics adapter in 30 s"
        time.sleep(1.0)  # the first frame, where a missing render context panics
        if viewer.proc.poll() is not None:
            return False, viewer.failure()
        return True, ""
    finally:
        viewer.close()


def render(
    rrd: str | os.PathLike,
    *,
    view: str | None = None,
    step: int | None = None,
    size: tuple[int, int] = (1600, 1000),
    timeout: float = 120.0,
) -> bytes:
    """A PNG picture of a saved recording, as the viewer shows it at one step.

    Parameters
    ----------
    rrd : path
        An ``.rrd`` file (``mrslam replay --save``, :func:`mrslam.viz.open_recording`).
    view : str, optional
        The name of one view to picture (``"Global map"``, ``"Map graph (branches ->,
        chords -)"``, ...: the blueprint's names); default the whole viewer.
    step : int, optional
        Where to put the time cursor on the ``step`` timeline; default its last step.
    size : (int, int)
        The viewer's window in logical points (width, height).
    timeout : float
        Seconds for the whole of it (a software rasterizer paints slowly).

    Returns
    -------
    bytes
        The PNG file's bytes (``Path("map.png").write_bytes(render(...))``).

    Raises
    ------
    FileNotFoundError
        ``rrd`` is not a file.
    ValueError
        No view is named ``view`` (the message lists the names), or the recording has no
        ``step`` timeline although ``step`` was given.
    RenderError
        The headless viewer could not start (no graphics adapter, see :func:`can_render`)
        or did not paint within ``timeout``.

    Examples
    --------
    >>> render("no/such/file.rrd")
    Traceback (most recent call last):
    ...
    FileNotFoundError: render: no recording at no/such/file.rrd
    """
    path = Path(rrd)
    if not path.is_file():
        raise FileNotFoundError(f"render: no recording at {rrd}")
    deadline = time.monotonic() + float(timeout)
    viewer = _Headless(size)
    try:
        client = viewer.client(deadline)
        client.open(str(path.resolve()))
        while True:  # the recording is listed, then its blueprint's views arrive
            state = client.get_state()
            if state.recordings and state.views:
                break
            if time.monotonic() > deadline:
                raise RenderError(f"the headless viewer did not open {rrd} in time")
            time.sleep(0.25)
        view_id = None
        if view is not None:
            views = {v.name: v.view_id for v in state.views}
            if view not in views:
                raise ValueError(f"render: no view named {view!r}; the views are {sorted(views)}")
            view_id = views[view]
        # a large file is still arriving when the recording is listed: wait until the
        # picture stops changing (two equal screenshots in a row)
        last = None
        while True:
            timelines = {t.name: t for t in client.get_state().recordings[0].timelines}
            line = timelines.get(L.STEP_TIMELINE)
            if line is not None:
                client.set_time(L.STEP_TIMELINE, sequence=line.end if step is None else int(step), play_state="paused")
            elif step is not None:
                raise ValueError(f"render: {rrd} has no {L.STEP_TIMELINE!r} timeline to put at step {step}")
            png = client.take_screenshot(view_id)
            if png and png == last:
                return png
            if viewer.proc.poll() is not None:
                raise RenderError(viewer.failure())
            if time.monotonic() > deadline:
                raise RenderError(f"the headless viewer did not settle on a picture of {rrd} in {timeout:g} s")
            last = png
            time.sleep(1.0)
    finally:
        viewer.close()
