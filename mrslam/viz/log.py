"""``log_*`` functions: scenes and step reports into a rerun recording.

Each function takes the :class:`rerun.RecordingStream` to write to, so tests
and callers can pass their own; none reads the manager (that is
:mod:`mrslam.viz.scene`). Paths and timelines come from :mod:`mrslam.viz.layout`.
"""

from __future__ import annotations

import functools
import inspect
import zlib
from typing import Any, Callable, Iterable, TypeVar

import numpy as np
import rerun as rr

from . import layout as L
from ..checks import is_integer, robot_numbers, shown
from ..reports import RegionalMap
from .scene import RegionScene, Scene, build_region_scene

_F = TypeVar("_F", bound=Callable[..., Any])

__all__ = [
    "log_static",
    "set_step",
    "log_robots",
    "log_landmarks",
    "log_world_graph",
    "log_cycles",
    "log_truth",
    "log_graph_view",
    "log_basis_series",
    "log_events",
    "log_regional_map",
    "log_scene",
]

# Lines are sized in UI points (rerun reads a negative radius so), the same on screen
# at every zoom: a metre-wide line covered a 100 m park and vanished in a 1 km one.
# Points keep sizes in metres (the trees' and the references' scale is the map's).
_BRANCH_RADIUS = rr.components.Radius.ui_points(0.75)
_CHORD_RADIUS = rr.components.Radius.ui_points(2.5)
_CYCLE_RADIUS = rr.components.Radius.ui_points(1.0)
_ERROR_RADIUS = rr.components.Radius.ui_points(1.0)  # truth errors
_REGION_RADIUS = rr.components.Radius.ui_points(6.0)  # the regional map's cycles: a halo under the graph
_TREE_RADIUS = 0.6
# Layers of the map view, bottom to top (rerun draws higher values over lower ones):
# the regional map is a cyan underlay (it often spans most of the map; under the trees too,
# which keep their robot's colour), the cycles lie over the chords, which show as an orange
# rim around them.
_ORDER = {
    "regional": 9.0, "trees": 10.0, "trajectory": 12.0, "references": 14.0, "branches": 15.0,
    "chords": 20.0, "cycles": 25.0, "truth": 26.0, "fused": 30.0, "centre": 31.0,
}


def _checked(fn: _F) -> _F:
    """``fn(rec, ...)`` refuses, by name, a ``rec`` that is no rerun RecordingStream and a
    ``scene`` that is no :class:`Scene` (they were AttributeErrors from deep inside)."""
    takes_scene = "scene" in inspect.signature(fn).parameters

    @functools.wraps(fn)
    def checked(rec, *args, **kwargs):
        if not isinstance(rec, rr.RecordingStream):
            raise TypeError(
                f"{fn.__name__}: rec must be a rerun.RecordingStream (e.g. mrslam.viz.open_recording(...)"
                f".recording), got {shown(rec)}"
            )
        if takes_scene:
            scene = kwargs["scene"] if "scene" in kwargs else args[0] if args else None
            if not isinstance(scene, Scene):
                raise TypeError(f"{fn.__name__}: scene must be a Scene (mrslam.viz.build_scene), got {shown(scene)}")
        return fn(rec, *args, **kwargs)

    return checked  # type: ignore[return-value]


def _colors(robots: np.ndarray) -> np.ndarray:
    return np.array([L.robot_color(r) if r else (200, 200, 200) for r in robots], dtype=np.uint8).reshape(-1, 3)


