"""The rerun bridge on small real inputs, read back with rerun's own reader.

The scenes are built from real values (gtsam poses, a networkx map graph with
``kind`` attributes, StepReports); recordings are written with a real
``rr.RecordingStream`` and read back with ``python -m rerun rrd print``.
"""

from __future__ import annotations

import inspect
import math
import re
import subprocess
import sys
from dataclasses import dataclass

import networkx as nx
import numpy as np
import pytest

rr = pytest.importorskip("rerun")
gtsam = pytest.importorskip("gtsam")

from mrslam.keys import MapKey
from mrslam.reports import FusionCandidate, GlobalMap, GraphFusion, RegionalMap, StepReport
from mrslam.viz import Viewer, blueprint, build_region_scene, build_scene, log_regional_map, log_scene
from mrslam.viz import layout as L
from mrslam.viz import log as V
from mrslam.viz.scene import closed_strip, orient_branches, side_by_side, split_edges, trajectories


# --- small real inputs --------------------------------------------------------


@dataclass(frozen=True)
class _Cycle:
    nodes: tuple
    weight: float

    @property
    def edges(self):
        n = self.nodes
        return tuple(zip(n, n[1:] + n[:1]))


class _Basis:
    """A cycle basis over a networkx graph, with networkx's own minimum cycle basis."""

    def __init__(self, graph: nx.Graph, roots: dict):
        self._g = graph
        self._roots = roots

    def graph(self):
        return self._g

    def cycles(self):
        out = []
        for nodes in nx.minimum_cycle_basis(self._g, weight="weight"):
            sub = self._g.subgraph(nodes)
            order = [e[0] for e in nx.find_cycle(sub)]
            w = sum(self._g.edges[u, v]["weight"] for u, v in zip(order, order[1:] + order[:1]))
            out.append(_Cycle(tuple(order), float(w)))
        return out

    def weight(self):
        return sum(c.weight for c in self.cycles())

    def root(self, key):
        return self._roots[key]


class _Manager:
    """The manager's read side (global map, basis, regional map) over fixed values."""

    def __init__(self, n1=6, n2=4, loop=True, fail=False):
        self.fail = fail
        self.fused = False  # set once r1:5 has been fused into r1:0
        self.region_calls = []  # the arguments of every regional_map call
        g = nx.Graph()
        poses, roots = {}, {}
        for robot, n in ((1, n1), (2, n2)):
            keys = [MapKey(robot, i) for i in range(n)]
            for i, k in enumerate(keys):
                a = 2 * math.pi * i / n
                poses[k] = gtsam.Pose2(40 * math.cos(a) + 100 * (robot - 1), 40 * math.sin(a), a)
                roots[k] = keys[0]
                g.add_node(k)
            for u, v in zip(keys, keys[1:]):
                g.add_edge(u, v, kind="branch", weight=1.0)
        if loop:
            g.add_edge(MapKey(1, 0), MapKey(1, n1 - 1), kind="chord", weight=1.0)
            g.add_edge(MapKey(1, 1), MapKey(1, 3), kind="chord", weight=1.5)
        self.poses, self.roots, self._g = poses, roots, g
        self.basis = _Basis(g, roots)
        self.landmarks = {i: np.array([10.0 * i, 5.0]) for i in range(12)}

    def global_map(self):
        if self.fail:
            raise RuntimeError("boom")
        return GlobalMap(
            poses=self.poses,
            landmarks=self.landmarks,
            graph_of=dict(self.roots),
            landmark_graph={i: MapKey(1 + i % 2, 0) for i in self.landmarks},
        )

    @property
    def maps(self):
        return dict.fromkeys(self.poses)

    def estimate(self, key):
        return self.poses[key]

    def members(self, node):
        return (node, MapKey(1, 5)) if node == MapKey(1, 0) and self.fused else (node,)

    def regional_map(self, center, radius=None, hops=None, *, covariances=True, cycle_basis="minimum", cache=True):
        self.region_calls.append({"center": center, "hops": hops, "cache": cache})
        nodes = tuple(nx.ego_graph(self._g, center, radius=hops or 1).nodes)
        return RegionalMap(
            center=center,
            nodes=nodes,
            poses={k: self.poses[k] for k in nodes},
            landmarks={0: np.array([0.0, 0.0])},
            cycles=tuple(c.nodes for c in self.basis.cycles() if set(c.nodes) <= set(nodes)),
            covariances={k: np.eye(3) for k in nodes},
            seconds=0.01,
        )


def _report(submission, step, key, fusions=(), graph_fusions=(), cycles=2):
    cand = (
        FusionCandidate(MapKey(1, 0), MapKey(1, 5), "same-graph", 7, 0.6, 1.2, 7.8, "accepted"),
        FusionCandidate(MapKey(1, 1), MapKey(2, 3), "cross-graph", 3, 0.2, 40.0, 7.8, "rejected", "chi2"),
    )
    return StepReport(
        submission=submission,
        step=step,
        robot=key.robot,
        index=key.index,
        key=key,
        node=key,
        candidates=cand,
        fusions=tuple(fusions),
        graph_fusions=tuple(graph_fusions),
        cycles_before=cycles,
        cycles_after=cycles,
        basis_weight=7.5,
        timings={"basis": 0.002, "solve": 0.01, "total": 0.02},
    )


# --- reading recordings back with rerun's own reader -------------------------


def rrd_chunks(path) -> list[dict]:
    """Every chunk of an .rrd: entity path, rows, index (timeline) names, components."""
    out = subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "print", "-vv", str(path)],
        capture_output=True, text=True, check=True, timeout=120,
    ).stdout
    chunks = []
    for block in out.split("Chunk(")[1:]:
        head = re.match(r"\S+ with (\d+) rows .*? - (/\S*) -", block)
        if not head:
            continue
        chunks.append({
            "entity": head.group(2),
            "rows": int(head.group(1)),
            "indexes": set(re.findall(r"index_name: (\w+)", block)) - {"log_time"},
            "components": set(re.findall(r"component: (\w+:\w+)", block)),
        })
    return chunks


def _rows(chunks, entity):
    return sum(c["rows"] for c in chunks if c["entity"] == entity)


