"""Can a native rerun viewer start here, is one listening at a URL? Answered without importing rerun."""

from __future__ import annotations

import os
import shutil
import socket
import sys
from pathlib import Path
from urllib.parse import urlsplit

__all__ = ["can_spawn", "port_in_use", "rerun_executable", "viewer_listening", "x_display_problem"]


def rerun_executable() -> str | None:
    """The ``rerun`` viewer executable: on PATH, or beside this Python (an unactivated venv).

    None when there is neither (then :func:`can_spawn` says why).

    Examples
    --------
    >>> from pathlib import Path
    >>> exe = rerun_executable()
    >>> exe is None or Path(exe).name == "rerun"
    True
    """
    found = shutil.which("rerun")
    if found:
        return found
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.exists() else None


def can_spawn() -> tuple[bool, str]:
    """Whether a native viewer can start here, and if not, why (one short phrase).

    Examples
    --------
    >>> ok, why = can_spawn()
    >>> ok or bool(why)
    True
    """
    if sys.platform.startswith("linux"):
        display, wayland = os.environ.get("DISPLAY"), os.environ.get("WAYLAND_DISPLAY")
        if not (display or wayland):
            return False, "no display (DISPLAY and WAYLAND_DISPLAY are unset)"
        if display and not wayland:
            why = x_display_problem(display)
            if why:
                return False, why
    if rerun_executable() is None:
        return False, "the rerun viewer executable is not on PATH"
    return True, ""


#: The HTTP/2 client preface and an empty SETTINGS frame: a gRPC server (rerun's viewers and
#: ``--serve``) answers with its own SETTINGS frame, a web server, a silent listener do not.
_H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
_H2_SETTINGS = 4  # frame type, the fourth byte of a frame header


def x_display_problem(display: str, timeout: float = 0.5) -> str | None:
    """Why no X server answers at ``display`` (e.g. ``":0"``, ``"localhost:10.0"``), or None if one does.

    A stale ``DISPLAY`` (an ended SSH session's forwarding, a stopped Xvfb) made a
    spawned viewer fail after some 17 s of rerun's retries and log lines. A local
    display ``:N`` is the socket ``/tmp/.X11-unix/XN`` (or Linux's abstract socket of
    that name), ``host:N`` is TCP port 6000 + N; a connection is all this asks.

    Examples
    --------
    >>> x_display_problem("not a display")
    "DISPLAY='not a display' is not an X display (expected e.g. :0 or localhost:10.0)"
    """
    host, sep, rest = display.rpartition(":")
    number = rest.split(".", 1)[0]
    if not sep or not number.isdigit() or not number.isascii():
        return f"DISPLAY={display!r} is not an X display (expected e.g. :0 or localhost:10.0)"
    protocol = ""
    if "/" in host and not host.startswith("/"):  # protocol/host:N, e.g. tcp/localhost:0, unix/:0
        protocol, _, host = host.partition("/")
    if host in ("", "unix") or protocol == "unix":
        path = f"/tmp/.X11-unix/X{int(number)}"
        for address in (path, "\0" + path):  # the file, then the abstract socket
            with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
                s.settimeout(timeout)
                try:
                    s.connect(address)
                    return None
                except OSError:
                    continue
        return f"the display DISPLAY={display!r} does not answer (no X server at {path})"
    if host.startswith("/"):  # a launchd-style socket path (macOS): trust it
        return None
    port = 6000 + int(number)
    if port > 65535:  # display 59536 and up has no TCP port (the socket call wrapped or overflowed)
        return f"DISPLAY={display!r} is not an X display (display {int(number)} has no TCP port: 6000 + N > 65535)"
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return None
    except OSError as exc:
        return f"the display DISPLAY={display!r} does not answer (no X server at {host}:{port}: {exc.strerror or exc})"