@_checked
def log_static(rec: rr.RecordingStream, robots: Iterable[int]) -> None:
    """Log what never changes, once, as static: robot colours and names, series styles,
    and the flip that shows the map y up (:data:`~mrslam.viz.layout.WORLD_Y_UP`).

    Examples
    --------
    >>> import rerun as rr
    >>> import tempfile, rerun.chunk
    >>> tmp = tempfile.TemporaryDirectory(); path = f"{tmp.name}/doc.rrd"
    >>> rec = rr.RecordingStream("doc"); rec.save(path)
    >>> log_static(rec, robots=[1, 2])
    >>> rec.disconnect(); print(rerun.chunk.RrdReader(path).store().summary())
    /__properties ...
    /series/basis/cycles rows=1 static=True ...
    /series/basis/update_ms rows=1 static=True ...
    /series/basis/weight rows=1 static=True ...
    /world rows=1 static=True timelines=[] cols=['AnnotationContext:context', 'Transform3D:scale']
    >>> tmp.cleanup()
    """
    # robot numbers (1.7 and True were robot 1, 0 a second "unknown", -3 a broken context); those
    # beyond rerun's 16-bit class ids are drawn as "unknown"
    robots = sorted(r for r in robot_numbers(robots, "log_static") if r <= L.MAX_ROBOT)
    rec.log(
        L.WORLD,
        rr.AnnotationContext(
            [rr.AnnotationInfo(id=r, label=f"robot {r}", color=L.robot_color(r)) for r in robots]
            + [rr.AnnotationInfo(id=0, label="unknown", color=(200, 200, 200))]
        ),
        rr.Transform3D(scale=L.WORLD_Y_UP),
        static=True,
    )
    styles = (
        (L.SERIES_SIZE, "basis cycles", (255, 170, 0)),
        (L.SERIES_WEIGHT, "basis weight", (0, 200, 255)),
        (L.SERIES_UPDATE, "basis update [ms]", (255, 80, 80)),
    )
    for path, name, color in styles:
        rec.log(path, rr.SeriesLines(names=name, colors=color, widths=2), static=True)


@_checked
def set_step(rec: rr.RecordingStream, step: int, submission: int) -> None:
    """Move both timelines to this submission.

    Examples
    --------
    >>> import rerun as rr
    >>> import tempfile, rerun.chunk
    >>> tmp = tempfile.TemporaryDirectory(); path = f"{tmp.name}/doc.rrd"
    >>> rec = rr.RecordingStream("doc"); rec.save(path)
    >>> set_step(rec, step=3, submission=17)
    >>> log_basis_series(rec, cycles=5, weight=212.5, update_seconds=None)
    >>> rec.disconnect(); print(rerun.chunk.RrdReader(path).store().summary())
    /__properties ...
    /series/basis/cycles rows=1 static=False timelines=['log_time', 'step', 'submission'] ...
    /series/basis/weight rows=1 static=False timelines=['log_time', 'step', 'submission'] ...
    >>> tmp.cleanup()
    """
    for name, value, least in (("step", step, -1), ("submission", submission, 0)):  # 2.7 was step 2
        if not is_integer(value):
            raise TypeError(f"set_step: {name} must be an int >= {least}, got {shown(value)}")
        if value < least:
            raise ValueError(f"set_step: {name} must be an int >= {least}, got {value!r}")
    rec.set_time(L.STEP_TIMELINE, sequence=int(step))
    rec.set_time(L.SUBMISSION_TIMELINE, sequence=int(submission))


@_checked
def log_robots(rec: rr.RecordingStream, scene: Scene, robots: Iterable[int] | None = None) -> None:
    """Each robot's map references: a trajectory strip and labelled points.

    Written to ``robot_path(r) + "/trajectory"`` and ``"/references"``, for the
    robots in ``robots`` (default: every robot of the scene).

    Examples
    --------
    >>> import rerun as rr
    >>> from mrslam.keys import MapKey
    >>> from mrslam.mcb import CycleBasis
    >>> from mrslam.reports import GlobalMap
    >>> from mrslam.viz.scene import build_scene
    >>> a, b = MapKey(1, 0), MapKey(1, 1)
    >>> basis = CycleBasis(); basis.add_node(a); basis.add_node(b, parent=a, weight=40.0)
    >>> world = GlobalMap({a: (0.0, 0.0, 0.0), b: (40.0, 0.0, 0.0)}, {7: (20.0, 5.0)}, dict.fromkeys((a, b), a), {7: a})
    >>> scene = build_scene(world, basis)
    >>> [(robot, [str(k) for k in keys]) for robot, (keys, _) in scene.trajectories.items()]
    [(1, ['r1:0', 'r1:1'])]
    >>> log_robots(rr.RecordingStream("doc"), scene)  # world/robot/robot_1/{trajectory,references}
    """
    for robot, (keys, pts) in scene.trajectories.items():
        if robots is not None and robot not in robots:
            continue
        path = L.robot_path(robot)
        rec.log(f"{path}/trajectory", rr.LineStrips2D([pts], class_ids=L.class_id(robot), radii=_BRANCH_RADIUS,
                                                      draw_order=_ORDER["trajectory"]))
        rec.log(
            f"{path}/references",
            rr.Points2D(pts, class_ids=L.class_id(robot), labels=[str(k) for k in keys], show_labels=False, radii=1.5,
                        draw_order=_ORDER["references"]),
        )