def rrd_column(path, entity, component, *, store=True) -> list[tuple[int, object]]:
    """(submission, value) of every row of ``entity`` that has ``component``, read with ``rerun.chunk``.

    ``store=True`` reads the file the way a finished recording is read
    (``RrdReader(path).store()``, which needs the footer rerun writes when the
    recording is disconnected); ``store=False`` scans it chunk by chunk.
    """
    import rerun.chunk

    reader = rerun.chunk.RrdReader(path)
    chunks = (reader.store() if store else reader).stream().to_chunks()
    rows = []
    for chunk in chunks:
        if chunk.entity_path != "/" + entity.strip("/"):
            continue
        batch = chunk.to_record_batch()
        if component not in batch.schema.names:
            continue
        subs = batch.column(L.SUBMISSION_TIMELINE).to_pylist() if L.SUBMISSION_TIMELINE in batch.schema.names else [None] * batch.num_rows
        rows += [(s, v) for s, v in zip(subs, batch.column(component).to_pylist()) if v is not None]
    return sorted(rows, key=lambda r: -1 if r[0] is None else r[0])


# --- the data half ------------------------------------------------------------


def test_split_and_orient_branches_from_the_root():
    m = _Manager()
    branches, chords = split_edges(m._g)
    assert len(branches) == 5 + 3 and len(chords) == 2
    directed = orient_branches(m._g, m.basis.root)
    assert len(directed) == len(branches)
    parents = {child: parent for parent, child in directed}
    # every node but the two roots has exactly one parent, and roots have none
    assert set(parents) == set(m._g.nodes) - {MapKey(1, 0), MapKey(2, 0)}
    assert parents[MapKey(1, 1)] == MapKey(1, 0) and parents[MapKey(2, 3)] == MapKey(2, 2)


def test_closed_strip_and_side_by_side():
    pos = {"a": np.array([0.0, 0.0]), "b": np.array([1.0, 0.0]), "c": np.array([0.0, 1.0])}
    strip = closed_strip(("a", "b", "c"), pos)
    assert strip.shape == (4, 2) and np.array_equal(strip[0], strip[-1])
    laid = side_by_side([["a", "b"], ["c"]], pos, gap=5.0)
    assert laid["c"][0] >= laid["b"][0] + 5.0  # second component right of the first


def test_trajectories_are_in_map_order():
    pos = {MapKey(1, 2): np.array([2.0, 0]), MapKey(1, 0): np.array([0.0, 0]), MapKey(1, 1): np.array([1.0, 0])}
    keys, pts = trajectories(pos)[1]
    assert keys == [MapKey(1, 0), MapKey(1, 1), MapKey(1, 2)]
    assert np.array_equal(pts[:, 0], [0, 1, 2])


def test_scene_has_one_strip_per_basis_cycle_and_marks_fused_nodes():
    m = _Manager()
    members = {MapKey(1, 0): frozenset({MapKey(1, 0), MapKey(1, 5)})}
    scene = build_scene(m.global_map(), m.basis, members)
    cycles = m.basis.cycles()
    assert len(scene.cycle_strips) == len(cycles) == m._g.number_of_edges() - m._g.number_of_nodes() + 2
    assert all(len(s) == len(c.nodes) + 1 for s, c in zip(scene.cycle_strips, cycles))
    assert scene.fused_nodes == [MapKey(1, 0)]
    assert scene.node_fused.sum() == 1 and scene.branch_segments.shape == (8, 2, 2)
    assert scene.landmark_xy.shape == (12, 2) and set(scene.landmark_robot) == {1, 2}
    log_scene(rr.RecordingStream("mrslam_test"), scene)  # the one-shot logger takes any scene


def test_the_log_functions_name_a_wrong_recording_or_scene():
    # log_scene(None, scene) was "AttributeError: 'NoneType' object has no attribute 'log'" from inside
    from mrslam.viz import log as V

    m = _Manager()
    scene = build_scene(m.global_map(), m.basis, {})
    rec = rr.RecordingStream("mrslam_test")
    with pytest.raises(TypeError, match=r"^log_scene: rec must be a rerun\.RecordingStream .*got None \(NoneType\)$"):
        log_scene(None, scene)
    with pytest.raises(TypeError, match=r"^log_scene: scene must be a Scene \(mrslam\.viz\.build_scene\), got None"):
        log_scene(rec, None)
    with pytest.raises(TypeError, match=r"^log_robots: scene must be a Scene .*got 'scene' \(str\)$"):
        V.log_robots(rec, scene="scene")
    with pytest.raises(TypeError, match=r"^set_step: rec must be a rerun\.RecordingStream"):
        V.set_step("rec", 0, 0)
    V.log_robots(rec, scene=scene, robots=[1])  # by keyword too
    assert V.log_scene.__name__ == "log_scene" and "rec" in str(inspect.signature(V.log_scene))


@pytest.mark.parametrize("call, error, message", [
    # helper-72's report: 1.7 and True were robot 1, 0 a second "unknown", -3 a broken context
    (lambda rec: V.log_static(rec, [1.7]), TypeError, r"^log_static: robots must be ints >= 1, got 1\.7 \(float\)$"),
    (lambda rec: V.log_static(rec, [True]), TypeError, r"^log_static: robots must be ints >= 1, got True"),
    (lambda rec: V.log_static(rec, [0]), ValueError, r"^log_static: robots must be ints >= 1 .*got 0$"),
    (lambda rec: V.log_static(rec, [-3]), ValueError, r"^log_static: robots must be ints >= 1 .*got -3$"),
    # 2.7 was step 2, NaN Python's own "cannot convert float NaN to integer"
    (lambda rec: V.set_step(rec, 2.7, 0), TypeError, r"^set_step: step must be an int >= -1, got 2\.7 \(float\)$"),
    (lambda rec: V.set_step(rec, math.nan, 0), TypeError, r"^set_step: step must be an int >= -1, got nan"),
    (lambda rec: V.set_step(rec, 0, -1), ValueError, r"^set_step: submission must be an int >= 0, got -1$"),
])
def test_log_static_and_set_step_refuse_what_is_no_robot_or_step(call, error, message):
    rec = rr.RecordingStream("mrslam_test")
    with pytest.raises(error, match=message):
        call(rec)
    V.set_step(rec, np.int64(-1), np.int64(0))  # numpy integers, and the step of a submission outside the protocol
    V.log_static(rec, [np.int64(2), 70000])  # 70000: beyond rerun's class ids, drawn as "unknown"


