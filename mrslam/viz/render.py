"""Pictures of a recording without a display: a headless rerun viewer, screenshotted.

rerun's viewer can run without a window (``rerun --headless``) and answer
screenshot requests from the SDK (``rerun.Viewer``; before rerun-sdk 0.46 the same
client was the experimental ``rerun.experimental.ViewerClient``, deprecated since).
:func:`render` starts one, opens a saved recording, moves the
``step`` timeline to the step asked for and returns the picture as PNG bytes, of
the whole viewer or of one view. It needs a graphics adapter: a GPU, or a
software rasterizer such as Mesa's lavapipe (Debian: ``mesa-vulkan-drivers``);
:func:`can_render` tells whether one is there.

The viewer listens on 127.0.0.1 only, on a free port, in its own process group with
its own temporary folder; it is stopped (and, on Linux, dies with the calling process)
however :func:`render` ends.

Examples
--------
>>> ok, why = can_render()  # False and a reason on a machine with no graphics adapter
>>> ok or bool(why)
True
"""

from __future__ import annotations

import functools
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, TypeVar

from ..errors import MrslamError, one_line
from . import layout as L
from .spawn import rerun_executable

__all__ = ["render", "can_render", "RenderError", "SIZE_LIMITS"]


def viewer_client_class() -> Any:
    """rerun's client of a running viewer: ``rerun.Viewer`` (rerun-sdk 0.46 on), else
    ``rerun.experimental.ViewerClient`` (0.41-0.45; deprecated in 0.46, where importing
    it warns). Same methods: ``connect``, ``open``, ``get_state``, ``set_time``,
    ``take_screenshot``."""
    import rerun

    cls = getattr(rerun, "Viewer", None)
    if cls is None:
        from rerun.experimental import ViewerClient as cls
    return cls


#: How the graphics stack reports that it has no adapter, and what to do about it.
_NO_ADAPTER_HINT = (
    "no graphics adapter for rerun's headless viewer: it needs a GPU or a software "
    "rasterizer (on Debian and Ubuntu: apt-get install mesa-vulkan-drivers)"
)


_T = TypeVar("_T")


class RenderError(MrslamError, RuntimeError):
    """The headless viewer could not start, failed, or did not paint in time (the message says which)."""


#: What rerun prints when the port it was given is already taken (it then streams to it).
_PORT_TAKEN = ("already listening at this address", "Another viewer is already running")
#: Seconds to wait for the viewer to say it listens; tries with a fresh port each.
_BIND_WAIT, _BIND_TRIES = 10.0, 3


class _PortTaken(Exception):
    """The viewer's port was taken before it could bind it (retried with another)."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _viewer_binary() -> str | None:
    """The viewer binary itself, as rerun-sdk's ``rerun`` entry point finds it (that entry
    point is a Python wrapper: it hides the binary's exit status and outlives no signal)."""
    if os.environ.get("RERUN_CLI_PATH"):
        return os.environ["RERUN_CLI_PATH"]
    try:
        import rerun_cli  # type: ignore[import-untyped]  # ships with rerun-sdk, untyped
    except ImportError:
        return rerun_executable()
    folder = Path(rerun_cli.__file__).parent
    suffix = ".exe" if sys.platform.startswith("win") else ""
    for candidate in (folder / "Rerun.app" / "Contents" / "MacOS" / "Rerun", folder / f"rerun{suffix}"):
        if candidate.exists():
            return str(candidate)
    return rerun_executable()