@_checked
def log_landmarks(rec: rr.RecordingStream, scene: Scene) -> None:
    """Trees, coloured by the robot whose graph they belong to.

    Written to :data:`~mrslam.viz.layout.LANDMARKS`, one class id (robot) per tree.

    Examples
    --------
    >>> import rerun as rr
    >>> from mrslam.viz.scene import demo_scene
    >>> scene = demo_scene()  # a tiny two-robot park, its graphs fused
    >>> scene.landmark_xy.shape, sorted(set(scene.landmark_robot.tolist()))  # all in robot 1's graph now
    ((48, 2), [1])
    >>> log_landmarks(rr.RecordingStream("doc"), scene)  # world/landmark/trees
    """
    rec.log(
        L.LANDMARKS,
        rr.Points2D(
            scene.landmark_xy,
            class_ids=scene.landmark_robot,
            labels=[f"tree {i}" for i in scene.landmark_ids],
            show_labels=False,
            radii=_TREE_RADIUS,
            draw_order=_ORDER["trees"],
        ),
    )


@_checked
def log_world_graph(rec: rr.RecordingStream, scene: Scene) -> None:
    """The map graph over the map: thin branches, thick orange chords, fused nodes ringed.

    Written to :data:`~mrslam.viz.layout.WORLD_BRANCHES`, ``WORLD_CHORDS`` and ``WORLD_FUSED``.

    Examples
    --------
    >>> import rerun as rr
    >>> from mrslam.viz.scene import demo_scene
    >>> scene = demo_scene()  # a tiny two-robot park, its graphs fused
    >>> scene.branch_segments.shape, scene.chord_segments.shape  # three branches, three chords
    ((3, 2, 2), (3, 2, 2))
    >>> log_world_graph(rr.RecordingStream("doc"), scene)  # world/graph/{branches,chords,fused}
    """
    rec.log(L.WORLD_BRANCHES, rr.LineStrips2D(scene.branch_segments, radii=_BRANCH_RADIUS, colors=(170, 170, 170),
                                                  draw_order=_ORDER["branches"]))
    rec.log(L.WORLD_CHORDS, rr.LineStrips2D(scene.chord_segments, radii=_CHORD_RADIUS, colors=L.CHORD_COLOR,
                                                draw_order=_ORDER["chords"]))
    rec.log(
        L.WORLD_FUSED,
        rr.Points2D(
            scene.fused_xy, radii=3.0, colors=L.FUSED_COLOR, labels=[str(n) for n in scene.fused_nodes],
            draw_order=_ORDER["fused"],
        ),
    )


@_checked
def log_truth(rec: rr.RecordingStream, keys: list, truth_xy: np.ndarray, segments: np.ndarray) -> None:
    """Ground truth over the map (:func:`mrslam.viz.scene.truth_overlay`): the true map
    references as small light points, and a red segment from each estimate to its true place.

    Written to :data:`~mrslam.viz.layout.TRUTH` and :data:`~mrslam.viz.layout.TRUTH_ERRORS`.

    Examples
    --------
    >>> import rerun as rr
    >>> from mrslam.keys import MapKey
    >>> xy = np.array([[0.0, 0.0], [10.25, 0.0]])
    >>> segments = np.array([[[0.0, 0.0], [0.0, 0.0]], [[10.0, 0.0], [10.25, 0.0]]])
    >>> log_truth(rr.RecordingStream("doc"), [MapKey(1, 0), MapKey(1, 1)], xy, segments)
    """
    truth_xy = np.asarray(truth_xy, dtype=float).reshape(-1, 2)
    segments = np.asarray(segments, dtype=float).reshape(-1, 2, 2)
    if not len(keys) == len(truth_xy) == len(segments):
        raise ValueError(f"log_truth: {len(keys)} keys, {len(truth_xy)} positions and {len(segments)} segments")
    rec.log(L.TRUTH, rr.Points2D(truth_xy, radii=1.0, colors=L.TRUTH_COLOR, labels=[f"{k} (truth)" for k in keys],
                                 show_labels=False, draw_order=_ORDER["truth"]))
    rec.log(L.TRUTH_ERRORS, rr.LineStrips2D(segments, radii=_ERROR_RADIUS, colors=L.ERROR_COLOR,
                                            draw_order=_ORDER["truth"]))