# --- the logging half ---------------------------------------------------------


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Three steps of a small replay through the Viewer, saved and read back."""
    path = tmp_path_factory.mktemp("viz") / "small.rrd"
    rec = rr.RecordingStream("mrslam_test")
    rec.save(path, default_blueprint=blueprint())
    m = _Manager()
    viewer = Viewer(rec, robots=[1, 2], regional_hops=1)
    viewer.on_step(_report(0, 0, MapKey(1, 0)), m)
    viewer.on_step(_report(1, 0, MapKey(2, 0)), m)  # nothing changed: most entities skipped
    fusion = (MapKey(1, 0), MapKey(1, 5), MapKey(1, 0))
    m.fused = True
    gf = GraphFusion(MapKey(1, 0), MapKey(2, 0), ((MapKey(1, 1), MapKey(2, 3)),), 1.0)
    viewer.on_step(_report(2, 1, MapKey(1, 5), fusions=[fusion], graph_fusions=[gf]), m)
    viewer.log_regional_map(m.regional_map(MapKey(1, 2), hops=2))
    viewer.close()
    return viewer, rrd_chunks(path)


def test_recording_holds_the_entities_of_the_issue(recorded):
    viewer, chunks = recorded
    assert viewer.errors == 0
    entities = {c["entity"] for c in chunks}
    for word in ("cycle", "landmark", "robot", "graph", "regional", "series"):
        assert any(word in e for e in entities), (word, sorted(entities))
    assert "/" + L.CYCLES in entities and "/" + L.LANDMARKS in entities
    assert "/" + L.robot_path(1) + "/trajectory" in entities and "/" + L.robot_path(2) + "/trajectory" in entities
    assert {"/" + L.GRAPH_BRANCHES, "/" + L.GRAPH_CHORDS} <= entities


def test_timelines_and_static_data(recorded):
    _, chunks = recorded
    by_entity = {}
    for c in chunks:
        by_entity.setdefault(c["entity"], []).append(c)
    # robot colours and series styles: static (no timeline), logged once
    world_static = [c for c in by_entity["/world"] if not c["indexes"]]
    assert world_static and _rows(world_static, "/world") == 1
    assert all(not c["indexes"] for c in by_entity["/" + L.SERIES_SIZE] if "SeriesLines:names" in c["components"])
    # per-step data is on both timelines
    for c in by_entity["/" + L.CYCLES]:
        assert c["indexes"] == {L.STEP_TIMELINE, L.SUBMISSION_TIMELINE}


def test_unchanged_entities_are_not_logged_again(recorded):
    _, chunks = recorded
    assert _rows(chunks, "/" + L.LANDMARKS) == 1  # same trees in all three steps
    assert _rows(chunks, "/" + L.CYCLES) == 1
    assert _rows(chunks, "/" + L.GRAPH_BRANCHES) == 2  # the fused node's mark changed in step 3
    scalars = [c for c in chunks if c["entity"] == "/" + L.SERIES_SIZE and "Scalars:scalars" in c["components"]]
    assert sum(c["rows"] for c in scalars) == 3  # the time series gets a point every step


def test_blueprint_is_stored_with_the_recording(tmp_path):
    path = tmp_path / "bp.rrd"
    rec = rr.RecordingStream("mrslam_test")
    rec.save(path, default_blueprint=blueprint())
    rec.flush()
    out = subprocess.run([sys.executable, "-m", "rerun", "rrd", "print", "-vvv", str(path)],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    assert "Blueprint" in out
    # the views the viewer opens on: the 2D map, the graph, the time series (one of three)
    for view, origin in (("2D", "/"), ("Graph", L.GRAPH), ("TimeSeries", L.SERIES_UPDATE)):
        assert f"[{view}]" in out and f"[{origin}]" in out
    # the map view is rooted at / and shows world/** (so world's y flip applies: the pixels
    # are checked in test_viz_render.py)
    assert f"[/{L.WORLD}/**]" in out


def test_log_static_flips_the_world_so_the_map_is_drawn_y_up(tmp_path):
    path = tmp_path / "static.rrd"
    rec = rr.RecordingStream("mrslam_test")
    rec.save(path)
    V.log_static(rec, robots=[1])
    rec.disconnect()
    (scale,) = rrd_column(path, L.WORLD, "Transform3D:scale")
    assert scale[1] == [list(L.WORLD_Y_UP)] and L.WORLD_Y_UP == (1.0, -1.0, 1.0)
    left = blueprint().root_container.contents[0].contents[0]
    assert str(left.origin) == "/"


def test_the_graph_view_gets_its_positions_y_up(tmp_path):
    from mrslam.viz.scene import demo_scene

    path = tmp_path / "graph.rrd"
    rec = rr.RecordingStream("mrslam_test")
    rec.save(path)
    scene = demo_scene()
    V.log_graph_view(rec, scene)
    rec.disconnect()
    for entity in (L.GRAPH_BRANCHES, L.GRAPH_CHORDS):
        ((_, logged),) = rrd_column(path, entity, "GraphNodes:positions")
        np.testing.assert_allclose(np.array(logged), scene.node_xy * [1.0, -1.0])
    # labels are there for hovering, not drawn (a drawn label turns its node into a box)
    ((_, shown),) = rrd_column(path, L.GRAPH_BRANCHES, "GraphNodes:show_labels")
    assert shown in (False, [False])


def test_trees_are_refreshed_per_protocol_step_on_fusions_and_at_close(tmp_path):
    path = tmp_path / "trees.rrd"
    rec = rr.RecordingStream("mrslam_test")
    rec.save(path)
    m = _Manager()
    calls = []
    full_read = m.global_map
    m.global_map = lambda: calls.append(1) or full_read()
    viewer = Viewer(rec, robots=[1, 2])
    viewer.on_step(_report(0, 0, MapKey(1, 0)), m)  # first read: full
    m.landmarks = {**m.landmarks, 99: np.array([1.0, 1.0])}  # a new map's tree
    viewer.on_step(_report(1, 0, MapKey(2, 0)), m)  # same protocol step, no fusion: poses only
    assert len(calls) == 1
    viewer.on_step(_report(2, 1, MapKey(1, 1)), m)  # a new protocol step: full read
    assert len(calls) == 2
    fusion = (MapKey(1, 0), MapKey(1, 5), MapKey(1, 0))
    viewer.on_step(_report(3, 1, MapKey(2, 1), fusions=[fusion]), m)  # a fusion: full read
    assert len(calls) == 3
    m.landmarks = {**m.landmarks, 100: np.array([2.0, 2.0])}
    viewer.on_step(_report(4, 1, MapKey(1, 2)), m)  # poses only: tree 100 not yet shown
    viewer.close()  # ... but close brings it in
    assert len(calls) == 4 and viewer.errors == 0
    trees = [c for c in rrd_chunks(path) if c["entity"] == "/" + L.LANDMARKS]
    assert sum(c["rows"] for c in trees) == 3  # initial, with tree 99, with tree 100


def test_a_logging_failure_is_reported_once_and_never_raised():
    messages = []
    viewer = Viewer(rr.RecordingStream("mrslam_test"), robots=[1], warn=messages.append)
    broken = _Manager(fail=True)
    for i in range(3):
        viewer.on_step(_report(i, i, MapKey(1, i)), broken)  # must not raise
    assert viewer.errors == 3
    assert len(messages) == 1 and "boom" in messages[0] and "step 0" in messages[0]


def test_regional_scene_closes_its_cycles():
    m = _Manager()
    region = m.regional_map(MapKey(1, 0), hops=3)
    scene = build_region_scene(region)
    assert scene.center == "r1:0" and scene.center_xy.shape == (1, 2)
    assert len(scene.cycle_strips) == len(region.cycles) >= 1
    rec = rr.RecordingStream("mrslam_test")
    log_regional_map(rec, scene)  # no sink: must simply work


def free_ports(n: int) -> list[int]:
    """``n`` different TCP ports free on 127.0.0.1 just now (all held open until each is
    chosen, so two calls' worth cannot be the same port; another process may still take one)."""
    import socket

    socks = [socket.socket() for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def _free_port() -> int:
    return free_ports(1)[0]


def test_a_spawned_viewer_receives_the_recording(tmp_path, monkeypatch):
    """``open_recording(spawn=True)`` really starts the viewer executable and streams to it.

    rerun's own spawn code runs; the executable is a stand-in that hosts rerun's
    real gRPC server saving what it receives (no window needed). ``rr.spawn``
    without ``recording=`` was ignored ("Rerun is disabled"): nothing started.
    """
    from mrslam.viz import bridge

    got, pid = tmp_path / "got.rrd", tmp_path / "viewer.pid"
    exe = tmp_path / "viewer"
    exe.write_text(
        "#!/bin/sh\n"
        f'echo $$ > "{pid}"\n'
        "port=\"$(printf '%s\\n' \"$@\" | sed -n 's/^--port=//p')\"\n"
        "unset RERUN_APP_ONLY\n"  # set by rerun's spawn for its own binary; the Python CLI refuses it
        f'exec "{sys.executable}" -m rerun --port="$port" --save="{got}"\n'
    )
    exe.chmod(0o755)
    monkeypatch.setattr(bridge, "rerun_executable", lambda: str(exe))
    sinks = bridge.open_recording(spawn=True, grpc_port=_free_port())
    try:
        assert pid.exists(), "the viewer executable was not started"
        sinks.recording.log("world/probe", rr.Points2D([[1.0, 2.0]]))
        sinks.recording.flush(timeout_sec=20)
        sinks.recording.disconnect()
    finally:
        import os
        import signal
        import time

        if pid.exists():
            os.kill(int(pid.read_text()), signal.SIGINT)
            time.sleep(1.0)
    assert _rows(rrd_chunks(got), "/world/probe") == 1


# --- regressions: the viewer on a real manager, its arguments, its contract -------------


@pytest.fixture(scope="module")
def park_maps():
    """One robot's local maps of a small synthetic park (a fusion at the fifth map)."""
    from mrslam.datasets import synthetic_park
    from mrslam.localmap import build_local_maps

    park = synthetic_park(robots=1, seed=2, distance=300.0)
    return build_local_maps(park.runs[0], robot=1)


def _fresh_manager():
    from types import SimpleNamespace

    from mrslam.manager import MapManager

    return MapManager(SimpleNamespace(), robots=[1])


def test_trees_are_redrawn_at_every_submission_made_outside_a_protocol(park_maps, tmp_path):
    # plain manager.submit(m) reports step -1 every time: the logged trees stayed at the
    # first map's until the first fusion, however many maps the manager held
    path = tmp_path / "plain.rrd"
    rec = rr.RecordingStream("mrslam_test")
    rec.save(path)
    manager = _fresh_manager()
    viewer = Viewer(rec, robots=[1])
    held = {}
    for local_map in park_maps:
        report = manager.submit(local_map)
        assert report.step == -1
        viewer.on_step(report, manager)
        held[report.submission] = len(manager.global_map().landmarks)
    rec.disconnect()  # the file as the steps left it (close() would refresh stale trees)
    assert viewer.errors == 0
    logged = {}
    for submission, positions in rrd_column(path, L.LANDMARKS, "Points2D:positions"):
        logged[submission] = len(positions)
    shown = 0
    for submission in sorted(held):  # what the viewer shows at each submission: the latest logged trees
        shown = logged.get(submission, shown)
        assert shown == held[submission], (submission, shown, held[submission])
    assert len(set(held.values())) > 2  # the trees really grew between fusions


def test_a_viewer_never_changes_the_regional_maps_the_manager_returns(park_maps):
    # the viewer's regional solve after a fusion filled the manager's cache: the user's
    # next regional_map came back incremental, with poses up to 1.8 mm apart
    def run(viewer):
        manager = _fresh_manager()
        centers = []
        for local_map in park_maps:
            report = manager.submit(local_map)
            centers += [c for _, _, c in report.fusions]
            if viewer is not None:
                viewer.on_step(report, manager)
        assert centers, "the park should have a fusion"
        return manager.regional_map(centers[-1])

    alone = run(None)
    manager_hops = _fresh_manager().regional_hops
    viewer = Viewer(rr.RecordingStream("mrslam_test"), robots=[1], regional_hops=manager_hops, warn=lambda m: None)
    watched = run(viewer)
    assert viewer.errors == 0
    assert watched.incremental == alone.incremental is False
    assert set(watched.poses) == set(alone.poses)
    for key, pose in alone.poses.items():
        assert watched.poses[key].equals(pose, 1e-12), key


def test_a_robot_beyond_rerun_class_ids_is_drawn_as_unknown(tmp_path):
    """Robots are rerun's 16-bit class ids: with robot 70,000 every step's logging failed
    (OverflowError from the scene's uint16 arrays) and nothing was drawn (helper-72's
    report). Its maps are now drawn with class id 0, "unknown"."""
    from mrslam import MapManager, default_config
    from mrslam.datasets import synthetic_park
    from mrslam.localmap import build_local_maps
    from mrslam.protocol import rekey

    maps = build_local_maps(synthetic_park(robots=1, distance=95.0).runs[0], 30.0, keep_remainder=False)
    path = tmp_path / "far.rrd"
    rec = rr.RecordingStream("mrslam_test")
    rec.save(path)
    notes: list[str] = []
    viewer = Viewer(rec, robots=[70000], warn=notes.append)
    m = MapManager(default_config("synthetic"))
    for i, lm in enumerate(maps):
        viewer.on_step(m.submit(rekey(lm, 70000, i)), m)
    viewer.close(disconnect=True)
    assert viewer.errors == 0 and notes == []
    ids = [v for _, v in rrd_column(path, f"{L.robot_path(70000)}/references", "Points2D:class_ids")]
    assert ids and all(np.asarray(v).tolist() == [0] for v in ids)  # one class id per row: "unknown"
    assert L.class_id(65535) == 65535 and L.class_id(65536) == 0


def test_automatic_regions_are_solved_outside_the_managers_cache(tmp_path):
    path = tmp_path / "auto.rrd"
    rec = rr.RecordingStream("mrslam_test")
    rec.save(path)
    m = _Manager()
    viewer = Viewer(rec, robots=[1, 2], regional_hops=2)
    fusion = (MapKey(1, 0), MapKey(1, 5), MapKey(1, 2))
    viewer.on_step(_report(0, 0, MapKey(1, 5), fusions=[fusion]), m)
    rec.disconnect()
    assert m.region_calls == [{"center": MapKey(1, 2), "hops": 2, "cache": False}]
    labels = [v for _, v in rrd_column(path, f"{L.REGIONAL}/center", "Points2D:labels")]
    assert labels == [["centre r1:2"]]


@pytest.mark.parametrize(
    "kwargs, error, needles",
    [
        ({"regional_hops": -1}, ValueError, ["regional_hops", "-1"]),
        ({"regional_hops": 1.5}, TypeError, ["regional_hops", "1.5", "float"]),
        ({"regional_hops": "2"}, TypeError, ["regional_hops", "'2'", "str"]),
        ({"regional_hops": True}, TypeError, ["regional_hops", "True", "bool"]),
        ({"robots": [1, 0]}, ValueError, ["robots", "0"]),
        ({"robots": [10**18]}, ValueError, ["robot numbers have at most 18 digits"]),  # what submit takes
        ({"robots": [1, "2"]}, TypeError, ["robots", "'2'"]),
        ({"robots": [1.0]}, TypeError, ["robots", "1.0"]),
        ({"robots": 3}, TypeError, ["robots", "3", "int"]),
        ({"robots": "12"}, TypeError, ["robots", "'12'"]),
        ({"warn": "stderr"}, TypeError, ["warn", "'stderr'"]),
        ({"recording": "mrslam"}, TypeError, ["recording", "rerun.RecordingStream", "'mrslam'"]),
    ],
)
def test_viewer_arguments_are_checked(kwargs, error, needles, tmp_path):
    path = tmp_path / "nothing.rrd"
    rec = rr.RecordingStream("mrslam_test")
    rec.save(path)
    kwargs = {"recording": rec, **kwargs}
    with pytest.raises(error) as info:
        Viewer(kwargs.pop("recording"), **kwargs)
    message = str(info.value)
    assert message.startswith("Viewer: ")
    for needle in needles:
        assert needle in message, (needle, message)
    rec.disconnect()
    assert rrd_column(path, "world", "AnnotationContext:context") == []  # nothing was logged


def test_viewer_accepts_numpy_robots_and_hops():
    viewer = Viewer(rr.RecordingStream("mrslam_test"), robots=np.arange(1, 4), regional_hops=np.int64(2))
    assert viewer.regional_hops == 2 and type(viewer.regional_hops) is int and viewer.errors == 0


def test_on_step_with_something_that_is_not_a_report_never_raises():
    messages = []
    m = _Manager()
    viewer = Viewer(rr.RecordingStream("mrslam_test"), robots=[1, 2], warn=messages.append)
    viewer.on_step("x", m)  # raised AttributeError: the failure message read report.step
    viewer.on_step(None, m)
    assert viewer.errors == 2
    assert len(messages) == 1 and "'x' (str)" in messages[0] and "the replay goes on" in messages[0]
    viewer.on_step(_report(0, 0, MapKey(1, 0)), m)  # a real report after them is logged as usual
    assert viewer.errors == 2


def test_close_with_disconnect_finishes_the_rrd_file(tmp_path):
    m = _Manager()
    paths = {}
    for disconnect in (False, True):
        paths[disconnect] = path = tmp_path / f"closed_{disconnect}.rrd"
        rec = rr.RecordingStream("mrslam_test")
        rec.save(path)
        viewer = Viewer(rec, robots=[1, 2])
        viewer.on_step(_report(0, 0, MapKey(1, 0)), m)
        viewer.close(disconnect=disconnect)
        assert viewer.errors == 0
    # close() alone flushes: every chunk is in the file, read chunk by chunk ...
    assert len(rrd_column(paths[False], L.LANDMARKS, "Points2D:positions", store=False)) == 1
    # ... and close(disconnect=True) also finishes it: it reads as a complete recording, in this process
    assert len(rrd_column(paths[True], L.LANDMARKS, "Points2D:positions")) == 1


def test_log_regional_map_takes_a_regional_map_or_a_region_scene(tmp_path):
    path = tmp_path / "region.rrd"
    rec = rr.RecordingStream("mrslam_test")
    rec.save(path)
    m = _Manager()
    region = m.regional_map(MapKey(1, 2), hops=1)
    rec.set_time(L.SUBMISSION_TIMELINE, sequence=0)
    log_regional_map(rec, region)  # AttributeError 'pose_xy' before
    rec.set_time(L.SUBMISSION_TIMELINE, sequence=1)
    log_regional_map(rec, build_region_scene(region))
    with pytest.raises(TypeError, match=r"^log_regional_map: region must be a mrslam.reports.RegionalMap or a "
                                        r"mrslam.viz.scene.RegionScene, got dict$"):
        log_regional_map(rec, {"center": "r1:2"})
    # a user's report: Viewer.log_regional_map(None) or ("r1:3") only counted an error; a
    # direct call of the wrong type is the caller's mistake, not a logging failure
    warnings: list[str] = []
    viewer = Viewer(rr.RecordingStream("mrslam_test"), warn=warnings.append)
    for wrong, name in ((None, "NoneType"), ("r1:2", "str")):
        with pytest.raises(TypeError, match=rf"^Viewer.log_regional_map: region must be .* got {name}$"):
            viewer.log_regional_map(wrong)  # type: ignore[arg-type]
    viewer.log_regional_map(region)
    assert viewer.errors == 0 and warnings == []
    rec.disconnect()
    poses = rrd_column(path, f"{L.REGIONAL}/poses", "Points2D:positions")
    assert [s for s, _ in poses] == [0, 1] and poses[0][1] == poses[1][1] and len(poses[0][1]) == len(region.poses)


def test_side_by_side_puts_every_component_beside_the_last():
    # mutant (a mutation run): the third component was placed from the second's unshifted box, on top of it
    pos = {"a": np.array([0.0, 0.0]), "b": np.array([10.0, 0.0]), "c": np.array([0.0, 0.0]),
           "d": np.array([10.0, 0.0]), "e": np.array([0.0, 0.0])}
    out = side_by_side([["a", "b"], ["c", "d"], ["e"]], pos, gap=5.0)
    assert [out[k][0] for k in "abcde"] == [0.0, 10.0, 15.0, 25.0, 30.0]


def test_close_redraws_every_robot_where_the_final_map_has_it(tmp_path):
    # between tree refreshes only the submitting robot was redrawn, and close() refreshed the
    # trees alone: the recording's last frame had other robots up to 0.52 m from the final map
    import mrslam
    from mrslam.viz import open_recording

    path = tmp_path / "vp.rrd"
    cfg = mrslam.default_config("victoria_park")
    viewer = Viewer(open_recording(save=path).recording, robots=range(1, 7))
    result = mrslam.replay(cfg, on_step=viewer.on_step)
    viewer.close(disconnect=True)
    assert viewer.errors == 0
    final = result.manager.global_map().poses
    worst = 0.0
    for r in range(1, 7):
        entity = f"{L.robot_path(r)}/references"
        positions = rrd_column(path, entity, "Points2D:positions")[-1][1]
        labels = rrd_column(path, entity, "Points2D:labels")[-1][1]
        for label, (x, y) in zip(labels, positions):
            p = final[MapKey.parse(label)]
            worst = max(worst, math.hypot(x - p.x(), y - p.y()))
    assert worst < 1e-3, worst  # float32 positions


def test_a_closed_viewer_counts_what_it_drops_and_close_takes_a_bool(tmp_path):
    from mrslam.runner import demo_run
    from mrslam.viz import open_recording

    manager, steps = demo_run()
    warnings = []
    viewer = Viewer(open_recording(save=tmp_path / "d.rrd").recording, robots=[1, 2], warn=warnings.append)
    viewer.on_step(steps[0], manager)
    with pytest.raises(TypeError, match="disconnect must be True or False, got 'no'"):
        viewer.close(disconnect="no")  # was taken as True
    viewer.close(disconnect=True)
    assert viewer.errors == 0
    viewer.on_step(steps[1], manager)  # dropped silently before: errors 0, no warning
    viewer.log_regional_map(manager.regional_map("r2:2", hops=1))
    assert viewer.errors == 2 and len(warnings) == 1 and "closed" in warnings[0]
    viewer.close(disconnect=True)  # a second close changes nothing
    assert viewer.errors == 2


@pytest.mark.parametrize("save", [b"/tmp/x.rrd", 123])
def test_open_recording_takes_a_path_only(save):
    from mrslam.viz import open_recording

    with pytest.raises(TypeError, match="save must be a path"):
        open_recording(save=save)  # str() made b"/x" a file named "b'/x'"


def test_a_display_that_does_not_answer_is_no_display(monkeypatch):
    # a stale DISPLAY (ended SSH forwarding, stopped Xvfb) passed can_spawn: the spawned viewer then
    # failed after ~17 s of rerun's retries and log lines
    import socket

    from mrslam.viz import spawn

    listener, number = None, None
    for n in range(40, 200):  # an X-like TCP display: port 6000 + N
        s = socket.socket()
        try:
            s.bind(("127.0.0.1", 6000 + n))
        except OSError:
            s.close()
            continue
        s.listen()
        listener, number = s, n
        break
    assert listener is not None
    try:
        assert spawn.x_display_problem(f"127.0.0.1:{number}.0") is None
        assert spawn.x_display_problem(f"tcp/127.0.0.1:{number}") is None
    finally:
        listener.close()
    why = spawn.x_display_problem(f"127.0.0.1:{number}")
    assert why.startswith(f"the display DISPLAY='127.0.0.1:{number}' does not answer (no X server at 127.0.0.1:"), why
    free = next(n for n in range(900, 1000) if not spawn.Path(f"/tmp/.X11-unix/X{n}").exists())
    assert spawn.x_display_problem(f":{free}") == (
        f"the display DISPLAY=':{free}' does not answer (no X server at /tmp/.X11-unix/X{free})")
    assert "is not an X display" in spawn.x_display_problem("localhost")
    if sys.platform.startswith("linux"):
        monkeypatch.setenv("DISPLAY", f":{free}")
        monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
        assert spawn.can_spawn() == (False, spawn.x_display_problem(f":{free}"))


def test_a_tls_viewer_url_is_checked_for_tcp_only():
    # rerun reads rerun:// as rerun+https:// (TLS): the plain-text gRPC probe refused a live TLS viewer there
    import socket

    from mrslam.viz.spawn import viewer_listening

    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen()
        port = listener.getsockname()[1]
        for scheme in ("rerun", "rerun+https"):
            assert viewer_listening(f"{scheme}://127.0.0.1:{port}/proxy") == (True, ""), scheme
        ok, why = viewer_listening(f"rerun+http://127.0.0.1:{port}/proxy", timeout=0.3)
        assert not ok and "gives no gRPC answer within 0.3 s" in why, why


def test_every_robots_references_follow_the_map_at_every_submission(tmp_path):
    """A loop closure moves the other robots' references too: only the submitting robot was
    redrawn between tree refreshes, and at the end of a Victoria Park step a reference sat
    2.3 m from where the manager had it (and from its own graph edges). Now each reference
    in the recording is within the change threshold of the manager's estimate at every
    submission."""
    import mrslam
    from mrslam.viz.bridge import RESOLUTION

    path = tmp_path / "vp.rrd"
    rec = rr.RecordingStream("mrslam_test")
    rec.save(path, default_blueprint=blueprint())
    viewer = Viewer(rec)
    truth: dict[int, dict[str, np.ndarray]] = {}

    def hook(report, manager):
        viewer.on_step(report, manager)
        truth[report.submission] = {str(k): np.array([manager.estimate(k).x(), manager.estimate(k).y()])
                                    for k in manager.maps}

    mrslam.replay(mrslam.default_config("victoria_park"), on_step=hook)
    viewer.close(disconnect=True)
    assert viewer.errors == 0
    worst = 0.0
    for robot in range(1, 7):
        entity = L.robot_path(robot) + "/references"
        labels = dict(rrd_column(path, entity, "Points2D:labels"))
        logged = dict(rrd_column(path, entity, "Points2D:positions"))
        current = None
        for sub in sorted(truth):
            if sub in logged:
                current = dict(zip(labels.get(sub, current and current.keys()), map(np.array, logged[sub])))
            for key, xy in truth[sub].items():
                if key.startswith(f"r{robot}:"):
                    assert current is not None and key in current, (sub, key)
                    worst = max(worst, float(np.linalg.norm(current[key] - xy)))
    assert worst <= 2 * RESOLUTION, worst


def test_a_cycle_keeps_its_colour_when_others_come_and_go(tmp_path):
    """Cycle hues were spread over the strips in order, so every colour changed whenever the
    number of cycles did (493 of 759 unchanged cycles changed colour over the Victoria Park
    replay): they come from the cycle's key now, the same in every run."""
    from mrslam.viz.log import log_cycles, set_step

    path = tmp_path / "cycles.rrd"
    rec = rr.RecordingStream("mrslam_test")
    rec.save(path)
    tri = [np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]) + i for i in range(3)]
    for step, keys in enumerate([["a b c", "d e f"], ["a b c", "d e f", "g h i"], ["d e f"]]):
        set_step(rec, step, step)
        log_cycles(rec, tri[: len(keys)], keys=keys)
    with pytest.raises(ValueError, match="log_cycles: 1 keys for 2 strips"):
        log_cycles(rec, tri[:2], keys=["a b c"])
    rec.disconnect()
    colours = [list(c) for _, c in rrd_column(path, L.CYCLES, "LineStrips2D:colors")]
    assert colours[0][0] == colours[1][0] and colours[0][1] == colours[1][1] == colours[2][0]
    assert colours[0][0] != colours[0][1]


