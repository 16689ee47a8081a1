"""The ``mrslam`` command: a thin shell over the Python API.

Each subcommand parses its options, loads a config (:func:`mrslam.load_config`
or :func:`mrslam.default_config`), calls one API function
(:func:`mrslam.replay`, ``MapManager.regional_map``) and presents the result:
a progress bar, a summary table, JSON, a rerun recording. Nothing here does
SLAM; everything the command does, the API does too.

Every error mrslam raises on purpose (:class:`mrslam.errors.MrslamError`), a
missing config file and a bad option become one line on stderr and exit code 2;
so do the data and numeric failures that can still escape the API (a gtsam
``RuntimeError`` such as an indeterminate system, an ``OverflowError``, a
``UnicodeDecodeError``): they come from the input, not from a bug. ``--debug``
shows the traceback instead (with the same exit code). Outputs (``--save``,
``--json``, ``--g2o``) and a ``--connect`` viewer are checked before the replay
starts; ``--set KEY=VALUE`` replaces a config setting.

Examples
--------
>>> main(["replay", "--viewer", "none", "--steps", "1", "--quiet"])  # doctest: +SKIP
0
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import io
import json
import os
import signal
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence, Sized

from . import __version__
from .argtypes import int_at_least, non_negative_float, output_problem
from .errors import ConfigError, DataError, MrslamError, first_paragraph, one_line
from .keys import MapKey
from .staging import StagedFile

__all__ = ["main", "build_parser", "SUMMARY_ROWS"]

PROG = "mrslam"

#: Summary keys in display order, with their labels; keys a replay does not report are skipped.
SUMMARY_ROWS: tuple[tuple[str, str], ...] = (
    ("source", "data"),
    ("maps", "maps"),
    ("robots", "robots"),
    ("steps", "steps"),
    ("fusions_accepted", "fusions accepted (applied)"),
    ("loop_closures", "loop closures"),
    ("chords", "  of which new basis chords"),
    ("fusions_rejected", "fusions rejected"),
    ("fusions_redundant", "fusions redundant"),
    ("pairs_pending", "cross-graph pairs pending"),
    ("graph_fusions", "graph fusions"),
    ("graphs", "graphs left"),
    ("graphs_qr", "  of which solved with QR"),
    ("nodes", "basis nodes"),
    ("cycles", "basis cycles"),
    ("basis_weight", "basis weight [m]"),
    ("map_error_rmse", "map error vs truth, RMSE [m]"),
    ("map_error_max", "map error vs truth, max [m]"),
    ("map_heading_rmse", "heading error vs truth, RMSE [rad]"),
    ("verify_checks", "verify checks"),
    ("verify_mismatches", "verify mismatches"),
    ("verify_identical", "verify: identical cycle sets"),
    ("seconds_local_maps", "time in local mapping [s]"),
    ("seconds_match", "time in matching [s]"),
    ("seconds_basis", "time in basis updates [s]"),
    ("seconds_solve", "time in solves [s]"),
    ("seconds_submit", "time in submit, all phases [s]"),
    ("seconds_verify", "time in verify [s]"),
    ("seconds_viewer", "time in the viewer [s]"),
    ("seconds", "total time [s]"),
)


class UsageError(Exception):
    """A bad command line (exit code 2, one line)."""


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (what, and where to read more), exit code 2."""

    subcommands: dict[str, "_Parser"]  # name -> parser, on the top-level parser (set by build_parser)

    def error(self, message: str):  # noqa: D401 - argparse's signature
        raise UsageError(f"{self.prog}: error: {message} (see '{self.prog} --help')")

    def parse_args(self, args=None, namespace=None):  # type: ignore[override]
        """argparse's, but arguments left over after a subcommand are that subcommand's error
        (``mrslam replay --bogus`` points at ``mrslam replay --help``, not ``mrslam --help``)."""
        argv = list(sys.argv[1:] if args is None else args)
        parsed, extras = self.parse_known_args(argv, namespace)
        if extras:
            command = getattr(parsed, "command", None)
            owner = getattr(self, "subcommands", {}).get(command, self)  # filled by build_parser
            if command in argv and argv.index(extras[0]) < argv.index(command):
                owner = self  # given before the subcommand
            owner.error(f"unrecognized arguments: {' '.join(extras)}")
        return parsed


# --- argument types ------------------------------------------------------------


def _override(text: str) -> tuple[str, Any]:
    from .config import parse_override

    try:
        return parse_override(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix(f"--set {text!r}: ")) from None


def _map_key(text: str) -> MapKey:
    try:
        return MapKey.parse(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


_positive_int = int_at_least(1)
_non_negative_int = int_at_least(0)


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"a port is 1..65535, got {value}")
    return value