@_checked
def log_cycles(
    rec: rr.RecordingStream, strips: list[np.ndarray], labels: list[str] | None = None, keys: list[str] | None = None
) -> None:
    """Every basis cycle as one closed line strip, all in one batch.

    Each cycle's colour comes from its ``keys`` entry (``Scene.cycle_keys``: the same
    cycle keeps its colour from step to step); without keys, hues are spread over the
    strips in order (then a colour changes whenever the number of cycles does).

    Examples
    --------
    >>> import rerun as rr
    >>> import tempfile, rerun.chunk
    >>> tmp = tempfile.TemporaryDirectory(); path = f"{tmp.name}/doc.rrd"
    >>> rec = rr.RecordingStream("doc"); rec.save(path)
    >>> triangle = np.array([[0.0, 0.0], [40.0, 0.0], [20.0, 35.0], [0.0, 0.0]])
    >>> log_cycles(rec, [triangle], labels=["w=120"])
    >>> rec.disconnect(); print(rerun.chunk.RrdReader(path).store().summary())
    /__properties ...
    /world/basis/cycle rows=1 static=False ...
    >>> tmp.cleanup()
    """
    n = len(strips)
    colors = None
    if keys is not None and len(keys) != n:
        raise ValueError(f"log_cycles: {len(keys)} keys for {n} strips")
    if n:
        if keys is None:
            hues = np.linspace(0.0, 1.0, n, endpoint=False)
        else:  # a hash that is the same in every run (str hashes are salted per process)
            hues = np.array([zlib.crc32(k.encode()) / 2**32 for k in keys])
        colors = (255 * np.stack([0.5 + 0.5 * np.cos(2 * np.pi * (hues + s)) for s in (0, 1 / 3, 2 / 3)], 1)).astype(np.uint8)
    rec.log(
        L.CYCLES,
        rr.LineStrips2D(strips, radii=_CYCLE_RADIUS, colors=colors, labels=labels, show_labels=False,
                        draw_order=_ORDER["cycles"]),
    )


@_checked
def log_graph_view(rec: rr.RecordingStream, scene: Scene) -> None:
    """The map graph for the graph view: directed tree branches and undirected chords.

    Graph-view nodes belong to one entity, and edges carry no colour, so the
    same nodes are logged under two entities at the same fixed positions:
    branches (arrows from the root) and chords (plain lines) overlay exactly.
    Graph views draw y downwards and take no transform, so the positions are logged
    with y negated: the graph view shows the nodes y up, as the map view does. Labels
    (``key +n``: n more maps fused into the node) show on hover: drawn, each turns its
    node into a box, and at a few dozen nodes the boxes cover the graph.

    Examples
    --------
    >>> import rerun as rr
    >>> from mrslam.viz.scene import demo_scene
    >>> scene = demo_scene()  # a tiny two-robot park, its graphs fused
    >>> len(scene.node_ids), len(scene.directed_branches), len(scene.chords)  # 4 basis nodes
    (4, 3, 3)
    >>> log_graph_view(rr.RecordingStream("doc"), scene)  # graph/branches and graph/chords
    """
    colors = _colors(scene.node_robot)
    colors[scene.node_fused] = L.FUSED_COLOR
    radii = np.where(scene.node_fused, 5.0, 3.0)
    xy = np.asarray(scene.node_xy, dtype=float).reshape(-1, 2) * (1.0, -1.0)  # y up on screen
    rec.log(
        L.GRAPH_BRANCHES,
        rr.GraphNodes(scene.node_ids, positions=xy, colors=colors, labels=scene.node_labels, radii=radii,
                      show_labels=False),  # a label draws its node as a box: 100 boxes hid the graph
        rr.GraphEdges(scene.directed_branches, graph_type="directed"),
    )
    rec.log(
        L.GRAPH_CHORDS,
        rr.GraphNodes(scene.node_ids, positions=xy, colors=colors, radii=radii, show_labels=False),
        rr.GraphEdges(scene.chords, graph_type="undirected"),
    )


