"""The viewer bridge: recordings, sinks, and a per-step hook for the manager.

:func:`open_recording` makes a :class:`rerun.RecordingStream` with the sinks
the CLI asked for (a spawned native viewer, a running viewer, rerun's gRPC
server with the web viewer, an ``.rrd`` file). :class:`Viewer` is the
``on_step(report, manager)`` hook that :func:`mrslam.replay` calls after every
submitted map; it reads the manager through :mod:`mrslam.viz.scene`, logs
through :mod:`mrslam.viz.log`, and never lets a logging failure reach the
solver.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping

import numpy as np
import rerun as rr

from . import layout as L
from . import log as V
from ..checks import is_integer, robot_numbers, shown
from ..reports import GlobalMap, RegionalMap, StepReport
from .scene import RegionScene, build_region_scene, build_scene, truth_overlay
from .spawn import can_spawn, rerun_executable

if TYPE_CHECKING:  # for annotations only: the manager (and gtsam) are the caller's
    from ..manager import MapManager

__all__ = ["Viewer", "Sinks", "open_recording", "can_spawn", "DEFAULT_GRPC_PORT", "DEFAULT_WEB_PORT"]

DEFAULT_GRPC_PORT = 9876
DEFAULT_WEB_PORT = 9090


@dataclass
class Sinks:
    """Where a recording goes, and what the user should be told about it.

    Examples
    --------
    >>> import rerun as rr
    >>> import tempfile, pathlib
    >>> tmp = tempfile.TemporaryDirectory()
    >>> sinks = open_recording(save=f"{tmp.name}/replay.rrd")
    >>> sinks.notes, sinks.serving  # nothing to tell the user; no web viewer
    ([], None)
    >>> sinks.recording.log("world/x", rr.Points2D([[0.0, 0.0]]))
    >>> sinks.recording.disconnect(); pathlib.Path(tmp.name, "replay.rrd").stat().st_size > 0
    True
    >>> tmp.cleanup()
    """

    recording: rr.RecordingStream
    notes: list[str] = field(default_factory=list)
    serving: str | None = None  # the web viewer's address when serving


def open_recording(
    *,
    spawn: bool = False,
    save: str | os.PathLike | None = None,
    connect: str | None = None,
    serve: bool = False,
    grpc_port: int = DEFAULT_GRPC_PORT,
    web_port: int = DEFAULT_WEB_PORT,
    application_id: str = "mrslam",
    name: str | None = None,
) -> Sinks:
    """A recording stream sending to every requested sink, with :func:`layout.blueprint` as default.

    Parameters
    ----------
    spawn : bool
        Start a native viewer (the caller checks :func:`can_spawn` first).
    save : path, optional
        Also write an ``.rrd`` file (open it later with ``rerun FILE.rrd``).
    connect : str, optional
        A running viewer's gRPC URL, e.g. ``rerun+http://127.0.0.1:9876/proxy``.
    serve : bool
        Host rerun's gRPC server and the web viewer; ``Sinks.serving`` is the address to open.
    name : str, optional
        The recording's name, shown in the viewer's list of recordings (the ``mrslam``
        command names it after itself and the config, e.g. ``mrslam replay victoria_park``).

    Examples
    --------
    >>> import rerun as rr
    >>> sinks = open_recording()  # no sink: logging goes nowhere (and costs next to nothing)
    >>> sinks.recording.log("world/x", rr.Points2D([[0, 0]]))
    """
    if save is not None and not isinstance(save, (str, os.PathLike)):
        # str() made b"/x" a file named "b'/x'" and 123 one named "123"
        raise TypeError(f"open_recording: save must be a path (str or os.PathLike), got {shown(save)}")
    rec = rr.RecordingStream(application_id)
    out = Sinks(rec)
    sinks: list[Any] = []  # rr.FileSink, rr.GrpcSink, rr.GrpcServerSink
    if save is not None:
        sinks.append(rr.FileSink(os.fspath(save)))
    if connect:
        sinks.append(rr.GrpcSink(connect))
    if serve:
        sinks.append(rr.GrpcServerSink(port=grpc_port))
        grpc_url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
        rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=grpc_url)
        out.serving = f"http://127.0.0.1:{web_port}/?url={grpc_url}"
        out.notes.append(f"serving: open {out.serving} in a browser, or run: rerun {grpc_url}")
    if spawn:
        port = grpc_port + 1 if serve else grpc_port
        rr.spawn(port=port, connect=False, executable_path=rerun_executable(), recording=rec)
        sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"))
    if sinks:
        rec.set_sinks(*sinks, default_blueprint=L.blueprint())
    if name is not None:
        rec.send_recording_name(str(name))
    return out


#: Position changes below this (metres) are invisible in the viewer and are not re-logged.
RESOLUTION = 0.05


def _fingerprint(*arrays) -> int:
    parts = []
    for a in arrays:
        a = np.asarray(a)
        if a.dtype.kind == "f":
            a = np.round(a / RESOLUTION).astype(np.int64)
        parts.append((a.shape, a.dtype.str, a.tobytes()))
    return hash(tuple(parts))


class Viewer:
    """Per-step bridge from the manager to a rerun recording.

    Parameters
    ----------
    recording : rerun.RecordingStream
        Where to log (see :func:`open_recording`; tests pass their own). The
        viewer logs to it but does not own it: its sinks stay open until
        ``close(disconnect=True)``, ``recording.disconnect()`` or interpreter exit.
    robots : iterable of int, optional
        Robots known in advance, each an ``int`` >= 1 (their colours are logged
        once, as static).
    regional_hops : int, optional
        After a step with an accepted fusion, solve the regional map this many
        hops (an ``int`` >= 0, not a bool) around the fused node and highlight
        it; ``None`` (default) to skip. The solve does not change the manager
        (see Notes).
    warn : callable, optional
        Where the single logging-failure message goes (default: stderr).
    truth : mapping, optional
        Ground truth of the map references (key -> true pose, one world frame; a
        synthetic park's ``stream.truth``): drawn over the map, fitted to each graph
        (:func:`~mrslam.viz.scene.truth_overlay`), with a red segment from each
        estimate to its true place. :meth:`on_start` takes it from a replay's stream.

    Raises
    ------
    TypeError
        ``recording`` is not a :class:`rerun.RecordingStream`, ``robots`` is not
        an iterable of ints, ``regional_hops`` is neither ``None`` nor an int,
        ``warn`` is neither ``None`` nor callable, or ``truth`` is neither ``None``
        nor a mapping (named in the message).
    ValueError
        A robot is below 1, ``regional_hops`` is negative or a ``truth`` pose is not
        three finite numbers (the key named). Nothing is logged then.

    Notes
    -----
    Per step the bridge reads the manager once (poses, ``manager.basis``;
    the trees of ``manager.global_map()`` once per protocol step, after
    every fusion and at every submission without a protocol step, see
    ``_global_map``) and logs only the entities whose content changed by
    more than :data:`RESOLUTION` since the last step.
    Every exception raised while logging is caught: the first is reported
    through ``warn``, later ones only counted (``errors``).

    Attaching a viewer never changes what the manager computes. The regional
    map after a fusion is solved with ``manager.regional_map(center,
    hops=regional_hops, covariances=False, cache=False)``, outside the
    manager's regional-map cache (a cached solve would make a later
    ``regional_map`` call of the user incremental, and its poses differ from a
    fresh solve's by up to about a centimetre: 11.7 mm over the Victoria Park
    replay).

    Examples
    --------
    >>> import rerun as rr
    >>> viewer = Viewer(rr.RecordingStream("mrslam_doc"), robots=[1, 2])
    >>> viewer.errors
    0
    >>> Viewer(rr.RecordingStream("mrslam_doc"), regional_hops=1.5)
    Traceback (most recent call last):
    ...
    TypeError: Viewer: regional_hops must be None or an int >= 0, got 1.5 (float)
    """

    def __init__(
        self,
        recording: rr.RecordingStream,
        *,
        robots: Iterable[int] = (),
        regional_hops: int | None = None,
        warn: Callable[[str], None] | None = None,
        truth: Mapping[Any, Any] | None = None,
    ) -> None:
        if not isinstance(recording, rr.RecordingStream):
            raise TypeError(f"Viewer: recording must be a rerun.RecordingStream, got {shown(recording)}")
        robots = set(robot_numbers(robots, "Viewer"))
        if regional_hops is not None and not is_integer(regional_hops):
            raise TypeError(f"Viewer: regional_hops must be None or an int >= 0, got {shown(regional_hops)}")
        if regional_hops is not None and regional_hops < 0:
            raise ValueError(f"Viewer: regional_hops must be None or an int >= 0, got {regional_hops!r}")
        if warn is not None and not callable(warn):
            raise TypeError(f"Viewer: warn must be None or a callable taking one str, got {shown(warn)}")
        self.truth: Mapping[Any, Any] | None = _checked_truth(truth, "Viewer")
        self.recording = recording
        self.regional_hops = None if regional_hops is None else int(regional_hops)
        self.errors = 0
        self.seconds = 0.0
        self._warn = warn or (lambda msg: print(msg, file=sys.stderr))
        self._robots: set[int] = robots
        self._last: dict[str, int] = {}
        self._trees: GlobalMap | None = None  # the last GlobalMap read in full (its trees are reused between refreshes)
        self._tree_step: int | None = None
        self._stale: tuple[Any, Any] | None = None  # (report, manager) whose trees were not refreshed yet
        self._closed = False  # close(disconnect=True) was called: nothing reaches the sinks any more
        self._guard(lambda: V.log_static(self.recording, self._robots), "static data")

    # -- the hook -------------------------------------------------------------
    def on_step(self, report: StepReport, manager: MapManager) -> None:
        """Log one submitted map's effect (a :class:`mrslam.reports.StepReport`). Never raises.

        Whatever goes wrong, a report that is not a step report included, is
        counted in ``errors`` and only the first failure is reported (``warn``).
        """
        self._guard(lambda: self._log_step(report, manager), lambda: _step_name(report))

    __call__ = on_step

    def on_start(self, stream: Any) -> None:
        """Take the ground truth of a replay's local maps (``stream.truth``, the synthetic
        parks' true reference poses; Victoria Park has none) to draw it over the map.

        Pass it as :func:`mrslam.replay`'s ``on_start``, as ``mrslam replay`` does::

            mrslam.replay(config, on_step=viewer.on_step, on_start=viewer.on_start)

        Raises ``TypeError`` or ``ValueError`` for a truth that is not a mapping of map keys
        to finite poses (before the replay's first submission); a stream without truth
        clears the viewer's.
        """
        self.truth = _checked_truth(getattr(stream, "truth", None), "Viewer.on_start")

    def log_regional_map(self, region: RegionalMap | RegionScene) -> None:
        """Highlight a :class:`mrslam.reports.RegionalMap` (or a ready :class:`~mrslam.viz.scene.RegionScene`).

        Never raises for a logging failure (counted in ``errors``, the first
        reported through ``warn``); a ``region`` of another type is the
        caller's mistake, a TypeError, and nothing is logged or counted.
        """
        V._check_region(region, "Viewer.log_regional_map")
        self._guard(lambda: V.log_regional_map(self.recording, region), "regional map")

    def close(self, *, disconnect: bool = False) -> None:
        """Bring the map up to date with the last step (every robot, the trees), then flush.

        Never raises for a logging failure (a ``disconnect`` that is not a bool
        is a TypeError). After ``close(disconnect=True)`` nothing more reaches
        the sinks: a later ``on_step`` or ``log_regional_map`` is dropped and
        counted in ``errors`` (the first is reported through ``warn``).

        Parameters
        ----------
        disconnect : bool
            Also call ``recording.disconnect()``: an ``.rrd`` file sink gets its
            footer and is closed (readable with ``rerun.chunk.RrdReader(path).store()``
            right away), gRPC connections and a served gRPC server are closed.
            Leave it ``False`` to keep serving or logging to the same recording.

        Notes
        -----
        Without ``disconnect`` the flush blocks until everything logged so far
        has reached the sinks (an ``.rrd`` file holds every chunk), but the
        recording and its sinks stay open: rerun writes the file's footer only
        at ``recording.disconnect()`` or at interpreter exit, and until then
        ``RrdReader(path).store()`` refuses the file ("Legacy RRD without
        footer"; ``RrdReader(path).stream()`` and ``rerun rrd print`` read it).
        """
        if not isinstance(disconnect, (bool, np.bool_)):
            raise TypeError(f"Viewer.close: disconnect must be True or False, got {shown(disconnect)}")
        if self._closed:
            return
        if self._stale is not None:
            report, manager = self._stale
            self._guard(lambda: self._log_final(report, manager), "the last step's map")
        self._guard(self.recording.flush, "flush")
        if disconnect:
            self._guard(self.recording.disconnect, "disconnect")
            self._closed = True

    # -- internals ------------------------------------------------------------
    def _guard(self, fn: Callable[[], None], what: str | Callable[[], str]) -> None:
        t0 = time.perf_counter()
        try:
            if self._closed:
                raise RuntimeError("the viewer was closed with close(disconnect=True): dropped")
            fn()
        except Exception as exc:  # the viewer must never stop the solver
            self.errors += 1
            if self.errors == 1:
                name = what() if callable(what) else what
                self._warn(f"viewer: logging {name} failed ({type(exc).__name__}: {exc}); the replay goes on")
        finally:
            self.seconds += time.perf_counter() - t0

    def _changed(self, path: str, *arrays) -> bool:
        fp = _fingerprint(*arrays)
        if self._last.get(path) == fp:
            return False
        self._last[path] = fp
        return True

    @staticmethod
    def _members(manager, graph) -> dict:
        """Node -> the maps fused into it (``manager.members``); empty if the manager cannot say."""
        members = getattr(manager, "members", None)
        if members is None:
            return {}
        return {n: members(n) for n in graph.nodes}

    def _global_map(self, report, manager):
        """The global map for this step; its trees are recomputed only when they may have moved.

        ``manager.global_map()`` recomputes every tree (an information-weighted
        mean over all maps), the most expensive read of a step. Trees are read
        afresh at the first submission of each protocol step, at every
        submission made outside a protocol (``step < 0``: each is its own
        step) and whenever maps or graphs fused; in between, the poses come
        from ``manager.estimate`` and the trees from the last full read, so a
        map's new trees appear at most one protocol step late.
        """
        cheap = hasattr(manager, "estimate") and hasattr(manager, "maps")
        refresh = (
            not cheap
            or self._trees is None
            or report.step < 0
            or report.step != self._tree_step
            or bool(report.fusions)
            or bool(report.graph_fusions)
        )
        if refresh or self._trees is None:  # (refresh is True when there are none yet)
            self._trees = manager.global_map()
            self._tree_step = report.step
            self._stale = None
            return self._trees
        self._stale = (report, manager)
        poses = {k: manager.estimate(k) for k in manager.maps}
        trees = self._trees
        return GlobalMap(poses=poses, landmarks=trees.landmarks, graph_of=trees.graph_of,
                         landmark_graph=trees.landmark_graph)

    def _log_final(self, report, manager) -> None:
        """Redraw what moved since the last full read (after the last step), at that step's time.

        Between tree refreshes the trees come from the last full read; the last
        submissions moved them (and the references, redrawn at every step).
        """
        V.set_step(self.recording, report.step, report.submission)
        self._trees = manager.global_map()
        basis = manager.basis
        graph = basis.graph()
        scene = build_scene(self._trees, basis, self._members(manager, graph), graph=graph)
        self._stale = None
        self._log_geometry(scene)
        self._log_truth(self._trees, manager)

    def _log_geometry(self, scene) -> None:
        """Log the map's parts that changed by more than :data:`RESOLUTION`: each robot's
        references, the trees, the world graph, the cycles.

        Every robot is compared at every step: a loop closure or a fusion moves the
        other robots' references too (only the submitting robot's were redrawn between
        tree refreshes once, and a reference then sat 2.3 m from its own graph node at the
        end of a Victoria Park step; the edges are redrawn whenever they change).
        """
        rec = self.recording
        changed_robots = {r for r, (keys, pts) in scene.trajectories.items() if self._changed(f"robot/{r}", pts)}
        if changed_robots:
            V.log_robots(rec, scene, changed_robots)
        if self._changed("landmarks", scene.landmark_xy, scene.landmark_robot):
            V.log_landmarks(rec, scene)
        if self._changed("world_graph", scene.branch_segments, scene.chord_segments, scene.fused_xy):
            V.log_world_graph(rec, scene)
        if self._changed("cycles", *scene.cycle_strips):
            V.log_cycles(rec, scene.cycle_strips, scene.cycle_labels, scene.cycle_keys or None)

    def _log_truth(self, world: GlobalMap, manager) -> None:
        """The ground truth over the map (with ``truth``), fitted to each graph as it is now
        (``manager.root_of``: the graphs of maps submitted since the last full read too;
        without it, the maps of the last full read only)."""
        if not self.truth:
            return
        root_of = getattr(manager, "root_of", None)
        poses: Mapping[Any, Any] = world.poses
        graph_of: Mapping[Any, Any]
        if callable(root_of):
            graph_of = {k: root_of(k) for k in poses}
        else:
            graph_of = world.graph_of
            poses = {k: p for k, p in poses.items() if k in graph_of}
        keys, truth_xy, segments = truth_overlay(poses, self.truth, graph_of)
        if self._changed("truth", truth_xy, segments):
            V.log_truth(self.recording, keys, truth_xy, segments)

    def _automatic_region(self, manager, center):
        """The regional map around ``center``, solved outside the manager's cache: a
        cached solve would make the user's own later ``regional_map`` calls
        incremental (their poses millimetres apart from a viewer-less run)."""
        return manager.regional_map(center, hops=self.regional_hops, covariances=False, cache=False)

    def _log_step(self, report, manager) -> None:
        rec = self.recording
        if report.robot not in self._robots:
            self._robots.add(int(report.robot))
            V.log_static(rec, self._robots)
        V.set_step(rec, report.step, report.submission)

        basis = manager.basis
        graph = basis.graph()
        world = self._global_map(report, manager)
        scene = build_scene(world, basis, self._members(manager, graph), graph=graph)
        # every robot's poses drift a little with each iSAM2 update: each is redrawn once
        # it moved by more than RESOLUTION
        self._log_geometry(scene)
        # the graph view is a diagram: re-laid out when its structure changes, not as estimates move
        if self._changed("graph_view", scene.node_fused, np.array(scene.node_ids), np.array(scene.chords)):
            V.log_graph_view(rec, scene)
        # the update time only where the basis was updated: a submission that fused nothing
        # and closed no loop spends no time there, and its 0 ms would pull the series flat
        V.log_basis_series(rec, report.cycles_after, report.basis_weight, report.timings.get("basis") or None)
        V.log_events(rec, report)

        if self.regional_hops is not None and report.fusions:
            region = self._automatic_region(manager, report.fusions[-1][2])
            V.log_regional_map(rec, build_region_scene(region))
        self._log_truth(world, manager)  # last: it draws an extra, never what the others need


def _checked_truth(truth: Any, where: str) -> dict | None:
    """``truth`` as key -> (x, y, theta), each checked (``None`` or empty: ``None``); a
    TypeError or ValueError naming ``where`` and the key otherwise, before any logging."""
    from ..checks import finite_xyt

    if truth is None:
        return None
    if not isinstance(truth, Mapping):
        raise TypeError(f"{where}: truth must be None or a mapping of map keys to true poses, got {shown(truth)}")
    checked = {k: finite_xyt(p, f"{where}: the true pose of {k}") for k, p in truth.items()}
    return checked or None


def _step_name(report) -> str:
    """How a failure message names the step being logged, whatever ``report`` is."""
    try:
        return f"step {int(report.step)}"
    except Exception:
        return f"a step report {shown(report)}"
