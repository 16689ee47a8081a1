"""Tests added by a mutation-testing review of mrslam.viz (scene, log, layout) and mrslam.cli.

Each test names the hand-made mutant it kills (module:line, change); every one fails
on that mutant and passes on the original. Real gtsam poses, a real CycleBasis,
real rerun recordings read back with rerun's own reader; no mocks of either.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
gtsam = pytest.importorskip("gtsam")

from mrslam.keys import MapKey
from mrslam.mcb import CycleBasis
from mrslam.reports import GlobalMap
from mrslam.viz import layout as L
from mrslam.viz.scene import build_scene, side_by_side


# --- a small real scene: two graphs, twelve maps of robot 1, a chord, a fused node, an orphan tree ----

R1 = [MapKey(1, i) for i in range(12)]
R2 = [MapKey(2, i) for i in range(3)]


def _world():
    basis = CycleBasis()
    basis.add_node(R1[0])
    for parent, child in zip(R1, R1[1:]):
        basis.add_node(child, parent=parent, weight=10.0)
    basis.add_edge(R1[0], R1[3], 2.5)  # a loop closure: one cycle r1:0-1-2-3, weight 32.5
    basis.add_node(R2[0])  # robot 2: a graph of its own, not fused with robot 1's
    for parent, child in zip(R2, R2[1:]):
        basis.add_node(child, parent=parent, weight=10.0)
    poses = {k: gtsam.Pose2(10.0 * k.index, 3.0 * (k.index == 3), 0.0) for k in R1}
    poses.update({k: gtsam.Pose2(500.0 + 10.0 * k.index, 50.0, 0.1) for k in R2})
    graph_of = {**dict.fromkeys(R1, R1[0]), **dict.fromkeys(R2, R2[0])}
    landmarks = {0: np.array([5.0, 5.0]), 1: np.array([505.0, 55.0]), 2: np.array([1.0, -1.0])}
    world = GlobalMap(poses, landmarks, graph_of, {0: R1[0], 1: R2[0]})  # tree 2: in no graph
    members = {n: frozenset({n}) for n in basis.graph()}
    members[R2[1]] = frozenset({R2[1], MapKey(2, 7)})  # r2:7 was fused into r2:1
    return world, basis, members


def _xy(world, key):
    p = world.poses[key]
    return [p.x(), p.y()]


def test_a_robots_trajectory_runs_in_map_order_past_ten_maps():
    # mutant scene.py:94 keys.sort(key=str): r1:10 and r1:11 drawn between r1:1 and r1:2
    world, basis, members = _world()
    keys, pts = build_scene(world, basis, members).trajectories[1]
    assert keys == R1
    assert pts[:, 0].tolist() == [10.0 * i for i in range(12)]


def test_side_by_side_places_a_component_by_its_own_left_edge():
    # mutant scene.py:210 shift = x_next (not x_next - lo[0]): a component not starting at x=0 lands off its slot
    pos = {"a": np.array([0.0, 0.0]), "b": np.array([10.0, 0.0]), "c": np.array([50.0, 7.0]), "d": np.array([60.0, 7.0])}
    out = side_by_side([["a", "b"], ["c", "d"]], pos, gap=5.0)
    assert {k: v.tolist() for k, v in out.items()} == {
        "a": [0.0, 0.0], "b": [10.0, 0.0], "c": [15.0, 7.0], "d": [25.0, 7.0]}


def test_the_world_graph_and_fused_rings_are_drawn_where_the_maps_are():
    # the side-by-side layout is for the graph view only; over the map, every segment and ring
    # sits on the poses of the global map.
    # mutant scene.py:310 branch_segments from gpos: robot 2's branches shifted 370 m off its maps
    # mutant scene.py:311 chord_segments from the branches: the loop closure not drawn, branches drawn thick
    # mutant scene.py:313 fused_xy from gpos: robot 2's fused node ringed where no map is
    world, basis, members = _world()
    scene = build_scene(world, basis, members)
    want_branches = sorted([_xy(world, u), _xy(world, v)] for u, v in zip(R1, R1[1:])) + sorted(
        [_xy(world, u), _xy(world, v)] for u, v in zip(R2, R2[1:]))
    assert sorted(scene.branch_segments.tolist()) == sorted(want_branches)
    chords = scene.chord_segments.tolist()
    assert len(chords) == 1 and sorted(chords[0]) == sorted([_xy(world, R1[0]), _xy(world, R1[3])])
    assert scene.fused_nodes == [R2[1]] and scene.fused_xy.tolist() == [_xy(world, R2[1])]
    # ... while the graph view does lay robot 2's graph out beside robot 1's
    node_xy = dict(zip(scene.node_ids, scene.node_xy.tolist()))
    assert node_xy["r2:0"][0] == node_xy["r1:11"][0] + 20.0


def test_graph_view_nodes_are_coloured_by_robot_and_cycles_labelled_by_weight():
    # mutant scene.py:318 node_robot all 1: robot 2's nodes drawn in robot 1's colour
    # mutant scene.py:315 cycle label "w=<node count>" instead of the cycle's weight
    world, basis, members = _world()
    scene = build_scene(world, basis, members)
    assert dict(zip(scene.node_ids, scene.node_robot.tolist())) == {str(k): k.robot for k in R1 + R2}
    assert scene.cycle_labels == ["w=32.5"]


def test_a_tree_in_no_graph_is_of_no_robot():
    # mutant scene.py:290 a tree missing from landmark_graph gets robot 1 (coloured as robot 1's, not "unknown")
    world, basis, members = _world()
    scene = build_scene(world, basis, members)
    assert dict(zip(scene.landmark_ids.tolist(), scene.landmark_robot.tolist())) == {0: 1, 1: 2, 2: 0}


# --- mrslam.viz.log: what each log_* function writes, read back from the .rrd -------------------------

from dataclasses import replace

from test_viz import rrd_column

from mrslam.reports import FusionCandidate
from mrslam.viz import log as V
from mrslam.viz.scene import RegionScene


def _rgba(rgb) -> int:
    """A colour as rerun stores it: 0xRRGGBBAA."""
    r, g, b = rgb
    return (r << 24) | (g << 16) | (b << 8) | 255


def _recording(tmp_path, name="t.rrd"):
    path = tmp_path / name
    rec = rr.RecordingStream("mrslam_test")
    rec.save(path)
    V.set_step(rec, 0, 0)
    return rec, path


def _last(path, entity, component):
    rows = rrd_column(path, entity, component)
    assert rows, (entity, component)
    return rows[-1][1]


def test_static_annotations_name_and_colour_every_robot_and_the_unknown_class(tmp_path):
    # mutant log.py:92 the class-0 "unknown" annotation dropped (trees in no graph lose their grey)
    # mutant log.py:91 each robot annotated with the next robot's colour
    rec, path = _recording(tmp_path)
    V.log_static(rec, robots=[2, 1, 2])
    rec.disconnect()
    (context,) = rrd_column(path, L.WORLD, "AnnotationContext:context")
    infos = {e["class_id"]: e["class_description"]["info"] for e in context[1][0]}
    assert {i: (v["label"], v["color"]) for i, v in infos.items()} == {
        1: ("robot 1", _rgba(L.robot_color(1))),
        2: ("robot 2", _rgba(L.robot_color(2))),
        0: ("unknown", _rgba((200, 200, 200))),
    }


def test_robots_and_trees_carry_their_robot_class_and_map_keys(tmp_path):
    # mutant log.py:151 trajectory strips without class_ids: every robot drawn in the default colour
    # mutant log.py:154 references without labels: hovering a point no longer names its map
    # mutant log.py:176 trees without class_ids: not coloured by graph
    world, basis, members = _world()
    scene = build_scene(world, basis, members)
    rec, path = _recording(tmp_path)
    V.log_robots(rec, scene)
    V.log_landmarks(rec, scene)
    rec.disconnect()
    for robot, keys in ((1, R1), (2, R2)):
        entity = L.robot_path(robot)
        assert _last(path, f"{entity}/trajectory", "LineStrips2D:class_ids") == [robot]
        assert _last(path, f"{entity}/references", "Points2D:labels") == [str(k) for k in keys]
        assert _last(path, f"{entity}/references", "Points2D:class_ids") == [robot]
    assert _last(path, L.LANDMARKS, "Points2D:class_ids") == [1, 2, 0]
    assert _last(path, L.LANDMARKS, "Points2D:labels") == ["tree 0", "tree 1", "tree 2"]


def test_world_chords_are_orange_and_cycles_carry_their_weight_labels(tmp_path):
    # mutant log.py:199 chords over the map drawn grey like the branches
    # mutant log.py:231 cycle strips logged without their "w=..." labels
    world, basis, members = _world()
    scene = build_scene(world, basis, members)
    rec, path = _recording(tmp_path)
    V.log_world_graph(rec, scene)
    V.log_cycles(rec, scene.cycle_strips, scene.cycle_labels)
    rec.disconnect()
    assert _last(path, L.WORLD_CHORDS, "LineStrips2D:colors") == [_rgba(L.CHORD_COLOR)]
    assert _last(path, L.WORLD_BRANCHES, "LineStrips2D:colors") == [_rgba((170, 170, 170))]
    assert _last(path, L.WORLD_FUSED, "Points2D:labels") == ["r2:1"]
    assert _last(path, L.CYCLES, "LineStrips2D:labels") == ["w=32.5"]


def _edges(path, entity):
    return sorted((e["first"], e["second"]) for e in _last(path, entity, "GraphEdges:edges"))


def test_graph_view_arrows_are_the_directed_tree_and_plain_lines_the_chords(tmp_path):
    # mutant log.py:257 branches logged as an undirected graph: no arrows from the root
    # mutant log.py:262 the chord entity given the tree's branches: loop closures missing from the view
    # mutant log.py:252 fused nodes not painted in the fused colour
    world, basis, members = _world()
    scene = build_scene(world, basis, members)
    rec, path = _recording(tmp_path)
    V.log_graph_view(rec, scene)
    rec.disconnect()
    graph_type = rr.components.GraphType
    assert _last(path, L.GRAPH_BRANCHES, "GraphEdges:graph_type") == [graph_type.Directed.value]
    assert _last(path, L.GRAPH_CHORDS, "GraphEdges:graph_type") == [graph_type.Undirected.value]
    assert _edges(path, L.GRAPH_BRANCHES) == sorted(
        [(str(u), str(v)) for u, v in zip(R1, R1[1:])] + [(str(u), str(v)) for u, v in zip(R2, R2[1:])])
    assert _edges(path, L.GRAPH_CHORDS) == [("r1:0", "r1:3")]
    ids = _last(path, L.GRAPH_BRANCHES, "GraphNodes:node_ids")
    colors = dict(zip(ids, _last(path, L.GRAPH_BRANCHES, "GraphNodes:colors")))
    radii = dict(zip(ids, _last(path, L.GRAPH_BRANCHES, "GraphNodes:radii")))
    assert colors["r2:1"] == _rgba(L.FUSED_COLOR) and radii["r2:1"] == 5.0
    assert colors["r2:0"] == _rgba(L.robot_color(2)) and colors["r1:5"] == _rgba(L.robot_color(1))
    assert radii["r1:5"] == 3.0


def test_graph_view_nodes_of_no_robot_are_grey(tmp_path):
    # mutant log.py:66 _colors without the robot-0 case: nodes of no robot took the last palette colour
    basis = CycleBasis()  # int nodes: keys that name no robot (str keys hit the bug of the last test)
    basis.add_node(10)
    basis.add_node(11, parent=10, weight=1.0)
    world = GlobalMap({10: gtsam.Pose2(0, 0, 0), 11: gtsam.Pose2(1, 0, 0)}, {}, {10: 10, 11: 10}, {})
    rec, path = _recording(tmp_path)
    V.log_graph_view(rec, build_scene(world, basis))
    rec.disconnect()
    assert _last(path, L.GRAPH_BRANCHES, "GraphNodes:colors") == [_rgba((200, 200, 200))] * 2


def test_the_update_time_series_is_in_milliseconds(tmp_path):
    # mutant log.py:286 the update time logged in seconds under series/basis/update_ms
    rec, path = _recording(tmp_path)
    V.log_basis_series(rec, cycles=4, weight=12.5, update_seconds=0.0015)
    rec.disconnect()
    assert _last(path, L.SERIES_UPDATE, "Scalars:scalars") == pytest.approx([1.5])
    assert _last(path, L.SERIES_SIZE, "Scalars:scalars") == [4.0]
    assert _last(path, L.SERIES_WEIGHT, "Scalars:scalars") == [12.5]


def test_events_log_rejections_as_warnings_with_chi2_and_graph_fusions_the_right_way_round(tmp_path):
    # mutant log.py:309 rejected candidates not logged at all
    # mutant log.py:311 the chi2 value dropped from the line
    # mutant log.py:313 rejections logged at INFO like acceptances
    # mutant log.py:321 "graph fusion: <kept> into <absorbed>" (roots swapped)
    from mrslam.runner import demo_run

    _, steps = demo_run()
    step = steps[3]  # r2:0 joined the two graphs
    (gf,) = step.graph_fusions
    rejected = FusionCandidate(MapKey(1, 2), MapKey(2, 0), "cross-graph", 4, 0.2, 40.0, 11.34, "rejected", "chi2 too large")
    pending = FusionCandidate(MapKey(1, 0), MapKey(2, 0), "cross-graph", 3, 0.1, None, None, "pending", "waiting")
    accepted = [c for c in step.candidates if c.decision == "accepted"]
    report = replace(step, candidates=tuple(accepted) + (rejected, pending))
    rec, path = _recording(tmp_path)
    V.log_events(rec, report)
    rec.disconnect()
    texts = [v[0] for _, v in rrd_column(path, L.EVENTS, "TextLog:text")]
    levels = [v[0] for _, v in rrd_column(path, L.EVENTS, "TextLog:level")]
    assert len(texts) == len(accepted) + 2  # no line for the pending candidate
    lines = dict(zip(texts, levels))
    assert lines["rejected: r1:2 ~ r2:0 (cross-graph, 4 trees chi2=40.00/11.34) chi2 too large"] == "WARN"
    assert all(lines[t] == "INFO" for t in texts if t.startswith("accepted"))
    # each accepted line says what the candidate became (the log did not tell a fusion of two
    # maps from a loop closure: an accepted fusion's reason is empty)
    assert sorted(t.split(":")[0] for t in texts if t.startswith("accepted")) == sorted(
        f"accepted {c.action}" for c in accepted
    )
    assert {c.action for c in accepted} <= {"fusion", "loop closure"} and accepted
    assert lines[f"graph fusion: {gf.absorbed_root} into {gf.kept_root} ({len(gf.pairs)} pairs)"] == "INFO"
    assert str(gf.kept_root) == "r1:0" and str(gf.absorbed_root) == "r2:0"


def test_the_regional_centre_is_drawn_at_the_centre(tmp_path):
    # mutant log.py:376 the centre marker drawn at the region's first pose
    region = RegionScene("r1:1", np.array([[40.0, 0.0]]), ["r1:0", "r1:1"],
                         np.array([[0.0, 0.0], [40.0, 0.0]]), np.array([[20.0, 5.0]]), [])
    rec, path = _recording(tmp_path)
    V.log_regional_map(rec, region)
    rec.disconnect()
    assert _last(path, f"{L.REGIONAL}/center", "Points2D:positions") == [[40.0, 0.0]]
    assert _last(path, f"{L.REGIONAL}/center", "Points2D:labels") == ["centre r1:1"]
    assert _last(path, f"{L.REGIONAL}/poses", "Points2D:labels") == ["r1:0", "r1:1"]


# --- mrslam.viz.layout ---------------------------------------------------------------------------------


def test_the_blueprint_opens_on_the_step_timeline_with_every_panel_shown():
    # mutant layout.py:147 the time panel opens on the submission timeline instead of the protocol step
    # mutant layout.py:147 the time panel starts collapsed
    # mutant layout.py:148 collapse_panels=True: the blueprint, selection and time panels hidden
    bp = L.blueprint()
    assert bp.time_panel.timeline == L.STEP_TIMELINE == "step"
    assert bp.time_panel.state == "expanded"
    assert bp.collapse_panels is False
    assert bp.root_container.column_shares == [3, 2]  # the map view wider than the graph/series column


def test_highlight_colours_are_distinct_from_each_other_and_from_the_branches():
    # mutant layout.py:87 CHORD_COLOR = the branches' grey: loop closures indistinguishable from the tree
    # mutant layout.py:88 FUSED_COLOR = the chords' orange: fused rings lost among the chords
    branch_grey, unknown_grey = (170, 170, 170), (200, 200, 200)
    colours = [L.CHORD_COLOR, L.FUSED_COLOR, L.REGIONAL_COLOR, branch_grey, unknown_grey]
    assert len(set(colours)) == len(colours)
    assert L.CHORD_COLOR not in [L.robot_color(r) for r in range(1, 11)]


# --- mrslam.cli -------------------------------------------------------------------------------------------

import os
import stat

from mrslam import cli
from mrslam.errors import MrslamError
from test_viz import free_ports


def _table_text(summary) -> str:
    from rich.console import Console

    console = Console(width=160, record=True)
    console.print(cli.summary_table(summary))
    return console.export_text()


def test_summary_values_keep_a_decimal_up_to_a_trillion_and_negative_ones_too():
    # mutant cli.py:247 the 0.1 format only below 1e10: 5e10 read "5e+10"
    # mutant cli.py:245 `value < 1e4` without abs(): -22110.53 read "-22110.530" (a thousandth too many)
    text = _table_text({"basis_weight": 5.0e10, "drift": -22110.53, "small": -0.01234})
    assert "50000000000.0" in text and "e+10" not in text, text
    assert "-22110.5" in text and "-22110.53" not in text, text
    assert "-0.012" in text, text


def test_a_staged_output_that_is_new_gets_the_mode_of_a_file_written_directly(tmp_path):
    # mutant cli.py:383 a new --save/--json/--g2o file created 0o600 (mkstemp's mode), not 0o666 & ~umask
    old = os.umask(0o022)
    try:
        target = tmp_path / "new.json"
        with cli._StagedSave(str(target), "--json", ".json") as staged:
            assert staged.path != str(target)
            Path(staged.path).write_text("{}")
            staged.commit()
    finally:
        os.umask(old)
    assert stat.S_IMODE(target.stat().st_mode) == 0o644
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new.json"]


def test_a_commit_that_fails_is_one_error_and_leaves_no_hidden_file(tmp_path):
    # mutant cli.py:395 the hidden ".mrslam-*.partial" file left behind when moving it into place failed
    target = tmp_path / "out.rrd"
    with cli._StagedSave(str(target)) as staged:
        Path(staged.path).write_bytes(b"recording")
        target.mkdir()  # the target became a non-empty folder meanwhile: os.replace fails
        (target / "keep").write_text("x")
        with pytest.raises(MrslamError, match=r"^cannot write --save .*out\.rrd: "):
            staged.commit()
        assert sorted(p.name for p in tmp_path.iterdir()) == ["out.rrd"]  # already gone before __exit__
    assert (target / "keep").read_text() == "x"


def test_a_single_verify_mismatch_makes_the_exit_code_1(monkeypatch, capsys):
    # mutant cli.py:676 `mismatches > 1`: one mismatch in the whole replay exited 0
    import mrslam.runner as runner

    real = runner.verify_basis
    calls = []

    def once_wrong(manager, rel_tol=1e-11):
        calls.append(1)
        same_weight, same_cycles = real(manager, rel_tol)
        return (False if len(calls) == 1 else same_weight), same_cycles

    monkeypatch.setattr(runner, "verify_basis", once_wrong)
    assert cli.main(["replay", "synthetic", "--viewer", "none", "--verify", "--steps", "1", "--quiet"]) == 1
    assert len(calls) > 1
    assert "verify: 1 basis mismatches against the batch algorithm" in capsys.readouterr().err


def test_an_abbreviated_debug_option_still_shows_the_traceback(tmp_path, capsys):
    # mutant cli.py:817 only the literal "--debug" in argv counted: argparse's "--deb" set args.debug, ignored
    missing = tmp_path / "nope.toml"
    assert cli.main(["replay", str(missing), "--viewer", "none", "--deb"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("Traceback (most recent call last):") and "not found" in err, err


def test_serve_and_spawn_may_take_the_last_port_for_the_viewer():
    # mutant cli.py:433 `spawn_port >= 65535`: --grpc-port 65534 refused, though the viewer's 65535 is a port
    from mrslam.viz.spawn import port_in_use

    (web,) = free_ports(1)
    if port_in_use(65534) or port_in_use(65535) or port_in_use(web):
        pytest.skip("a port this test names is taken on this machine")
    args = cli.build_parser().parse_args(
        ["replay", "--serve", "--viewer", "spawn", "--grpc-port", "65534", "--web-port", str(web)])
    cli._check_viewer(args)  # no error: nothing is started by the check
    args = cli.build_parser().parse_args(
        ["replay", "--serve", "--viewer", "spawn", "--grpc-port", "65535", "--web-port", str(web)])
    with pytest.raises(MrslamError, match=r"needs port 65536 \(--grpc-port \+ 1\), beyond 65535"):
        cli._check_viewer(args)


# --- a bug found on the way (not a mutant), fixed: str and tuple keys have an .index method ----------


def test_trajectories_and_build_scene_take_keys_that_are_not_map_keys():
    from mrslam.viz.scene import trajectories

    # a TypeError: getattr(k, "index", 0) is a bound method for a str or tuple key
    pos = {"r1:10": np.array([2.0, 0.0]), "r1:0": np.array([0.0, 0.0]), "r1:2": np.array([1.0, 0.0])}
    keys, pts = trajectories(pos)[1]  # robot_of reads them as robot 1; in map order, not text order
    assert keys == ["r1:0", "r1:2", "r1:10"] and pts.tolist() == [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]
    keys, _ = trajectories({("b", 2): np.ones(2), ("a", 1): np.zeros(2)})[0]  # of no robot: robot 0
    assert keys == [("a", 1), ("b", 2)]  # in text order
    basis = CycleBasis()  # build_scene over a basis of text nodes, as the scene's doctests use
    basis.add_node("a")
    basis.add_node("b", parent="a", weight=1.0)
    world = GlobalMap({"a": gtsam.Pose2(), "b": gtsam.Pose2(1, 0, 0)}, {}, {"a": "a", "b": "a"})
    assert sorted(build_scene(world, basis).trajectories[0][0]) == ["a", "b"]