@_checked
def log_basis_series(rec: rr.RecordingStream, cycles: int, weight: float, update_seconds: float | None) -> None:
    """One point of each basis time series: size, total weight, update time.

    Examples
    --------
    >>> import rerun as rr
    >>> import tempfile, rerun.chunk
    >>> tmp = tempfile.TemporaryDirectory(); path = f"{tmp.name}/doc.rrd"
    >>> rec = rr.RecordingStream("doc"); rec.save(path)
    >>> log_basis_series(rec, cycles=5, weight=212.5, update_seconds=0.0015)  # logged in ms
    >>> rec.disconnect(); print(rerun.chunk.RrdReader(path).store().summary())
    /__properties ...
    /series/basis/cycles rows=1 static=False ...
    /series/basis/update_ms rows=1 static=False ...
    /series/basis/weight rows=1 static=False ...
    >>> tmp.cleanup()
    """
    rec.log(L.SERIES_SIZE, rr.Scalars(float(cycles)))
    rec.log(L.SERIES_WEIGHT, rr.Scalars(float(weight)))
    if update_seconds is not None:
        rec.log(L.SERIES_UPDATE, rr.Scalars(1e3 * float(update_seconds)))


@_checked
def log_events(rec: rr.RecordingStream, report) -> None:
    """One text line per accepted or rejected fusion and per graph fusion of a step.

    An accepted candidate's line says what it became: ``accepted fusion: r1:1 ~ r2:1 ...``
    (the two maps' nodes fused) or ``accepted loop closure: ...`` (a partial overlap); a
    rejected one's line, at WARN level, says why.

    Examples
    --------
    >>> import rerun as rr
    >>> from mrslam.runner import demo_run
    >>> manager, steps = demo_run()  # a tiny two-robot park: r1:0..2, then r2:0..2
    >>> import tempfile, rerun.chunk
    >>> tmp = tempfile.TemporaryDirectory(); path = f"{tmp.name}/doc.rrd"
    >>> rec = rr.RecordingStream("doc"); rec.save(path)
    >>> log_events(rec, steps[3])  # r2:0: an accepted candidate that joined the graphs
    >>> rec.disconnect(); print(rerun.chunk.RrdReader(path).store().summary())
    /__properties ...
    /events rows=2 static=False ...
    >>> steps[3].accepted + steps[3].rejected + len(steps[3].graph_fusions)
    2
    >>> tmp.cleanup()
    """
    for c in report.candidates:
        if c.decision not in ("accepted", "rejected"):
            continue
        chi2 = "" if c.chi2 is None else f" chi2={c.chi2:.2f}"
        thr = "" if c.threshold is None else f"/{c.threshold:.2f}"
        level = rr.TextLogLevel.INFO if c.decision == "accepted" else rr.TextLogLevel.WARN
        what = f"{c.decision} {c.action}" if c.action else c.decision  # "accepted fusion", "accepted loop closure"
        rec.log(
            L.EVENTS,
            rr.TextLog(f"{what}: {c.a} ~ {c.b} ({c.kind}, {c.shared_trees} trees{chi2}{thr}) {c.reason}".rstrip(), level=level),
        )
    for g in report.graph_fusions:
        rec.log(
            L.EVENTS,
            rr.TextLog(f"graph fusion: {g.absorbed_root} into {g.kept_root} ({len(g.pairs)} pairs)", level=rr.TextLogLevel.INFO),
        )


def _check_region(region: object, where: str) -> None:
    """Raise TypeError (naming ``where``) unless ``region`` is a RegionalMap or a RegionScene."""
    if not isinstance(region, (RegionalMap, RegionScene)):
        raise TypeError(
            f"{where}: region must be a mrslam.reports.RegionalMap or a "
            f"mrslam.viz.scene.RegionScene, got {type(region).__name__}"
        )