def viewer_listening(url: str, timeout: float = 1.0) -> tuple[bool, str]:
    """Whether a gRPC server (a rerun viewer) answers at a viewer URL's host and port, and if not, why.

    rerun's gRPC sink does not fail when nothing listens: it warns on stderr
    and drops the data; and when something that is not a gRPC server accepts
    the connection (a web viewer's port, another service), rerun waits for it
    forever at ``disconnect`` and at interpreter exit. This asks first: the
    port must accept a TCP connection and, for ``rerun+http`` (and ``http``)
    URLs, answer the HTTP/2 preface with a SETTINGS frame, as every gRPC
    server does. A TLS URL (``rerun+https``, and ``rerun``, which rerun reads
    as ``rerun+https``) is only checked for TCP. It cannot tell a rerun
    viewer from another gRPC server.

    Parameters
    ----------
    url : str
        A viewer's gRPC URL, e.g. ``rerun+http://127.0.0.1:9876/proxy`` (no port:
        443 for https, 80 for http, rerun's 9876 otherwise).
    timeout : float
        Seconds to wait for the connection, and again for the answer.

    Examples
    --------
    >>> viewer_listening("not a url")
    (False, 'not a viewer URL; expected e.g. rerun+http://127.0.0.1:9876/proxy')
    """
    try:
        parts = urlsplit(url)
        scheme = parts.scheme.removeprefix("rerun+")
        host, port = parts.hostname, parts.port
    except ValueError as exc:  # a port that is not a number or out of range
        return False, f"not a viewer URL ({exc})"
    if not host or scheme not in ("http", "https", "rerun"):
        return False, "not a viewer URL; expected e.g. rerun+http://127.0.0.1:9876/proxy"
    if port == 0:  # port 0 means "any" to a server; no viewer listens there (it probed 80)
        return False, "not a viewer URL (port 0); expected e.g. rerun+http://127.0.0.1:9876/proxy"
    if port is None:
        port = {"https": 443, "http": 80}.get(scheme, 9876)
    try:
        conn = socket.create_connection((host, port), timeout=timeout)
    except socket.timeout:
        return False, f"no viewer at {host}:{port} (no answer within {timeout:g} s)"
    except OSError as exc:
        return False, f"no viewer at {host}:{port} ({exc.strerror or exc})"
    if scheme in ("https", "rerun"):  # TLS (rerun:// is rerun's alias of rerun+https://): TCP is all we ask
        conn.close()
        return True, ""
    answer = b""
    with conn:
        try:
            conn.sendall(_H2_PREFACE)
            while len(answer) < 9:  # one frame header
                chunk = conn.recv(9 - len(answer))
                if not chunk:
                    break
                answer += chunk
        except socket.timeout:
            what = f"gives no gRPC answer within {timeout:g} s"
        except ConnectionError:  # reset, broken pipe: it hung up on the preface
            what = "closed the connection without a gRPC answer"
        except OSError as exc:
            what = f"failed ({exc.strerror or exc})"
        else:
            if len(answer) == 9 and answer[3] == _H2_SETTINGS:
                return True, ""
            what = f"answered {answer!r}, not gRPC" if answer else "closed the connection without a gRPC answer"
    return False, (
        f"{host}:{port} accepts connections but {what}: not a rerun viewer's gRPC port (a web viewer's is not one)"
    )


def port_in_use(port: int) -> str | None:
    """Why a server cannot listen on TCP ``port`` (all interfaces, as rerun's servers do), or None.

    rerun's gRPC server sink only logs an error when its port is taken and
    then serves nothing; this asks first (the port is free again on return).

    Examples
    --------
    >>> import socket
    >>> with socket.socket() as s:
    ...     s.bind(("0.0.0.0", 0)); s.listen(1)
    ...     port_in_use(s.getsockname()[1]) is not None
    True
    """
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a port in TIME_WAIT is usable
        try:
            s.bind(("0.0.0.0", int(port)))
        except OSError as exc:
            return exc.strerror or str(exc)
    return None