def test_the_update_time_is_logged_where_the_basis_was_updated_and_each_series_has_its_view(tmp_path):
    """Submissions that fused nothing and closed no loop logged a 0 ms update (the series lay
    flat at 0 under a few spikes), and the three series, hundreds of cycles, kilometres of
    weight and milliseconds, shared one view, where the last two are unreadable."""
    import mrslam

    path = tmp_path / "vp.rrd"
    rec = rr.RecordingStream("mrslam_test")
    rec.save(path, default_blueprint=blueprint())
    viewer = Viewer(rec)
    reports = []

    def hook(report, manager):
        viewer.on_step(report, manager)
        reports.append(report)

    mrslam.replay(mrslam.default_config("victoria_park"), on_step=hook)
    viewer.close(disconnect=True)
    updated = {r.submission for r in reports if r.timings["basis"] > 0}
    assert 0 < len(updated) < len(reports)  # both kinds of submission happen
    logged = rrd_column(path, L.SERIES_UPDATE, "Scalars:scalars")
    assert {s for s, _ in logged} == updated
    assert all(v[0] > 0 for _, v in logged)
    assert len(rrd_column(path, L.SERIES_SIZE, "Scalars:scalars")) == len(reports)
    series = blueprint().root_container.contents[1].contents[1]
    assert [str(v.origin) for v in series.contents] == [L.SERIES_SIZE, L.SERIES_WEIGHT, L.SERIES_UPDATE]