def _path(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty file name")
    return text


def build_parser() -> argparse.ArgumentParser:
    """The ``mrslam`` argument parser (subcommands ``replay`` and ``region``).

    Examples
    --------
    >>> args = build_parser().parse_args(["region", "synthetic", "--center", "r1:5", "--hops", "2"])
    >>> args.command, args.config, str(args.center), args.hops
    ('region', 'synthetic', 'r1:5', 2)
    """
    common = _Parser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show tracebacks instead of one-line errors")
    common.add_argument("--quiet", "-q", action="store_true", help="no progress bar, no tables")
    common.add_argument("--set", dest="overrides", action="append", type=_override, default=[], metavar="KEY=VALUE",
                        help="replace a config setting, e.g. --set fusion.confidence=0.95 (repeatable; the value is "
                             "TOML: 3, 0.5, true, [10, 10], or plain text)")

    parser = _Parser(prog=PROG, description="Multi-robot hierarchical SLAM with an incremental minimum cycle basis.")
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks instead of one-line errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    replay = sub.add_parser(
        "replay", parents=[common], help="replay a protocol through the manager, live in rerun",
        description="Replay a multi-robot protocol (default: the built-in six-robot Victoria Park) "
        "through the map manager, showing it live in the rerun viewer.",
    )
    replay.add_argument("config", nargs="?", metavar="CONFIG",
                        help="a config TOML or a built-in name: victoria_park (default), synthetic, synthetic_large")
    replay.add_argument("--viewer", choices=("auto", "spawn", "none"), default="auto",
                        help="spawn a native rerun viewer; auto (default) spawns when one can start here")
    replay.add_argument("--save", type=_path, metavar="FILE.rrd", help="write the recording to an .rrd file (open with: rerun FILE.rrd)")
    replay.add_argument("--connect", metavar="URL", help="send to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy")
    replay.add_argument("--serve", action="store_true", help="host rerun's gRPC server and web viewer; prints the address")
    replay.add_argument("--grpc-port", type=_port, metavar="PORT", help="--serve / spawn: gRPC port (9876)")
    replay.add_argument("--web-port", type=_port, default=None, metavar="PORT", help="--serve: web viewer port (9090)")
    replay.add_argument("--verify", action="store_true", help="check every basis update against the batch algorithm")
    replay.add_argument("--json", type=_path, metavar="FILE", help="write the config, the summary, every step report and the final map as JSON (- for stdout)")
    replay.add_argument("--g2o", type=_path, metavar="FILE.g2o",
                        help="write the final pose graph in g2o's format (VERTEX_SE2 / EDGE_SE2; gtsam.readG2o reads it)")
    replay.add_argument("--steps", type=_positive_int, metavar="N", help="stop after N protocol steps")
    replay.set_defaults(run=_cmd_replay)

    region = sub.add_parser(
        "region", parents=[common], help="solve and print a regional map after a replay",
        description="Replay CONFIG, then solve the regional map around --center from the basis "
        "cycles within --hops and/or --radius metres (both: the nodes within both) and print its poses.",
    )
    region.add_argument("config", nargs="?", metavar="CONFIG",
                        help="a config TOML or a built-in name: victoria_park (default), synthetic, synthetic_large")
    region.add_argument("--center", type=_map_key, required=True, metavar="KEY", help="centre map, e.g. r1:5")
    region.add_argument("--hops", type=_non_negative_int, metavar="N",
                        help="graph hops from the centre (default: the config's, unless --radius is given)")
    region.add_argument("--radius", type=non_negative_float, metavar="M",
                        help="metres from the centre (0: the centre's node); with --hops, nodes within both")
    region.add_argument("--cycle-basis", choices=["minimum", "fundamental", "all"], default="minimum",
                        help="the cycles that constrain the region: the incremental minimum cycle basis (default), "
                             "the fundamental basis of the same tree, or every basis edge among its nodes")
    region.add_argument("--json", type=_path, metavar="FILE", help="write the regional map as JSON (- for stdout)")
    region.add_argument("--save", type=_path, metavar="FILE.rrd", help="write the global and the regional map to an .rrd file")
    region.add_argument("--steps", type=_positive_int, metavar="N", help="replay only the first N protocol steps")
    region.set_defaults(run=_cmd_region)
    parser.subcommands = {"replay": replay, "region": region}
    return parser


# --- presentation -----------------------------------------------------------------


class _Out:
    """Where the command speaks: tables on stdout, progress and notes on stderr."""

    def __init__(self, quiet: bool):
        from rich.console import Console

        self.quiet = quiet
        self.console = Console()
        setattr(self.console, "on_broken_pipe", _on_broken_pipe)  # rich's own exits with 1
        self.err = Console(stderr=True, soft_wrap=True)  # a note stays one line
        # a reader of stderr that went away (2>&1 | head) silences progress and notes; the run and
        # its standard output go on (rich's own handler pointed stdout at /dev/null and exited 1)
        setattr(self.err, "on_broken_pipe", lambda: _detach_stderr(self.err))
        self._said: set[str] = set()

    def note(self, message: str, *, always: bool = False) -> None:
        """Say something once (``always`` even under --quiet)."""
        if message in self._said or (self.quiet and not always):
            return
        self._said.add(message)
        self.err.print(message, markup=False, highlight=False)


def _fmt(value: Any) -> str:
    """A summary value as the table shows it: floats to the millimetre (or millisecond) below
    10,000, to 0.1 up to 1e12 (a basis weight of 22110.5 m read 2.211e+04), then 4 digits."""
    if isinstance(value, float):
        if abs(value) < 1e4:
            return f"{value:.3f}"
        return f"{value:.1f}" if abs(value) < 1e12 else f"{value:.4g}"
    return str(value)


def summary_table(summary: dict, title: str = "replay"):
    """A rich table of a replay summary, in :data:`SUMMARY_ROWS` order, extra keys last."""
    from rich.table import Table
    from rich.text import Text

    table = Table(title=Text(title), show_header=False, title_justify="left")
    table.add_column("what")
    table.add_column("value", justify="right")
    known = {k for k, _ in SUMMARY_ROWS}
    # without --verify nothing was verified: leave its rows out rather than print zeros
    skip = set() if summary.get("verify_checks") else {k for k in summary if "verify" in k}
    for key, label in SUMMARY_ROWS:
        if key in summary and key not in skip:
            table.add_row(Text(label), Text(_fmt(summary[key])))
    for key, value in summary.items():
        if key not in known and isinstance(value, (int, float, str)):
            table.add_row(Text(key.replace("_", " ")), Text(_fmt(value)))
    return table


def _same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Whether two names are one regular file (or would be): devices such as
    /dev/null and FIFOs never count, whatever writes to them."""
    pa, pb = Path(a), Path(b)
    try:
        if any(p.exists() and not p.is_file() for p in (pa, pb)):
            return False
        if pa.exists() and pb.exists():
            return os.path.samefile(pa, pb)
        return pa.resolve() == pb.resolve()
    except (OSError, RuntimeError):  # a symlink loop (RuntimeError before Python 3.13)
        return False


#: The file outputs a command may have (``replay`` has all three, ``region`` the first two).
_OUTPUTS = ("json", "save", "g2o")


def _check_distinct_outputs(args, config=None) -> None:
    """Refuse two outputs (``--json``, ``--save``, ``--g2o``) naming one file, or an output
    that is an input (the config file, the data file it names)."""
    outputs: list[tuple[str, Any]] = [(opt, getattr(args, opt, None)) for opt in _OUTPUTS]
    outputs = [(opt, path) for opt, path in outputs if path]
    for i, (opt_a, path_a) in enumerate(outputs):
        for opt_b, path_b in outputs[i + 1:]:
            if _same_file(path_a, path_b):
                raise MrslamError(f"--{opt_a} {path_a} and --{opt_b} {path_b} are the same file; give two names")
    inputs = _input_files(args, config) if outputs else []
    for opt, path in outputs:
        for what, source in inputs:
            if _same_file(path, source):
                raise MrslamError(f"--{opt} {path} is {what} {source}; it would be overwritten")


def _input_files(args, config=None) -> list[tuple[str, str]]:
    """The files a command reads: the config file (a built-in one too) and the data file
    (gtsam's bundled ``victoria_park.txt`` when the config names none)."""
    from . import config as cfg

    inputs = []
    name = getattr(args, "config", None)
    if name and Path(name).is_file():
        inputs.append(("the config file", str(name)))
    elif (name or "victoria_park") in cfg.DEFAULT_CONFIG_NAMES:
        built_in = Path(str(cfg.default_config_path(name or "victoria_park")))
        if built_in.is_file():
            inputs.append(("the built-in config file", str(built_in)))
    data = getattr(config, "data", None)
    data_path = getattr(data, "path", "")
    if data_path and Path(data_path).is_file():
        inputs.append(("the data file", data_path))
    elif not data_path and getattr(data, "source", None) == "victoria_park":
        from .datasets.victoria import victoria_park_path

        try:
            inputs.append(("gtsam's bundled data file", str(victoria_park_path())))
        except DataError:
            pass  # the replay says so
    return inputs


def _check_writable(args, config=None) -> None:
    """Refuse, before spending a replay on them, outputs that clash
    (:func:`_check_distinct_outputs`) or cannot be written
    (:func:`mrslam.argtypes.output_problem`)."""
    _check_distinct_outputs(args, config)
    for opt in _OUTPUTS:
        path = getattr(args, opt, None)
        problem = path and output_problem(path, f"--{opt}")
        if problem:
            raise MrslamError(problem)


class _StagedSave(StagedFile):
    """An output (``--save``, ``--json``, ``--g2o``) as a :class:`mrslam.staging.StagedFile`:
    a command commits its outputs only once all of them are written, and a failed
    commit is one line naming the option."""

    def __init__(self, save: str | None, option: str = "--save", suffix: str = ".rrd") -> None:
        super().__init__(save, suffix)
        self.option = option

    def commit(self) -> None:
        try:
            super().commit()
        except OSError as exc:
            raise MrslamError(f"cannot write {self.option} {self.final}: {exc.strerror or exc}") from None


def _web_port(args) -> int:
    """``--web-port``, or rerun's 9090 when not given (it is refused without ``--serve``)."""
    port = getattr(args, "web_port", None)
    return 9090 if port is None else int(port)


def _grpc_port(args) -> int:
    """``--grpc-port``, or rerun's 9876 when not given (refused where nothing would listen on it)."""
    port = getattr(args, "grpc_port", None)
    return 9876 if port is None else int(port)


def _check_viewer(args) -> None:
    """Refuse, before the replay, a viewer that cannot work: ``--connect URL`` where nothing
    listens (rerun would only warn and drop the data), an empty URL, and ``--serve`` ports
    that are taken or clash (rerun's gRPC server would only log and serve nothing)."""
    url = getattr(args, "connect", None)
    if getattr(args, "web_port", None) is not None and not getattr(args, "serve", False):
        raise MrslamError(f"--web-port {args.web_port}: only --serve runs a web viewer; add --serve, or leave it out")
    mode = getattr(args, "viewer", "none")
    if (getattr(args, "grpc_port", None) is not None and not getattr(args, "serve", False)
            and (mode == "none" or (mode == "auto" and url is not None))):  # nothing would spawn
        raise MrslamError(
            f"--grpc-port {args.grpc_port}: only --serve or a spawned viewer listens on it "
            f"(here --viewer {mode}{' with --connect' if mode == 'auto' else ''}); leave it out"
        )
    if url is not None and not url.strip():
        raise MrslamError("--connect: an empty URL; expected e.g. rerun+http://127.0.0.1:9876/proxy")
    if getattr(args, "serve", False):
        from .viz.spawn import port_in_use

        web_port = _web_port(args)
        grpc_port = _grpc_port(args)
        ports = {"--grpc-port": grpc_port, "--web-port": web_port}
        if grpc_port == web_port:
            raise MrslamError(f"--serve: --grpc-port and --web-port are both {grpc_port}; give two ports")
        for opt, port in ports.items():
            why = port_in_use(port)
            if why:
                raise MrslamError(f"--serve: cannot listen on {opt} {port}: {why}")
        if getattr(args, "viewer", None) == "spawn":  # the spawned viewer listens on --grpc-port + 1
            spawn_port = grpc_port + 1
            if spawn_port > 65535 or spawn_port == web_port:
                raise MrslamError(
                    f"--serve with --viewer spawn: the viewer needs port {spawn_port} (--grpc-port + 1), "
                    f"{'beyond 65535' if spawn_port > 65535 else 'which is --web-port'}; choose another --grpc-port"
                )
    if url:
        from .viz.spawn import viewer_listening

        ok, why = viewer_listening(url)
        if not ok:
            raise MrslamError(f"--connect {url}: {why}")


#: ``--json -``: the JSON goes to stdout (once the command has succeeded), its tables to stderr.
STDOUT = "-"


def _json_text(data: Any) -> str:
    from .reports import to_jsonable

    return json.dumps(to_jsonable(data), indent=1, allow_nan=False)  # valid JSON, always


def _write_json(path: str, data: Any, shown: str | None = None) -> None:
    """Write ``data`` as JSON to ``path`` (a staged file: errors name ``shown``, the user's path)."""
    try:
        Path(path).write_text(_json_text(data))
    except OSError as exc:
        raise MrslamError(f"cannot write --json {shown or path}: {exc.strerror or exc}") from exc


def _file_outputs(args, out: _Out) -> None:
    """``--json -`` is stdout, not a file: the file checks and staging leave it alone, and the
    command's tables go to stderr so that stdout is the JSON alone. ``--save -`` and ``--g2o -``
    are refused (they wrote a file named ``-``)."""
    for option in ("save", "g2o"):  # a file named "-" was written, where "-" means stdout for --json
        if getattr(args, option, None) == STDOUT:
            raise MrslamError(
                f"--{option} -: only --json writes to standard output; give a file name "
                f"(./- for a file named -)"
            )
    args.json_stdout = getattr(args, "json", None) == STDOUT
    if args.json_stdout:
        args.json = None
        out.console = out.err


# --- shared steps -------------------------------------------------------------------


def _config_origin(path: str | None) -> str:
    """What to call the config in messages: the file, or the built-in name."""
    return path if path is not None else "victoria_park"


def _error_origin(path: str | None, overrides: Sequence[tuple[str, Any]] = ()) -> str:
    """What to call the config in an error found while replaying: as :func:`_config_origin`,
    with the ``--set`` settings when there are any (one of them may be the cause), as the
    config's own load names them (:func:`mrslam.config._with_overrides`).

    Examples
    --------
    >>> _error_origin("my.toml", [("data.path", "vp.txt")])
    "my.toml (with --set data.path='vp.txt')"
    """
    from .config import _with_overrides

    return _with_overrides(_config_origin(path), dict(overrides), "--set")


def _load_config(path: str | None, overrides: Sequence[tuple[str, Any]] = ()):
    """A config file, a built-in name (``victoria_park``, ``synthetic``, ...) or, with none, the
    default; ``overrides`` (``--set``) replace some of its settings."""
    from . import config as cfg

    changes = dict(overrides)
    with cfg._overrides_called("--set", "--set"):  # the messages name the option the user typed
        if path is None:
            return cfg.default_config(overrides=changes)
        return cfg.named_config(path, changes)


def _open_viewer(args, out: _Out, config, save_to: str | None = None, *, regional: bool = True) -> tuple[Any, Any]:
    """(viewer, sinks) for the options given, or (None, None): rerun is imported only here.

    ``save_to`` is where ``--save`` is written (its staging file); notes name ``--save``.
    ``regional``: the viewer solves a regional map (the config's ``[regional] hops``)
    after every fusion; ``region`` turns it off, it logs only the region asked for.
    """
    mode = getattr(args, "viewer", "none")
    save, connect, serve = getattr(args, "save", None), getattr(args, "connect", None), getattr(args, "serve", False)
    # auto: spawn a native viewer unless the user already named one (--connect, --serve)
    want_spawn = mode == "spawn" or (mode == "auto" and not (connect or serve))
    if want_spawn:
        from .viz.spawn import can_spawn

        ok, why = can_spawn()
        if not ok:
            rest = f"recording to {save} only" if save else "running without it (try --save FILE.rrd or --serve)"
            out.note(f"viewer: cannot spawn one here, {why}; {rest}", always=mode == "spawn")
            want_spawn = False
    if not (want_spawn or save or connect or serve):
        return None, None
    from . import viz

    try:
        name = f"mrslam {getattr(args, 'command', 'replay')} {_config_origin(getattr(args, 'config', None))}"
        sinks = viz.open_recording(spawn=want_spawn, save=save_to or save, connect=connect, serve=serve,
                                   grpc_port=_grpc_port(args), web_port=_web_port(args), name=name)
    except Exception as exc:  # a viewer that cannot start must not stop the replay
        if save or connect or serve:
            raise _ViewerError(f"cannot open the viewer: {one_line(exc)}") from exc
        out.note(f"viewer: could not spawn ({exc}); running without it", always=True)
        return None, None
    for note in sinks.notes:
        out.note(note, always=True)
    robots = _config_robots(config)
    hops = getattr(getattr(config, "regional", None), "hops", None) if regional else None
    viewer = viz.Viewer(sinks.recording, robots=robots, regional_hops=hops,
                        warn=lambda m: out.note(m, always=True))
    return viewer, sinks


def _config_robots(config) -> list[int]:
    """Robots the config will run, when it says (their colours are logged once, up front)."""
    from .config import dealt_robots

    count = dealt_robots(getattr(config, "protocol", None))
    if count:
        return list(range(1, count + 1))
    data: Any = getattr(config, "data", None)
    if getattr(data, "source", None) == "synthetic":
        return list(range(1, data.synthetic.robots + 1))
    return []


def _run_replay(config, *, verify: bool, max_steps: int | None, on_step: Callable, progress=None, on_start=None):
    """Call :func:`mrslam.replay` (which stops after ``max_steps`` protocol steps itself)."""
    from . import replay

    return replay(config, verify=verify, on_step=on_step, max_steps=max_steps, progress=progress, on_start=on_start)


def _replay_config(origin: str, run: Callable[[], Any]) -> Any:
    """``run()``; a ConfigError found only while replaying (``[protocol] ...``), or a DataError
    about the file ``[data] path`` names, gets the config's name in front."""
    try:
        return run()
    except (ConfigError, DataError) as exc:
        text = str(exc)
        if text.startswith(origin) or (isinstance(exc, DataError) and not text.startswith("[data] path: ")):
            raise
        raise type(exc)(f"{origin}{' ' if text.startswith('[') else ': '}{text}") from exc


def _replay_with_progress(out: _Out, config, viewer, *, steps: int | None, verify: bool):
    """The replay under a progress bar, feeding the viewer; returns the ReplayResult."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    total = _expected_submissions(config, steps)
    progress = Progress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
        console=out.err, disable=out.quiet or not out.err.is_terminal, transient=False,
    )

    def on_step(report, manager):
        if viewer is not None:
            viewer.on_step(report, manager)
        progress.update(maps, advance=1, description=f"step {report.step + 1:>2}  {report.key}")

    def on_local_map(done, built):
        progress.update(local, completed=done, total=built)
        if total is None:  # no counts in the config: the maps built say how many are submitted
            progress.update(maps, total=_expected_submissions(config, steps, built))

    with progress:
        local = progress.add_task("local maps", total=None)
        maps = progress.add_task("submitting", total=total)
        result = _run_replay(config, verify=verify, max_steps=steps, on_step=on_step, progress=on_local_map,
                             on_start=None if viewer is None else viewer.on_start)  # the ground truth, if any
        progress.update(maps, total=len(result.steps), completed=len(result.steps), description="replayed")
    return result


def _expected_submissions(config, steps: int | None, built: int | None = None) -> int | None:
    """How many maps the protocol submits (for the progress bar), when the config says, or
    once the local maps are ``built``: on the synthetic park every map built is submitted (it
    builds only the maps it keeps: :func:`mrslam.protocol.load_stream`), and Victoria Park
    without counts deals every map to robot 1; else None."""
    counts = tuple(getattr(getattr(config, "protocol", None), "maps_per_robot", ()) or ())
    if counts:
        return int(sum(counts if steps is None else (min(int(c), steps) for c in counts)))
    source = getattr(getattr(config, "data", None), "source", None)
    if built is not None and source == "synthetic":
        return built
    if built is not None and source == "victoria_park":  # no counts: every map to robot 1, one a step
        return built if steps is None else min(built, steps)
    return None


def _summary(result, viewer) -> dict:
    """The replay's summary (per-phase times included), plus the viewer's time and errors."""
    summary = dict(result.summary)
    if viewer is not None:
        summary["seconds_viewer"] = viewer.seconds
        if viewer.errors:
            summary["viewer_errors"] = viewer.errors
    return summary


def _serve_forever(out: _Out, sinks) -> None:
    out.note("replay done; still serving (press Ctrl-C to stop)", always=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass


# --- subcommands ----------------------------------------------------------------------


def _cmd_replay(args, out: _Out) -> int:
    _file_outputs(args, out)
    config = _load_config(args.config, args.overrides)
    _check_writable(args, config)
    _check_viewer(args)
    with (
        _StagedSave(args.save) as staged,
        _StagedSave(args.json, "--json", ".json") as staged_json,
        _StagedSave(args.g2o, "--g2o", ".g2o") as staged_g2o,
    ):
        viewer, sinks = _open_viewer(args, out, config, save_to=staged.path)
        result = _replay_config(
            _error_origin(args.config, args.overrides),
            lambda: _replay_with_progress(out, config, viewer, steps=args.steps, verify=args.verify),
        )
        if viewer is not None:  # finish the .rrd (its footer) before it is moved into place; keep serving
            viewer.close(disconnect=not sinks.serving)
        summary = _summary(result, viewer)
        record = None
        if args.json or args.json_stdout:  # what was run, what it did, and the map it made
            record = {"config": config, "summary": summary, "steps": list(result.steps),
                      "map": result.manager.global_map()}
        if args.json:
            _write_json(staged_json.path or args.json, record, shown=args.json)
        if args.g2o:
            try:
                result.manager.export_g2o(staged_g2o.path or args.g2o)
            except OSError as exc:
                raise MrslamError(f"cannot write --g2o {args.g2o}: {exc.strerror or exc}") from exc
            except ValueError as exc:  # a map the format cannot name (an index of 1,000,000 or more)
                raise MrslamError(f"cannot write --g2o {args.g2o}: {exc}") from exc
        staged.commit()  # all written: only now replace what was there
        staged_json.commit()
        staged_g2o.commit()
    with _writing_stdout():
        if args.json_stdout:
            sys.stdout.write(_json_text(record) + "\n")
            sys.stdout.flush()
        if not out.quiet:
            out.console.print(summary_table(summary, title=f"mrslam replay: {getattr(config, 'name', 'config')}"))
    if args.save:
        out.note(f"recording saved to {args.save} (open it with: rerun {args.save})")
    mismatches = summary.get("verify_mismatches", 0) or 0
    if args.verify and mismatches:
        out.note(f"mrslam replay: verify: {mismatches} basis mismatches against the batch algorithm", always=True)
        return 1
    if sinks is not None and sinks.serving:
        _serve_forever(out, sinks)
    return 0


def regional_table(region, asked=None):
    """A rich table of a regional map's poses (and their standard deviations when known).

    ``asked`` is the key the user gave (default ``region.asked``); when it was fused
    into another node, the title names both. The standard deviations of x and y are
    along the map's axes, as x and y are: gtsam's covariance is along the pose's own
    heading, so it is rotated by theta first (``se2.world_covariance``). They are
    relative to the centre, which the region holds at its global estimate (the
    caption says so).
    """
    import math

    from rich.table import Table
    from rich.text import Text

    from .backend.se2 import world_covariance
    from .reports import to_jsonable

    if asked is None:
        asked = getattr(region, "asked", None)
    title = f"regional map around {region.center}"
    if asked is not None and str(asked) != str(region.center):
        title = f"regional map around {asked} (fused into basis node {region.center})"
    caption = "standard deviations relative to the centre (held at its global estimate)" if region.covariances else None
    table = Table(title=Text(title), title_justify="left", caption=caption, caption_justify="left")
    for col in ("key", "x [m]", "y [m]", "theta [rad]", "sd x [m]", "sd y [m]", "sd theta [rad]"):
        table.add_column(Text(col), justify="left" if col == "key" else "right")
    for key in sorted(region.poses, key=lambda k: (getattr(k, "robot", 0), getattr(k, "index", 0), str(k))):
        x, y, th = to_jsonable(region.poses[key])
        cov = region.covariances.get(key) if region.covariances else None
        world = world_covariance(th, cov) if cov is not None else None
        sds = [f"{math.sqrt(max(float(world[i, i]), 0.0)):.3f}" for i in range(3)] if world is not None else ["", "", ""]
        table.add_row(str(key), f"{x:.3f}", f"{y:.3f}", f"{th:.4f}", *sds)
    return table


def _cmd_region(args, out: _Out) -> int:
    _file_outputs(args, out)
    config = _load_config(args.config, args.overrides)
    _check_writable(args, config)
    robots = _config_robots(config)
    if robots and args.center.robot not in robots:  # known before replaying: say so now
        raise MrslamError(f"--center {args.center}: the config has robots {robots[0]}..{robots[-1]}, no robot {args.center.robot}")
    counts = tuple(config.protocol.maps_per_robot)
    # so is the number of maps, when the config fixes it (the last robot's grows with remainder = "last_robot")
    fixed = len(counts) - 1 if config.protocol.remainder == "last_robot" else len(counts)
    if 1 <= args.center.robot <= fixed:
        robot, count = args.center.robot, int(counts[args.center.robot - 1])
        limit = count if args.steps is None else min(count, args.steps)
        if args.center.index >= limit:
            where = f"in the first {args.steps} protocol steps (--steps)" if limit < count else "in the replay"
            raise MrslamError(
                f"--center {args.center}: not submitted {where}; robot {robot} submits r{robot}:0..r{robot}:{limit - 1} "
                f"([protocol] maps_per_robot gives it {count})"
            )
    result = _replay_config(
        _error_origin(args.config, args.overrides),
        lambda: _replay_with_progress(out, config, None, steps=args.steps, verify=False),
    )
    manager = result.manager
    if args.center not in manager.maps:
        robot = args.center.robot
        count = sum(1 for k in manager.maps if k.robot == robot)
        has = f"robot {robot} submitted r{robot}:0..r{robot}:{count - 1}" if count else f"robot {robot} submitted no map"
        where = f"in the first {args.steps} protocol steps (--steps)" if args.steps is not None else "in the replay"
        raise MrslamError(f"--center {args.center}: not submitted {where}; {has}")
    # neither --hops nor --radius: the manager takes the config's [regional] hops
    region = manager.regional_map(args.center, radius=args.radius, hops=args.hops, cycle_basis=args.cycle_basis)
    from .reports import to_jsonable

    # the region, and what was asked for (the key given, the extent taken) and what was run
    hops = args.hops if args.hops is not None or args.radius is not None else config.regional.hops
    record = {"config": config, "steps": args.steps, "asked": str(args.center), "hops": hops, "radius": args.radius,
              "cycle_basis": args.cycle_basis, **to_jsonable(region)}
    with _StagedSave(args.save) as staged, _StagedSave(args.json, "--json", ".json") as staged_json:
        if args.json:
            _write_json(staged_json.path or args.json, record, shown=args.json)
        if args.save:
            args.viewer = "none"  # region writes a file; it opens no live viewer
            viewer, _ = _open_viewer(args, out, config, save_to=staged.path, regional=False)
            if result.steps:
                viewer.on_step(result.steps[-1], manager)
            viewer.log_regional_map(region)
            viewer.close(disconnect=True)
        staged.commit()  # both written: only now replace what was there
        staged_json.commit()
    with _writing_stdout():
        if args.json_stdout:
            sys.stdout.write(_json_text(record) + "\n")
            sys.stdout.flush()
    if args.save:
        out.note(f"recording saved to {args.save} (open it with: rerun {args.save})")
    if not out.quiet:
        extent = _extent_text(args.radius, args.hops, config.regional.hops)
        with _writing_stdout():
            out.console.print(regional_table(region, asked=args.center))
            out.console.print(
                f"{_count(region.nodes, 'node')}, {_count(region.poses, 'pose')}, {_count(region.landmarks, 'tree')}, "
                f"{_count(region.cycles, 'cycle')} within {extent}"
                f"{'' if args.cycle_basis == 'minimum' else f' ({args.cycle_basis} basis)'}; solved in {region.seconds:.3f} s"
            )
    return 0


def _count(items: Sized, noun: str) -> str:
    """``"1 node"``, ``"3 nodes"``."""
    return f"{len(items)} {noun}{'' if len(items) == 1 else 's'}"


def _extent_text(radius: float | None, hops: int | None, default_hops: int) -> str:
    """How far the region reaches, as the summary line says it: "2 hops", "60 m",
    "1 hop and 60 m" (``regional_map`` keeps the nodes within both)."""
    def hop_text(n: int) -> str:
        return f"{n} hop" if n == 1 else f"{n} hops"

    if radius is None:
        return hop_text(default_hops if hops is None else hops)
    if hops is None:
        return f"{radius:g} m"
    return f"{hop_text(hops)} and {radius:g} m"


# --- entry point ------------------------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``mrslam`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit code.

    0 on success, 1 when ``--verify`` found a mismatch, 2 for a usage, config or
    data error or a standard output that cannot be written (one line on stderr;
    ``--debug`` shows the traceback instead, with the same exit code), 130 after
    Ctrl-C, 143 after SIGTERM (129 after SIGHUP; both unwind as Ctrl-C does, so no
    partial output is left behind), 141 (quietly) when the reader of standard output
    went away (``mrslam replay | head``). A bug's exception propagates.

    Examples
    --------
    >>> main(["replay", "synthetic", "--steps", "0"])
    2
    """
    with _termination_as_interrupt():
        return _main(list(sys.argv[1:] if argv is None else argv))


class _Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived: the command unwinds as after Ctrl-C (staged outputs are
    removed, a submission in progress is undone), then exits 128 + the signal's number."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


@contextlib.contextmanager
def _termination_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise :class:`_Terminated` (their default kills the
    process at once, leaving ``.partial`` files behind). A signal that is ignored (``nohup``)
    stays ignored; off the main thread, where Python cannot set handlers, nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminated(signum: int, frame: Any) -> None:
        raise _Terminated(signum)

    previous = {}
    for name in ("SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        if sig is not None and signal.getsignal(sig) is not signal.SIG_IGN:
            previous[sig] = signal.signal(sig, terminated)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _main(argv: list[str]) -> int:
    debug = "--debug" in argv
    args = None
    try:
        args = build_parser().parse_args(argv)
        debug = debug or getattr(args, "debug", False)
        return args.run(args, _Out(quiet=args.quiet))
    except UsageError as exc:
        print(exc, file=sys.stderr)
        return 2
    except (MrslamError, FileNotFoundError) as exc:
        if debug:
            return _with_traceback(exc, 2)
        what = _input_failure_behind(exc)
        if what is not None:  # e.g. a submission refused because gtsam could not solve it
            _say_input_failure(args, what, exc)
        else:
            print(f"{PROG}: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except (RuntimeError, OverflowError, UnicodeDecodeError) as exc:
        what = _input_failure(exc)
        if what is None:  # a RuntimeError subclass (RecursionError, ...) is a bug: keep its traceback
            raise
        if debug:
            return _with_traceback(exc, 2)
        _say_input_failure(args, what, exc)
        return 2
    except KeyboardInterrupt as exc:
        code = 128 + exc.signum if isinstance(exc, _Terminated) else 130
        if debug:
            return _with_traceback(exc, code)
        if isinstance(exc, _Terminated):
            print(f"{PROG}: terminated ({signal.Signals(exc.signum).name})", file=sys.stderr)
        else:
            print(f"{PROG}: interrupted", file=sys.stderr)
        return code
    except _StdoutFailed as exc:  # standard output full or closed (| head): not an input's fault
        _detach_stdout()
        if isinstance(exc.error, BrokenPipeError):
            return 141  # the reader went away: stop quietly, as a shell tool does (128 + SIGPIPE)
        if debug:
            return _with_traceback(exc.error, 2)
        print(f"{PROG}: error: cannot write to standard output: {one_line(exc.error)}", file=sys.stderr)
        return 2


class _StdoutFailed(Exception):
    """Writing the tables or ``--json -`` to standard output raised ``error`` (an OSError)."""

    def __init__(self, error: OSError):
        super().__init__(str(error))
        self.error = error


@contextlib.contextmanager
def _writing_stdout() -> Iterator[None]:
    """Mark an OSError of the block as standard output's (``main`` says so in one line)."""
    try:
        yield
    except OSError as exc:
        raise _StdoutFailed(exc) from exc


def _on_broken_pipe() -> None:
    raise _StdoutFailed(BrokenPipeError(errno.EPIPE, os.strerror(errno.EPIPE)))


def _detach_stderr(console: Any) -> None:
    """Silence the stderr console and point standard error at the null device (its reader left)."""
    console.quiet = True
    _to_null(sys.stderr)


def _detach_stdout() -> None:
    """Point standard output at the null device, so that the interpreter's last flush of
    what is still buffered does not fail again, with a traceback, at exit."""
    _to_null(sys.stdout)


def _to_null(stream: Any) -> None:
    """Point ``stream``'s file descriptor at the null device (nothing when it has none: captured)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, stream.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
        pass


def _with_traceback(exc: BaseException, code: int) -> int:
    """``--debug``: the traceback on stderr instead of the one line, and the same exit code."""
    traceback.print_exception(exc, file=sys.stderr)
    return code


def _say_input_failure(args, what: str, exc: BaseException) -> None:
    origin = _config_origin(getattr(args, "config", None))
    print(f"{PROG}: error: {origin}: {what}: {first_paragraph(exc)} (--debug shows the traceback)", file=sys.stderr)


def _input_failure(exc: BaseException) -> str | None:
    """What kind of input failure ``exc`` is, or None when it looks like a bug.

    gtsam's C++ exceptions (an indeterminate system, a singular matrix) arrive
    as plain ``RuntimeError``; overflow and undecodable text come from the
    numbers and files given. None of them is an MrslamError because they escape
    from libraries, but all of them are caused by the input.
    """
    if isinstance(exc, UnicodeDecodeError):
        return "a file is not UTF-8 text"
    if isinstance(exc, OverflowError):
        return "numeric overflow (a value out of range?)"
    if type(exc) is RuntimeError:
        return "the solver failed (an ill-posed or ill-conditioned problem?)"
    return None


class _ViewerError(MrslamError):
    """The viewer could not open: said as it is, never as an input failure of the solver."""


def _input_failure_behind(exc: BaseException) -> str | None:
    """:func:`_input_failure` of the library exception an MrslamError was raised from, if any."""
    if isinstance(exc, _ViewerError):
        return None
    seen = set()
    cause = exc.__cause__
    while cause is not None and id(cause) not in seen:
        seen.add(id(cause))
        what = _input_failure(cause)
        if what is not None:
            return what
        cause = cause.__cause__
    return None


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