@_checked
def log_regional_map(rec: rr.RecordingStream, region: RegionScene | RegionalMap) -> None:
    """The latest regional map, highlighted over the global map.

    Parameters
    ----------
    rec : rerun.RecordingStream
        Where to log.
    region : RegionScene or mrslam.reports.RegionalMap
        A regional map as ``MapManager.regional_map`` returns it (read with
        :func:`~mrslam.viz.scene.build_region_scene`, as :meth:`Viewer.log_regional_map`
        does), or one already read into a :class:`~mrslam.viz.scene.RegionScene`.

    Raises
    ------
    TypeError
        ``region`` is neither; nothing is logged then.

    Examples
    --------
    >>> import rerun as rr
    >>> import tempfile, rerun.chunk
    >>> tmp = tempfile.TemporaryDirectory(); path = f"{tmp.name}/doc.rrd"
    >>> rec = rr.RecordingStream("doc"); rec.save(path)
    >>> from mrslam.viz.scene import RegionScene
    >>> region = RegionScene("r1:1", np.array([[40.0, 0.0]]), ["r1:0", "r1:1"],
    ...                      np.array([[0.0, 0.0], [40.0, 0.0]]), np.array([[20.0, 5.0]]), [])
    >>> log_regional_map(rec, region)
    >>> rec.disconnect(); print(rerun.chunk.RrdReader(path).store().summary())
    /__properties ...
    /world/regional/center rows=1 ...
    /world/regional/cycle rows=1 ...
    /world/regional/landmarks rows=1 ...
    /world/regional/poses rows=1 ...
    >>> tmp.cleanup()

    A :class:`~mrslam.reports.RegionalMap` straight from the manager:

    >>> from mrslam.runner import demo_run
    >>> manager, _ = demo_run()  # a tiny two-robot park, three maps each
    >>> log_regional_map(rr.RecordingStream("doc"), manager.regional_map("r2:2", hops=1))
    """
    _check_region(region, "log_regional_map")
    if isinstance(region, RegionalMap):
        region = build_region_scene(region)
    rec.log(
        f"{L.REGIONAL}/poses",
        rr.Points2D(region.pose_xy, radii=2.5, colors=L.REGIONAL_COLOR, labels=region.pose_keys, show_labels=False, draw_order=_ORDER["regional"]),
    )
    rec.log(f"{L.REGIONAL}/center", rr.Points2D(region.center_xy, radii=5.0, colors=L.REGIONAL_COLOR, labels=[region.center_label][: len(region.center_xy)], draw_order=_ORDER["centre"]))
    rec.log(f"{L.REGIONAL}/landmarks", rr.Points2D(region.landmark_xy, radii=1.0, colors=L.REGIONAL_COLOR, draw_order=_ORDER["regional"]))
    rec.log(f"{L.REGIONAL}/cycle", rr.LineStrips2D(region.cycle_strips, radii=_REGION_RADIUS,
                                                   colors=L.REGIONAL_COLOR, draw_order=_ORDER["regional"]))


@_checked
def log_scene(rec: rr.RecordingStream, scene: Scene) -> None:
    """Everything of a scene: robots, landmarks, graph over the map, cycles, graph view.

    Call :func:`log_static` once first: it logs the robots' colours and the flip that
    draws the map y up (:data:`~mrslam.viz.layout.WORLD_Y_UP`), as the graph view is.
    Without it the map view is drawn y down, the mirror image of the graph view.

    Examples
    --------
    >>> import rerun as rr
    >>> from mrslam.runner import demo_run
    >>> manager, steps = demo_run()  # a tiny two-robot park: r1:0..2, then r2:0..2
    >>> from mrslam.viz.scene import build_scene
    >>> import tempfile, rerun.chunk
    >>> tmp = tempfile.TemporaryDirectory(); path = f"{tmp.name}/doc.rrd"
    >>> rec = rr.RecordingStream("doc"); rec.save(path)
    >>> log_static(rec, robots=[1, 2])
    >>> log_scene(rec, build_scene(manager.global_map(), manager.basis))
    >>> rec.disconnect(); print(rerun.chunk.RrdReader(path).store().summary())
    /__properties ...
    /graph/branches rows=1 ...
    /graph/chords rows=1 ...
    /world/basis/cycle rows=1 ...
    /world/graph/branches rows=1 ...
    /world/graph/chords rows=1 ...
    /world/graph/fused rows=1 ...
    /world/landmark/trees rows=1 ...
    /world/robot/robot_1/references rows=1 ...
    /world/robot/robot_1/trajectory rows=1 ...
    /world/robot/robot_2/references rows=1 ...
    /world/robot/robot_2/trajectory rows=1 ...
    >>> tmp.cleanup()
    """
    log_robots(rec, scene)
    log_landmarks(rec, scene)
    log_world_graph(rec, scene)
    log_cycles(rec, scene.cycle_strips, scene.cycle_labels, scene.cycle_keys or None)
    log_graph_view(rec, scene)