# --- the ground truth over the map (synthetic parks) ----------------------------------------


def test_truth_overlay_fits_each_graph_on_its_own_and_skips_maps_without_truth():
    from mrslam.viz.scene import truth_overlay

    rng = np.random.default_rng(3)
    truth = {f"a{i}": (*rng.uniform(0, 50, 2), 0.0) for i in range(5)}
    truth.update({f"b{i}": (*rng.uniform(0, 50, 2), 0.0) for i in range(4)})
    # graph A is the truth turned by 0.7 rad and moved, graph B moved elsewhere; b3 a bit off
    c, s_ = np.cos(0.7), np.sin(0.7)
    poses = {k: (c * x - s_ * y + 100.0, s_ * x + c * y - 20.0, 0.7) for k, (x, y, _) in truth.items() if k[0] == "a"}
    poses.update({k: (x - 300.0, y + 5.0, 0.0) for k, (x, y, _) in truth.items() if k[0] == "b"})
    poses["b3"] = (poses["b3"][0] + 0.8, poses["b3"][1], 0.0)
    poses["c0"] = (0.0, 0.0, 0.0)  # no truth: not drawn
    truth["d0"] = poses["d0"] = (1.0, 2.0, 0.0)  # the only map of its graph: fits exactly, left out
    graph_of = {k: k[0] for k in poses}
    keys, xy, segments = truth_overlay(poses, truth, graph_of)
    assert sorted(keys) == sorted(k for k in truth if k != "d0")
    from mrslam.evaluation import map_accuracy

    rms = float(np.sqrt(np.mean(np.sum((segments[:, 1] - segments[:, 0]) ** 2, axis=1))))
    assert rms == pytest.approx(map_accuracy(poses, truth, graph_of).rmse, rel=1e-9)
    err = {k: float(np.hypot(*(seg[1] - seg[0]))) for k, seg in zip(keys, segments)}
    assert max(err[k] for k in keys if k[0] == "a") < 1e-9  # a rigid motion of the truth fits exactly
    assert 0.5 < err["b3"] < 0.8 and all(0 < err[k] < 0.3 for k in ("b0", "b1", "b2"))  # the fit spreads b3's error
    for k, p, seg in zip(keys, xy, segments):
        assert np.allclose(seg[0], poses[k][:2]) and np.allclose(seg[1], p)
    # one graph for all: the two frames cannot both fit, and every error is large
    _, _, together = truth_overlay(poses, truth)
    assert min(float(np.hypot(*(seg[1] - seg[0]))) for seg in together) > 1.0
    with pytest.raises(ValueError, match=r"^truth_overlay: the true pose of a0 must be three finite numbers"):
        truth_overlay(poses, {**truth, "a0": (np.nan, 0.0, 0.0)}, graph_of)
    with pytest.raises(ValueError, match=r"^truth_overlay: pose a1 has no graph in graph_of$"):
        truth_overlay(poses, truth, {k: g for k, g in graph_of.items() if k != "a1"})
    assert truth_overlay({}, truth)[1].shape == (0, 2) and truth_overlay({}, truth)[2].shape == (0, 2, 2)