def _die_with_parent() -> None:  # pragma: no cover - runs in the child, before exec
    """Linux: the viewer gets SIGTERM when the process that started it dies (a killed
    ``render`` leaves no viewer behind)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except Exception:
        pass


class _Headless:
    """A ``rerun --headless`` process in its own process group (killed whole at exit)."""

    def __init__(self, size: tuple[int, int]):
        exe = _viewer_binary()
        if exe is None:
            raise RenderError("no rerun viewer executable (pip install rerun-sdk)")
        self.folder = tempfile.TemporaryDirectory(prefix="mrslam-render-")
        self.log = open(Path(self.folder.name) / "viewer.log", "w+b")
        self.port = _free_port()
        # TMPDIR: rerun leaves a rerun-data-* folder there. RUST_LOG: the log is ours alone, and
        # its INFO lines say whether the viewer got its port (whatever the caller's RUST_LOG)
        env = dict(os.environ, TMPDIR=self.folder.name, RUST_LOG="info")
        try:
            self.proc = subprocess.Popen(
                [exe, "--headless", "--bind", "127.0.0.1", "--port", str(self.port), "--hide-welcome-screen",
                 "--window-size", f"{int(size[0])}x{int(size[1])}"],
                stdin=subprocess.DEVNULL, stdout=self.log, stderr=subprocess.STDOUT, env=env,
                start_new_session=True, preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
            )
        except OSError as e:
            self.log.close()
            self.folder.cleanup()
            raise RenderError(f"could not start the rerun viewer {exe}: {one_line(e)}") from e

    def alive(self) -> bool:
        return self.proc.poll() is None

    def output(self) -> str:
        self.log.flush()
        self.log.seek(0)
        return self.log.read().decode("utf-8", "replace")

    def failure(self) -> str:
        """Why the viewer failed: one line, from what it printed (or how it ended)."""
        text = self.output()
        if "No graphics adapter" in text or "Failed to get render context" in text:
            return _NO_ADAPTER_HINT
        lines = [ln.strip() for ln in text.splitlines()]
        panics = [ln for ln in lines if "panicked" in ln]
        errors = [ln for ln in lines if ("error" in ln.lower()) and "XDG_RUNTIME_DIR" not in ln]
        if panics or errors:
            return "the rerun viewer failed: " + (panics or errors)[0][:300]
        code = self.proc.poll()
        if code is None:
            return "the rerun viewer stopped answering"
        how = f"was killed by signal {-code}" if code < 0 else f"exited with code {code}"
        return f"the rerun viewer {how}"

    def bound(self, deadline: float) -> None:
        """Wait until the viewer says it listens on its port. A port taken between
        :func:`_free_port` and the viewer's bind makes rerun stream to whatever holds it
        ("already listening ... Assuming it's a Rerun Viewer") instead of listening:
        :class:`_PortTaken` then, so that no client talks to someone else's process. If
        the viewer says neither (another rerun's wording) within ``_BIND_WAIT`` s, go on."""
        mine = f"127.0.0.1:{self.port}"
        give_up = min(deadline, time.monotonic() + _BIND_WAIT)
        while time.monotonic() < give_up:
            text = self.output()
            if any(m in text for m in _PORT_TAKEN):
                raise _PortTaken(f"port {self.port} was taken before the viewer could listen on it")
            if any("Listening" in ln and mine in ln for ln in text.splitlines()):
                return
            if not self.alive():
                raise RenderError(self.failure())
            time.sleep(0.05)

    def client(self, deadline: float) -> Any:
        ViewerClient = viewer_client_class()
        self.bound(deadline)
        while True:
            if not self.alive():
                raise RenderError(self.failure())
            try:
                client = ViewerClient.connect(f"rerun+http://127.0.0.1:{self.port}/proxy")
                client.get_state()
                return client
            except Exception:
                if time.monotonic() > deadline:
                    raise RenderError(f"the headless viewer did not answer on port {self.port} in time") from None
                time.sleep(0.25)

    def _signal(self, sig: int) -> None:
        if hasattr(os, "killpg"):  # the whole group: the viewer and anything it started
            os.killpg(self.proc.pid, sig)
        elif sig == signal.SIGTERM:  # Windows
            self.proc.terminate()
        else:
            self.proc.kill()

    def close(self) -> None:
        if self.alive():
            try:
                self._signal(signal.SIGTERM)
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._signal(getattr(signal, "SIGKILL", signal.SIGTERM))
                self.proc.wait()
            except ProcessLookupError:
                pass
        self.log.close()
        self.folder.cleanup()


@functools.lru_cache(maxsize=1)
def can_render() -> tuple[bool, str]:
    """Whether :func:`render` can work here, and if not, why (one line). Cached: the probe
    starts a headless viewer once and takes a small screenshot of it (a few seconds).

    Examples
    --------
    >>> ok, why = can_render()
    >>> isinstance(ok, bool) and isinstance(why, str)
    True
    """
    def probe(viewer: _Headless) -> tuple[bool, str]:
        try:
            client = viewer.client(time.monotonic() + 60)
            if client.take_screenshot(max_size=16):
                return True, ""
            return False, "the headless viewer returned an empty screenshot"
        except _PortTaken:
            raise
        except Exception as e:
            return False, viewer.failure() if not viewer.alive() else one_line(e)

    try:
        return _on_a_viewer((64, 64), probe)
    except (RenderError, _PortTaken) as e:
        return False, str(e)


def _on_a_viewer(size: tuple[int, int], work: Callable[[_Headless], _T]) -> _T:
    """``work`` on a fresh headless viewer, stopped afterwards; again on a fresh viewer (and
    port) when its port was taken, up to ``_BIND_TRIES`` times (then :class:`_PortTaken`)."""
    for attempt in range(1, _BIND_TRIES + 1):
        viewer = _Headless(size)
        try:
            return work(viewer)
        except _PortTaken:
            if attempt == _BIND_TRIES:
                raise
        finally:
            viewer.close()
    raise AssertionError("unreachable: the last attempt returns or raises")


#: The viewer's window, each side in logical points (``size=``; ``scripts/screenshot.py --size``).
SIZE_LIMITS = (64, 8192)


def _timelines(state: Any) -> dict[str, Any]:
    """The active recording's timelines by name, from one read of the viewer's state."""
    return {t.name: t for t in state.recordings[0].timelines} if state.recordings else {}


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
        Where to put the time cursor on the ``step`` timeline; default its last step. A
        recording with no ``step`` timeline (not a replay's) is shown at the latest data of
        its first timeline.
    size : (int, int)
        The viewer's window in logical points (width, height), each 64 to 8192.
    timeout : float
        Seconds for the whole of it (a software rasterizer paints slowly). rerun gives
        one screenshot at most 15 s, whatever this says: a frame that takes longer to
        paint fails.

    Returns
    -------
    bytes
        The PNG file's bytes (``Path("map.png").write_bytes(render(...))``).

    Raises
    ------
    FileNotFoundError
        ``rrd`` is not a file.
    ValueError
        ``rrd`` is not a rerun recording, or the viewer could not load it (truncated,
        corrupt: the message has the viewer's words); no view is named ``view`` (the
        message lists the names); ``step`` is outside the recording's ``step`` timeline,
        or it has none; ``size`` out of range.
    RenderError
        The headless viewer could not start (no graphics adapter, see :func:`can_render`),
        failed (the message has its own words), or did not paint within ``timeout``.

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
    with open(path, "rb") as f:
        if f.read(3) != b"RRF":
            raise ValueError(f"render: {rrd} is not a rerun recording (an .rrd file starts with RRF)")
    lo, hi = SIZE_LIMITS
    if len(size) != 2 or not all(lo <= int(v) <= hi for v in size):
        raise ValueError(f"render: size must be (width, height), each {lo} to {hi}, got {size!r}")
    deadline = time.monotonic() + float(timeout)

    def paint(viewer: _Headless) -> bytes:
        try:
            return _render(viewer, path, view, step, deadline, float(timeout))
        except (_PortTaken, RenderError, ValueError):
            raise
        except Exception as e:  # the viewer's client: a connection lost, a deadline of its own
            raise RenderError(f"render {rrd}: {viewer.failure() if not viewer.alive() else one_line(e)}") from e

    try:
        return _on_a_viewer(size, paint)
    except _PortTaken as e:
        raise RenderError(
            f"render {rrd}: the headless viewer's port was taken by another process "
            f"{_BIND_TRIES} times in a row (last: {e})"
        ) from None


_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_LOG_LINE = re.compile(r"^\S+Z\s+(?:ERROR|WARN|INFO|DEBUG|TRACE)\s")


def _load_failure(log: str, path: Path) -> str | None:
    r"""The viewer's reason, on one line, for failing to load ``path``, from its log: an
    ERROR entry that names the file ("Failed to load file ...", and on the lines after
    it "File path: <path>: <why>"); None where there is none.

    Examples
    --------
    >>> from pathlib import Path
    >>> log = ('2026-12-15T07:13:53Z ERROR re_viewer::app::add_data_source: Failed to load file: bad\n'
    ...        'File path: /r/x.rrd: Failed to decode frame: exceeds file size (9)\n'
    ...        'File path: /r/x.rrd\n')
    >>> _load_failure(log, Path("/r/x.rrd"))
    'Failed to load file: bad: Failed to decode frame: exceeds file size (9)'
    >>> _load_failure(log, Path("/r/y.rrd")) is None
    True
    """
    name = str(path)
    lines = _ANSI.sub("", log).splitlines()
    for i, line in enumerate(lines):
        if " ERROR " not in line or "Failed to load" not in line:
            continue
        entry = [line.split(" ERROR ", 1)[1].split(": ", 1)[-1].strip()]
        named = name in line
        for more in lines[i + 1:]:
            if _LOG_LINE.match(more):
                break
            more = more.strip()
            if more.startswith(f"File path: {name}"):
                named = True
                more = more[len(f"File path: {name}"):].lstrip(": ").strip()
            if more:
                entry.append(more)
        if named:
            return ": ".join(entry)[:400]
    return None


def _render(viewer: _Headless, path: Path, view: str | None, step: int | None, deadline: float, timeout: float) -> bytes:
    client = viewer.client(deadline)
    client.open(str(path.resolve()))
    while True:  # listed, its blueprint's views arrived, nothing left loading
        state = client.get_state()
        if state.recordings and state.views and not state.loading:
            break
        if not state.recordings:  # a truncated or corrupt file is never listed: the viewer says why
            why = _load_failure(viewer.output(), path.resolve())
            if why is not None:
                raise ValueError(f"render: {path} is not a readable rerun recording (the viewer: {why})")
        if not viewer.alive():
            raise RenderError(viewer.failure())
        if time.monotonic() > deadline:
            raise RenderError(f"the headless viewer did not open {path} in {timeout:g} s")
        time.sleep(0.25)
    names = sorted(v.name for v in state.views)
    if view is not None and view not in names:
        raise ValueError(f"render: no view named {view!r}; the views are {names}")
    line = _timelines(state).get(L.STEP_TIMELINE)
    if step is not None:
        if line is None:
            raise ValueError(f"render: {path} has no {L.STEP_TIMELINE!r} timeline to put at step {step}")
        if not line.start <= int(step) <= line.end:
            raise ValueError(f"render: step {step} is outside {path}'s steps {line.start}..{line.end}")
    # a large file can still be arriving (the viewer's loading list can be empty by then):
    # wait until the picture stops changing, three equal screenshots in a row, a second
    # apart; a view that is listed but not painted yet is not found at first
    last: bytes | None = None
    same = 0
    problem = ""
    while True:
        state = client.get_state()  # once a pass: the timelines grow while the file arrives
        timelines = _timelines(state)
        line = timelines.get(L.STEP_TIMELINE)
        if line is not None:
            client.set_time(L.STEP_TIMELINE, sequence=line.end if step is None else int(step), play_state="paused")
        elif timelines:  # not an mrslam replay: its latest data on its own first timeline (log_time)
            client.set_time(next(iter(timelines)), play_state="following")
        view_id = None
        if view is not None:
            view_id = next((v.view_id for v in state.views if v.name == view), None)
        try:
            png = client.take_screenshot(view_id) if view is None or view_id is not None else b""
        except Exception as e:
            if not viewer.alive():
                raise
            png, problem = b"", one_line(e)
        same = same + 1 if png and png == last else 0
        if same == 2:
            return png
        if not viewer.alive():
            raise RenderError(viewer.failure())
        if time.monotonic() > deadline:
            why = f" (last: {problem})" if problem else ""
            raise RenderError(f"the headless viewer did not settle on a picture of {path} in {timeout:g} s{why}")
        last = png or None
        time.sleep(1.0)