def test_a_synthetic_replay_draws_its_ground_truth_and_the_error_the_summary_reports(tmp_path):
    """The map's error (summary map_error_rmse) was a number only: the recording now draws the
    true map references, fitted per graph, with a segment from each estimate to its true place;
    at the end those segments give the summary's error. Victoria Park has no truth: nothing drawn."""
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "mrslam", "replay", "synthetic", "--viewer", "none", "--save", "s.rrd",
                          "--json", "s.json", "--quiet"], cwd=tmp_path, capture_output=True, text=True, timeout=600,
                         stdin=subprocess.DEVNULL)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "viewer: logging" not in out.stderr  # no step's logging failed
    summary = json.loads((tmp_path / "s.json").read_text())["summary"]
    assert "viewer_errors" not in summary
    rows = rrd_column(tmp_path / "s.rrd", L.TRUTH_ERRORS, "LineStrips2D:strips")
    assert len(rows) > 10  # redrawn as the estimates move
    segments = np.array(rows[-1][1], dtype=float)
    assert len(segments) == summary["maps"]
    rmse = float(np.sqrt(np.mean(np.sum((segments[:, 1] - segments[:, 0]) ** 2, axis=1))))
    assert rmse == pytest.approx(summary["map_error_rmse"], rel=1e-4)  # float32 in the recording
    labels = rrd_column(tmp_path / "s.rrd", L.TRUTH, "Points2D:labels")[-1][1]
    assert len(labels) == summary["maps"] and all(t.endswith(" (truth)") for t in labels)

    out = subprocess.run([sys.executable, "-m", "mrslam", "replay", "--steps", "2", "--viewer", "none", "--save", "v.rrd",
                          "--quiet"], cwd=tmp_path, capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL)
    assert out.returncode == 0, out.stderr[-2000:]
    assert not any("truth" in c["entity"] for c in rrd_chunks(tmp_path / "v.rrd"))


def test_viewer_truth_is_checked_where_it_is_given_and_a_stream_without_truth_clears_it():
    """A review: on_start took any truth (a list, an array), and a bad value then failed the
    logging of every step after the truth was drawn; a stream without truth kept the old one."""
    from types import SimpleNamespace

    rec = rr.RecordingStream("mrslam_test")
    with pytest.raises(TypeError, match=r"^Viewer: truth must be None or a mapping of map keys to true poses, got 5 \(int\)"):
        Viewer(rec, truth=5)
    with pytest.raises(ValueError, match=r"^Viewer: the true pose of r1:0 must be three finite numbers"):
        Viewer(rec, truth={MapKey(1, 0): ("x", 0.0, 0.0)})
    viewer = Viewer(rec, truth={MapKey(1, 0): (1.0, 2.0, 0.5)})
    assert viewer.truth == {MapKey(1, 0): (1.0, 2.0, 0.5)}
    for bad, exc in ((np.zeros((2, 3)), TypeError), ([(0.0, 0.0, 0.0)], TypeError), ({MapKey(1, 0): (np.inf, 0, 0)}, ValueError)):
        with pytest.raises(exc, match=r"^Viewer.on_start: "):
            viewer.on_start(SimpleNamespace(truth=bad))
    viewer.on_start(SimpleNamespace(truth={}))  # Victoria Park's stream has none
    assert viewer.truth is None
    viewer.on_start(SimpleNamespace())
    assert viewer.truth is None


def test_without_root_of_the_truth_is_drawn_for_the_maps_of_the_last_full_read():
    """A review: without manager.root_of the graphs come from the last full read, which lacks
    the maps submitted since: truth_overlay raised a bare KeyError and every such step's
    logging failed (25 of the synthetic replay's 80)."""
    import mrslam
    from mrslam.protocol import load_stream

    class NoRootOf:
        def __init__(self, manager):
            self._m = manager

        def __getattr__(self, name):
            if name == "root_of":
                raise AttributeError(name)
            return getattr(self._m, name)

    cfg = mrslam.default_config("synthetic")
    stream = load_stream(cfg, max_steps=6)
    viewer = Viewer(rr.RecordingStream("mrslam_test"))
    mrslam.replay(cfg, stream=stream, on_start=viewer.on_start, on_step=lambda r, m: viewer.on_step(r, NoRootOf(m)))
    assert viewer.truth and viewer.errors == 0


def test_a_region_around_a_fused_map_names_the_map_asked_for_and_its_node(tmp_path):
    # demo_run fuses r2:1 into r1:1: the centre's label (and the CLI's title) said
    # "centre r1:1" only, so a user who asked for r2:1 could not find it
    from mrslam.cli import regional_table
    from mrslam.runner import demo_run

    manager, _ = demo_run()
    region = manager.regional_map("r2:1", hops=1, covariances=False)
    assert (str(region.center), str(region.asked)) == ("r1:1", "r2:1")
    scene = build_region_scene(region)
    assert (scene.center, scene.asked, scene.center_label) == ("r1:1", "r2:1", "centre r2:1 (fused into r1:1)")
    path = tmp_path / "fused.rrd"
    rec = rr.RecordingStream("mrslam_test")
    rec.save(path)
    log_regional_map(rec, region)
    rec.disconnect()
    assert [v for _, v in rrd_column(path, f"{L.REGIONAL}/center", "Points2D:labels")] == [["centre r2:1 (fused into r1:1)"]]
    assert regional_table(region).title.plain == "regional map around r2:1 (fused into basis node r1:1)"
    # a map that is its own node: one name, as before
    own = manager.regional_map("r2:2", hops=1, covariances=False)
    assert (own.asked, build_region_scene(own).asked, build_region_scene(own).center_label) == (own.center, None, "centre r2:2")
    assert regional_table(own).title.plain == "regional map around r2:2"


def test_the_viewer_client_class_is_found_without_a_deprecation_warning():
    """rerun-sdk 0.46 deprecated ``rerun.experimental.ViewerClient`` (importing it warns, and
    it "will be removed in a future release") for ``rerun.Viewer``: render() and
    scripts/screenshot.py take whichever the installed rerun has, without the warning."""
    import warnings

    from mrslam.viz.render import viewer_client_class

    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        cls = viewer_client_class()
    for method in ("connect", "open", "get_state", "set_time", "take_screenshot"):
        assert callable(getattr(cls, method)), method
    assert cls is getattr(rr, "Viewer", cls)
