"""MapManager: gaps a mutation run of mrslam/manager.py found.

Each test names the mutant it kills (the code it guards was changed and no other test noticed);
each passes on the real code and fails on its mutant. Small hand-built maps, real gtsam, seeded.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import gtsam
import numpy as np
import pytest

from mrslam.errors import SubmitError
from mrslam.keys import MapKey
from mrslam.manager import MAX_COORDINATE, MapManager
from test_manager import _PAIR_COV, _raise_after, _tiny, _tiny_map, snapshot


def _two_robots():
    mgr = MapManager(SimpleNamespace(), robots=[1, 2, 3])
    mgr.submit(_tiny(1, 0, [1, 1], 1, to_next=(10.0, 0.0, 0.0)))
    mgr.submit(_tiny(1, 1, [2, 2], 2))
    mgr.submit(_tiny(2, 0, [3, 3], 3))
    return mgr


# ------------------------------------------------------------------ cross-graph pairs
def test_a_repeated_cross_graph_pair_is_not_its_own_agreeing_partner():
    """mutant pair_same: without `(p.a, p.b) == (q.a, q.b) -> None` in _pair_chi2, the same match
    proposed twice agreed with itself and fused the two graphs from one pair of maps."""
    mgr = _two_robots()
    z = np.array([5.0, 5.0, 0.0])
    first = mgr.propose_fusion("r1:0", "r2:0", z, _PAIR_COV)
    again = mgr.propose_fusion("r1:0", "r2:0", z, _PAIR_COV)
    assert (first.decision, again.decision) == ("pending", "pending")
    assert len(mgr.graphs()) == 2 and len(mgr.pending) == 2


def test_a_pair_seen_from_the_absorbed_graph_is_turned_round_with_its_covariance():
    """mutant inverse_cov_id: turning a pair round (bTa from aTb) kept its covariance as it was; the
    covariance of T^-1 is Ad(T) C Ad(T)^T, which the fusion factor r1:0-r2:0 must carry."""
    mgr = MapManager(SimpleNamespace(fusion=SimpleNamespace(min_paired_nodes=1)), robots=[1, 2])
    mgr.submit(_tiny(1, 0, [1, 1], 1))
    mgr.submit(_tiny(2, 0, [3, 3], 3))
    z = gtsam.Pose2(4.0, -3.0, 0.7)  # aTb with a = r2:0: proposed from the absorbed graph's side
    cov = np.diag([0.3, 0.1, 0.02]) ** 2
    c = mgr.propose_fusion("r2:0", "r1:0", np.array([z.x(), z.y(), z.theta()]), cov)
    assert (c.decision, c.reason) == ("accepted", "graph fusion") and mgr.graphs() == (MapKey(1, 0),)
    (f,) = [f for f in mgr.factors.values() if f.kind == "fusion"]
    assert (f.a, f.b) == (MapKey(1, 0), MapKey(2, 0))
    assert gtsam.Pose2(*f.measured).equals(z.inverse(), 1e-12)
    A = z.AdjointMap()
    assert np.allclose(f.covariance, A @ cov @ A.T, rtol=1e-12, atol=1e-15)


# ------------------------------------------------------------------ submission checks
_FAR = 2 * MAX_COORDINATE


@pytest.mark.parametrize(
    "change, needle",
    [
        # mutant to_next_x_only: only |x| was compared with MAX_COORDINATE, not the translation's length
        (dict(to_next=gtsam.Pose2(0.0, _FAR, 0.0)), r"to_next translation .* exceeds 1e\+06 m"),
        # mutant trees_far_x: the distance of a tree from the reference was hypot(x, x)
        (dict(trees=np.array([[0.0, _FAR]])), r"a tree lies more than 1e\+06 m"),
        # mutant traj_abs: max(x, y) instead of max(|x|, |y|): a pose far on the negative side passed
        (dict(trajectory=np.array([[0.0, 0.0, 0.0], [-_FAR, 0.0, 0.0]])), r"a trajectory pose lies more than 1e\+06 m"),
    ],
    ids=["to_next along y", "tree along y", "trajectory pose at -x"],
)
def test_far_values_in_any_direction_are_refused(change, needle):
    mgr = MapManager(SimpleNamespace(), robots=[1])
    with pytest.raises(SubmitError, match=needle):
        mgr.submit(dataclasses.replace(_tiny(1, 0, [1, 1], 1), **change))
    assert mgr.submissions == 0 and not mgr.maps


def test_a_map_that_did_not_move_and_a_first_heading_of_two_pi_are_accepted():
    """mutant dist_pos: `d >= 0` became `d > 0` (distance 0 refused); mutant traj_wrap: row 0's
    heading was compared with 0 unwrapped, so 2*pi (the same heading) was refused."""
    mgr = MapManager(SimpleNamespace(), robots=[1])
    mgr.submit(dataclasses.replace(_tiny(1, 0, [1, 1], 1), distance=0.0))
    traj = np.array([[0.0, 0.0, 2 * np.pi], [1.0, 0.0, 0.0]])
    mgr.submit(dataclasses.replace(_tiny(1, 1, [2, 2], 2), trajectory=traj))
    assert mgr.submissions == 2 and mgr.maps[MapKey(1, 0)].distance == 0.0


def test_the_stored_to_next_is_not_the_callers_pose():
    """mutant to_next_alias: _validate kept the caller's Pose2 in the stored map, so writing into it
    (Pose2.deserialize) changed what `maps` hands out."""
    m = _tiny(1, 0, [1, 1], 1, to_next=(3.0, 0.0, 0.0))
    mgr = MapManager(SimpleNamespace(), robots=[1])
    mgr.submit(m)
    m.to_next.deserialize(gtsam.Pose2(-7.0, 1.0, 0.5).serialize())
    assert mgr.maps[MapKey(1, 0)].to_next is not m.to_next
    assert mgr.maps[MapKey(1, 0)].to_next.equals(gtsam.Pose2(3.0, 0.0, 0.0), 0.0)


def test_numpy_key_fields_become_ints_in_the_factors_and_candidates():
    """mutant askey_np: _as_key handed a MapKey of numpy integers back as it was, so propose_fusion
    stored np.int64 fields in the candidate and the loop-closure factor (the docstring says never)."""
    mgr = MapManager(SimpleNamespace(), robots=[1])
    mgr.submit(_tiny(1, 0, [1, 1], 1, to_next=(10.0, 0.0, 0.0)))
    mgr.submit(_tiny(1, 1, [2, 2], 2, to_next=(10.0, 0.0, 0.0)))
    mgr.submit(_tiny(1, 2, [5, 2], 5))
    a, b = MapKey(np.int64(1), np.int64(0)), MapKey(np.int64(1), np.int64(2))
    c = mgr.propose_fusion(a, b, np.array([20.0, 0.0, 0.0]), _PAIR_COV)
    assert (c.decision, c.action) == ("accepted", "loop closure")
    (f,) = [f for f in mgr.factors.values() if f.kind == "loop"]
    for key in (c.a, c.b, f.a, f.b):
        assert type(key.robot) is int and type(key.index) is int


# ------------------------------------------------------------------ reads
def test_members_hands_out_a_tuple_not_the_managers_list():
    """mutant members_list: members() returned the manager's own list; appending to it made a
    second map part of the node."""
    mgr = MapManager(SimpleNamespace(), robots=[1])
    mgr.submit(_tiny(1, 0, [1, 1], 1))
    got = mgr.members("r1:0")
    assert got == (MapKey(1, 0),)
    assert isinstance(got, tuple)


def test_export_g2o_fixes_the_root_of_every_graph(tmp_path):
    """mutant g2o_fixed: only the first graph's root was written in the FIX line."""
    mgr = _two_robots()
    assert mgr.export_g2o(tmp_path / "two.g2o") == (3, 1)
    fix = [line.split() for line in (tmp_path / "two.g2o").read_text().splitlines() if line.startswith("FIX")]
    assert fix == [["FIX", "1000000", "2000000"]]


def test_candidates_come_most_shared_trees_first():
    """mutant overlaps_sort: the candidates were sorted fewest shared trees first (r1:0 with 4
    before r2:0 with 6); the order decides which candidate is applied first."""
    xy = np.random.default_rng(6).uniform(-10, 10, (6, 2))
    mgr = MapManager(SimpleNamespace(), robots=[1, 2, 3])
    mgr.submit(_tiny_map(1, 0, xy[:4], 0.01, ids=range(4)))
    mgr.submit(_tiny_map(2, 0, xy, 0.01, ids=range(6)))
    report = mgr.submit(_tiny_map(3, 0, xy, 0.01, ids=range(6)))
    assert [(str(c.a), c.shared_trees) for c in report.candidates] == [("r2:0", 6), ("r1:0", 4)]


def test_a_loop_closure_on_an_existing_edge_joins_its_factors_both_ways_in_id_order():
    """mutant foe_unsorted: factors_of_edge iterated the edge's set of ids, whose order is the hash
    table's: the branch (id 1) and a loop closure with id 8 came out as (loop, branch).
    mutant link_asym: the loop closure was recorded on the edge r1:0 -> r1:1 only, not r1:1 -> r1:0.
    mutant link_ret: _link said True (a new chord) for a loop closure on an existing edge."""
    mgr = MapManager(SimpleNamespace(), robots=[1])
    for i in range(8):  # ids 0 (root prior) to 7 (branches)
        mgr.submit(_tiny(1, i, [2.0 * i, 1.0], i, to_next=(10.0, 0.0, 0.0)))
    c = mgr.propose_fusion("r1:0", "r1:1", np.array([10.0, 0.0, 0.0]), _PAIR_COV)
    assert (c.decision, c.action) == ("accepted", "loop closure")
    assert c.reason == "partial overlap: on an existing basis edge"
    assert max(mgr.factors) == 8 and mgr.counters["chords"] == 0
    assert [f.kind for f in mgr.factors_of_edge("r1:0", "r1:1")] == ["branch", "loop"]
    assert mgr.factors_of_edge("r1:1", "r1:0") == mgr.factors_of_edge("r1:0", "r1:1")


# ------------------------------------------------------------------ transactions
def test_a_refused_submission_takes_back_which_maps_saw_its_trees(monkeypatch):
    """mutant tx_no_trees: the transaction did not save `_trees` (tree id -> maps that saw it), so
    a refused r2:0 stayed listed under its trees and a later map seeing them got a candidate with
    the r2:0 that was accepted afterwards, which shares no tree with it."""
    xy = np.random.default_rng(7).uniform(-10, 10, (6, 2))
    mgr = MapManager(SimpleNamespace(), robots=[1, 2, 3])
    mgr.submit(_tiny_map(1, 0, xy, 0.01, ids=range(6)))

    def fail(*args, **kwargs):
        raise RuntimeError("injected failure after the node was added")

    monkeypatch.setattr(mgr, "_overlaps", fail)
    with pytest.raises(SubmitError, match="injected failure"):
        mgr.submit(_tiny_map(2, 0, xy, 0.01, ids=range(10, 16)))
    monkeypatch.undo()
    mgr.submit(_tiny_map(2, 0, xy, 0.01, ids=range(20, 26)))  # r2:0 again, other trees
    report = mgr.submit(_tiny_map(3, 0, xy, 0.01, ids=range(10, 16)))  # the trees the refused r2:0 had
    assert report.candidates == ()
    assert mgr.global_map().landmark_graph.keys() == set(range(6)) | set(range(10, 16)) | set(range(20, 26))


# ------------------------------------------------------------------ landmarks
def test_a_landmark_weights_each_sighting_by_its_covariance_rotated_into_the_world():
    """mutant lm_rotate_cov: the tree covariances were used in their map's frame, not rotated by
    the map's heading, so a map turned by 90 degrees weighted the wrong axis."""
    mgr = MapManager(SimpleNamespace(), robots=[1])
    sharp_y = np.array([[[1.0, 0.0], [0.0, 0.01]]])  # sure of y, unsure of x (in the map's own frame)
    a = dataclasses.replace(_tiny(1, 0, [5.0, 0.0], 0, to_next=(10.0, 0.0, np.pi / 2)), tree_covariances=sharp_y)
    b = dataclasses.replace(_tiny(1, 1, [0.2, 4.0], 0), tree_covariances=sharp_y)  # the tree at (6, 0.2) in the world
    mgr.submit(a)
    mgr.submit(b)
    assert mgr.estimate("r1:1").equals(gtsam.Pose2(10.0, 0.0, np.pi / 2), 1e-9)
    # world covariances: a's diag(1, 0.01), b's diag(0.01, 1): x comes from b, y from a
    expected = [(5.0 * 1.0 + 6.0 * 100.0) / 101.0, (0.0 * 100.0 + 0.2 * 1.0) / 101.0]
    assert np.allclose(mgr.global_map().landmarks[0], expected, atol=1e-9)


def test_an_interrupted_submission_is_undone_too(monkeypatch):
    """mutant tx_only_exception: the transaction undid on Exception only; a KeyboardInterrupt (a
    BaseException) after the node was added left the map half in (a node with no report)."""
    xy = np.random.default_rng(7).uniform(-10, 10, (6, 2))
    mgr = MapManager(SimpleNamespace(), robots=[1, 2])
    mgr.submit(_tiny_map(1, 0, xy, 0.01, ids=range(6)))
    before = snapshot(mgr)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(mgr, "_overlaps", interrupted)
    with pytest.raises(KeyboardInterrupt):
        mgr.submit(_tiny_map(2, 0, xy, 0.01, ids=range(6)))
    monkeypatch.undo()
    assert snapshot(mgr) == before
    assert mgr.submit(_tiny_map(2, 0, xy, 0.01, ids=range(6))).candidates  # and robot 2 goes on


def _return_to_start():
    """r1:0 -> r1:1 -> r1:2 back at r1:0's spot seeing its trees; no overlap candidates (min_shared_trees
    1000), so the tests decide what is proposed."""
    xy = np.random.default_rng(1).uniform(-10, 10, (6, 2))
    mgr = MapManager(SimpleNamespace(fusion=SimpleNamespace(min_shared_trees=1000)), robots=[1, 2])
    mgr.submit(_tiny_map(1, 0, xy, 0.01, ids=range(6), to_next=(10.0, 0.0, 0.0)))
    mgr.submit(_tiny_map(1, 1, xy, 0.01, ids=range(10, 16), to_next=(-10.0, 0.0, 0.0)))
    mgr.submit(_tiny_map(1, 2, xy, 0.01, ids=range(6)))
    return mgr, xy


def test_a_node_fused_into_one_nearer_the_root_has_no_basis_edges_left():
    """mutant contract_gone: `gone = nb` whatever the survivor; when the survivor was nb (r1:0,
    nearer the root) the adjacency of the gone node r1:2 stayed, and factors_of_edge answered for it."""
    mgr, _ = _return_to_start()
    c = mgr.propose_fusion("r1:2", "r1:0", np.zeros(3), _PAIR_COV)
    assert (c.decision, c.action) == ("accepted", "fusion") and mgr.node_of("r1:2") == MapKey(1, 0)
    with pytest.raises(KeyError, match="no basis edge r1:2–r1:1"):
        mgr.factors_of_edge("r1:2", "r1:1")
    assert [f.kind for f in mgr.factors_of_edge("r1:0", "r1:1")] == ["branch", "branch"]


def test_a_refused_proposal_takes_back_the_factor_it_put_on_an_existing_edge(monkeypatch):
    """mutant tx_adjacent_shallow: the transaction copied `_adjacent` without its sets of factor ids,
    and _link adds a loop closure on an existing edge in place: the refused one stayed on the edge."""
    mgr, _ = _return_to_start()
    before = snapshot(mgr)
    monkeypatch.setattr(mgr, "_link", _raise_after(mgr._link, RuntimeError("injected")))
    with pytest.raises(Exception, match="injected"):
        mgr.propose_fusion("r1:0", "r1:1", np.array([10.0, 0.0, 0.0]), _PAIR_COV)
    monkeypatch.undo()
    assert snapshot(mgr) == before
    assert [f.kind for f in mgr.factors_of_edge("r1:0", "r1:1")] == ["branch"]
    never_refused = _return_to_start()[0]
    assert mgr.regional_map("r1:0", hops=1).poses.keys() == never_refused.regional_map("r1:0", hops=1).poses.keys()


# ------------------------------------------------------------------ what the reads hand out
def test_maps_factors_and_global_map_poses_are_the_callers_to_change():
    """mutant maps_alias / factors_alias: `maps` / `factors` returned the manager's own dict (a caller
    clearing it emptied the manager); mutant gm_nocopy: global_map handed out the solver's Pose2
    objects, and writing into one (Pose2.deserialize) moved the estimate."""
    mgr = _two_robots()
    mgr.maps.clear()
    mgr.factors.clear()
    assert len(mgr.maps) == 3 and len(mgr.factors) == 3
    gm = mgr.global_map()
    gm.poses[MapKey(1, 1)].deserialize(gtsam.Pose2(-5.0, 3.0, 1.0).serialize())
    assert mgr.estimate("r1:1").equals(gtsam.Pose2(10.0, 0.0, 0.0), 1e-9)
    assert mgr.global_map().poses[MapKey(1, 1)].equals(gtsam.Pose2(10.0, 0.0, 0.0), 1e-9)


# ------------------------------------------------------------------ regional maps
def test_a_cached_region_is_anchored_at_the_centres_current_estimate_and_skips_covariances_on_request():
    """mutant rm_reanchor: a region's poses were handed out in its cached iSAM2's frame, not
    re-anchored at the centre's current global estimate (moved here by a loop closure);
    mutant rm_covs: covariances=False computed (and returned) the covariances all the same."""
    rng = np.random.default_rng(1)
    mgr = MapManager(SimpleNamespace(), robots=[1])
    turn = (10.0, 0.0, np.pi / 2)
    for i in range(4):  # three sides of a square
        mgr.submit(_tiny_map(1, i, rng.uniform(-10, 10, (6, 2)), 0.01, ids=range(10 * i, 10 * i + 6), to_next=turn))
    assert mgr.regional_map("r1:3", hops=2, covariances=False).covariances == {}
    loose = np.diag([1.0, 1.0, 0.1]) ** 2
    c = mgr.propose_fusion("r1:3", "r1:0", np.array([10.5, 0.8, np.pi / 2 + 0.1]), loose)  # closes the square, 1 m off
    assert c.action == "loop closure"
    region = mgr.regional_map("r1:3", hops=2)
    assert region.incremental
    assert region.poses[MapKey(1, 3)].equals(mgr.estimate("r1:3"), 1e-9)
    assert set(region.covariances) == set(region.poses)


# ------------------------------------------------------------------ cross-graph agreement
def test_the_best_agreeing_waiting_pair_joins_a_graph_fusion_first():
    """mutant agree_sort: the waiting pairs were taken worst chi2 first; of two that each agree
    with the new pair but not with each other, the worse one (chi2 11.1 against 3.4) made the group.
    mutant pair_acov: the pair test left out graph 1's relative covariance (r1:0-r1:1), and the
    reported chi2 of the group was no longer 3.4."""
    from mrslam.backend.solver import as_xyt

    mgr = MapManager(SimpleNamespace(), robots=[1, 2])
    for r in (1, 2):
        mgr.submit(_tiny(r, 0, [r, 1], r, to_next=(10.0, 0.0, 0.0)))
        mgr.submit(_tiny(r, 1, [r, 2], 10 + r))
    cov = np.diag([0.2, 0.2, 0.02]) ** 2
    xTy = gtsam.Pose2(5.0, 5.0, 0.0)  # graph 2's frame in graph 1's

    def match(a, b, dx):  # aTb from the true frames, dx metres off in x
        return as_xyt(mgr.estimate(a).inverse().compose(xTy).compose(mgr.estimate(b))) + [dx, 0.0, 0.0]

    assert mgr.propose_fusion("r1:1", "r2:0", match("r1:1", "r2:0", 0.6), cov).decision == "pending"
    # disagrees with the first
    assert mgr.propose_fusion("r1:0", "r2:1", match("r1:0", "r2:1", -1.0), cov).decision == "pending"
    c = mgr.propose_fusion("r1:0", "r2:0", match("r1:0", "r2:0", 0.0), cov)  # agrees with both
    assert c.decision == "accepted" and c.reason == "graph fusion"
    assert c.chi2 == pytest.approx(3.417, abs=1e-3)
    assert len(mgr.graphs()) == 1 and mgr.counters["graph_fusions"] == 1
    joined = {(str(f.a), str(f.b)) for f in mgr.factors.values() if f.kind in ("fusion", "loop")}
    assert joined == {("r1:0", "r2:0"), ("r1:1", "r2:0")}  # the worse pair, re-tested in one graph, is rejected


def test_two_pairs_agree_within_the_uncertainty_of_the_other_graph():
    """mutant pair_bcov: the pair test left out the covariance of graph 2's relative pose r2:0-r2:1
    (its branch: 1 m in x); two matches 1.5 m apart along it were then called inconsistent."""
    from mrslam.backend.solver import as_xyt

    mgr = MapManager(SimpleNamespace(), robots=[1, 2])
    mgr.submit(_tiny(1, 0, [1, 1], 1))
    loose = dataclasses.replace(
        _tiny(2, 0, [2, 1], 2, to_next=(10.0, 0.0, 0.0)), to_next_covariance=np.diag([1.0, 1.0, 1e-4])
    )
    mgr.submit(loose)
    mgr.submit(_tiny(2, 1, [2, 2], 3))
    xTy = gtsam.Pose2(5.0, 5.0, 0.0)

    def match(b, dx):
        return as_xyt(mgr.estimate("r1:0").inverse().compose(xTy).compose(mgr.estimate(b))) + [dx, 0.0, 0.0]

    assert mgr.propose_fusion("r1:0", "r2:0", match("r2:0", 0.0), _PAIR_COV).decision == "pending"
    c = mgr.propose_fusion("r1:0", "r2:1", match("r2:1", 1.5), _PAIR_COV)
    assert (c.decision, c.reason) == ("accepted", "graph fusion")
    assert c.chi2 < 3.0 and len(mgr.graphs()) == 1


def test_robot_numbering_is_checked_without_a_robot_list():
    """mutant robot_lt0: `m.robot < 1` became `< 0`: with no robot list, robot 0 was accepted."""
    mgr = MapManager(SimpleNamespace())  # any robot
    assert mgr.robots is None
    with pytest.raises(SubmitError, match=r"r0:0: robots are numbered from 1, got robot 0"):
        mgr.submit(_tiny(0, 0, [1, 1], 1))
    assert mgr.submissions == 0


# ------------------------------------------------------------------ what a fusion keeps
def test_a_basis_edge_left_with_two_factors_weighs_the_shorter():
    """mutant edgew_max: a basis edge's weight was the longest distance its factors join, not the
    shortest: after r1:2 fused into r1:0, the edge to r1:1 (10 m and 9 m branches) weighed 10."""
    xy = np.random.default_rng(1).uniform(-10, 10, (6, 2))
    mgr = MapManager(SimpleNamespace(fusion=SimpleNamespace(min_shared_trees=1000)), robots=[1])
    mgr.submit(_tiny_map(1, 0, xy, 0.01, ids=range(6), to_next=(10.0, 0.0, 0.0)))
    mgr.submit(_tiny_map(1, 1, xy, 0.01, ids=range(10, 16), to_next=(-9.0, 0.0, 0.0)))
    mgr.submit(_tiny_map(1, 2, xy, 0.01, ids=range(6)))
    assert mgr.propose_fusion("r1:2", "r1:0", np.array([-1.0, 0.0, 0.0]), _PAIR_COV).action == "fusion"
    ((u, v, weight),) = mgr.basis.graph().edges(data="weight")
    assert {u, v} == {MapKey(1, 0), MapKey(1, 1)} and weight == pytest.approx(9.0, abs=1e-6)


def test_a_loop_closure_between_maps_on_one_spot_weighs_the_floor():
    """mutant edgew_floor: an edge weight was the bare distance; a loop closure between two maps on
    the same spot (r1:2 back at r1:0, other trees) gave weight 0 and the basis refused the proposal."""
    from mrslam.manager import MIN_EDGE_WEIGHT

    xy = np.random.default_rng(1).uniform(-10, 10, (6, 2))
    mgr = MapManager(SimpleNamespace(fusion=SimpleNamespace(min_shared_trees=1000)), robots=[1])
    mgr.submit(_tiny_map(1, 0, xy, 0.01, ids=range(6), to_next=(10.0, 0.0, 0.0)))
    mgr.submit(_tiny_map(1, 1, xy, 0.01, ids=range(10, 16), to_next=(-10.0, 0.0, 0.0)))
    mgr.submit(_tiny_map(1, 2, xy, 0.01, ids=range(20, 26)))
    c = mgr.propose_fusion("r1:0", "r1:2", np.zeros(3), _PAIR_COV)
    assert (c.action, c.reason) == ("loop closure", "partial overlap: a new basis chord")
    assert mgr.basis.graph()[MapKey(1, 0)][MapKey(1, 2)]["weight"] == MIN_EDGE_WEIGHT


def test_the_factors_between_two_fused_nodes_stay_in_the_fused_nodes_region():
    """mutant contract_between: the branch between two fused nodes was dropped from the node's
    internal factors; the regional map of that node (the same factors and anchor as the global
    solve here) lost it, and r1:1's covariance doubled."""
    xy = np.random.default_rng(1).uniform(-10, 10, (6, 2))
    mgr = MapManager(SimpleNamespace(), robots=[1])
    mgr.submit(_tiny_map(1, 0, xy, 0.01, ids=range(6), to_next=(0.5, 0.0, 0.0)))
    mgr.submit(_tiny_map(1, 1, xy, 0.01, ids=range(6)))  # no candidate: r1:0 is its previous map
    c = mgr.propose_fusion("r1:0", "r1:1", np.array([0.5, 0.0, 0.0]), _PAIR_COV)
    assert (c.decision, c.action) == ("accepted", "fusion")
    region = mgr.regional_map("r1:0", hops=0)
    assert np.allclose(region.covariances[MapKey(1, 1)], mgr.covariance("r1:1"), rtol=1e-6, atol=1e-12)


def test_a_new_chord_weighs_the_distance_its_loop_closure_joins():
    """mutant link_weight: a loop closure's new basis chord was added with weight 1.0, not the
    distance between the two references (hypot(10, 5) here)."""
    xy = np.random.default_rng(1).uniform(-10, 10, (6, 2))
    mgr = MapManager(SimpleNamespace(), robots=[1])
    mgr.submit(_tiny_map(1, 0, xy, 0.01, ids=range(6), to_next=(10.0, 0.0, 0.0)))
    mgr.submit(_tiny_map(1, 1, xy, 0.01, ids=range(10, 16), to_next=(0.0, 5.0, 0.0)))
    mgr.submit(_tiny_map(1, 2, xy, 0.01, ids=range(20, 26)))
    c = mgr.propose_fusion("r1:0", "r1:2", np.array([10.0, 5.0, 0.0]), _PAIR_COV)
    assert (c.action, c.reason) == ("loop closure", "partial overlap: a new basis chord")
    assert mgr.basis.edge_kind(MapKey(1, 0), MapKey(1, 2)) == "chord"
    assert mgr.basis.graph()[MapKey(1, 0)][MapKey(1, 2)]["weight"] == pytest.approx(np.hypot(10.0, 5.0), abs=1e-6)


def test_a_map_listing_one_tree_twice_is_refused():
    """mutant ids_dup: without the repeated-ids test, a map with tree 3 twice was accepted (its
    row table kept only the second)."""
    mgr = MapManager(SimpleNamespace(), robots=[1])
    with pytest.raises(SubmitError, match=r"r1:0: repeated tree ids"):
        mgr.submit(_tiny_map(1, 0, [[1.0, 1.0], [2.0, 2.0]], 0.01, ids=[3, 3]))
    assert mgr.submissions == 0 and not mgr.maps


# ------------------------------------------------------------------ graph fusion plans
def test_a_graph_fusions_later_pairs_see_the_trees_of_the_nodes_it_fused_first():
    """mutant fg_trees_update: the plan of a graph fusion did not pool the trees of the nodes its
    first pair fused; r2:0, seeing both r1:0's and r1:1's trees, fused with r1:1, and then r1:0
    (sharing half of the pooled trees) became a loop closure instead of a fusion.
    mutant fg_pending_group: the fused group's waiting pair stayed on the waiting list, and was then
    re-tested as a leftover ("already the same node", a third candidate in the report).
    mutant fg_chi2: GraphFusion.chi2 was 0.0, not the group's worst pair test."""
    rng = np.random.default_rng(4)
    xy0, xy1 = rng.uniform(-8, 8, (6, 2)), rng.uniform(-8, 8, (6, 2)) + [10.0, 0.0]
    mgr = MapManager(SimpleNamespace(), robots=[1, 2])
    mgr.submit(_tiny_map(1, 0, xy0, 1e-4, ids=range(6), to_next=(10.0, 0.0, 0.0)))
    mgr.submit(_tiny_map(1, 1, xy1 - [10.0, 0.0], 1e-4, ids=range(10, 16)))
    noisy = np.vstack([xy0, xy1]) + rng.normal(0.0, 0.01, (12, 2))
    report = mgr.submit(_tiny_map(2, 0, noisy, 1e-4, ids=[*range(6), *range(10, 16)]))
    assert [c.decision for c in report.candidates] == ["pending", "accepted"]
    assert mgr.pending == () and mgr.counters["fusions_redundant"] == 0
    (gf,) = report.graph_fusions
    assert gf.chi2 == report.candidates[1].chi2 > 1e-6  # mutant fg_chi2: the graph fusion reported chi2 0.0
    assert set(gf.pairs) == {(MapKey(1, 0), MapKey(2, 0)), (MapKey(1, 1), MapKey(2, 0))}
    assert [f.kind for f in mgr.factors.values()] == ["prior", "branch", "fusion", "fusion"]
    assert set(mgr.members(mgr.node_of("r2:0"))) == {MapKey(1, 0), MapKey(1, 1), MapKey(2, 0)}


def test_a_cached_region_that_lost_a_map_is_solved_afresh():
    """mutant rm_lost_vars: a cached region was reused even when one of its maps had left the region:
    r1:4 fused into r1:0, whose reference lies outside the 9.85 m radius, and the update that
    removed r1:4's only factor raised ValueError."""
    xy = np.random.default_rng(1).uniform(-10, 10, (6, 2))
    mgr = MapManager(SimpleNamespace(fusion=SimpleNamespace(min_shared_trees=1000)), robots=[1])
    turn = (10.0, 0.0, np.pi / 2)
    for i, step in enumerate([turn, turn, turn, (9.7, 0.0, np.pi / 2), (0.0, 0.0, 0.0)]):  # a square, back near r1:0
        ids = range(6) if i in (0, 4) else range(10 * i, 10 * i + 6)  # r1:4 sees r1:0's trees
        mgr.submit(_tiny_map(1, i, xy, 0.01, ids=ids, to_next=step))
    assert set(mgr.regional_map("r1:3", radius=9.85).poses) == {MapKey(1, 3), MapKey(1, 4)}
    c = mgr.propose_fusion("r1:4", "r1:0", mgr.estimate("r1:4").between(mgr.estimate("r1:0")), _PAIR_COV)
    assert c.action == "fusion" and mgr.node_of("r1:4") == MapKey(1, 0)
    again = mgr.regional_map("r1:3", radius=9.85)
    assert again.incremental is False and set(again.poses) == {MapKey(1, 3)}


def test_a_graph_fusions_plan_follows_a_node_fused_twice():
    """mutant fg_node_update: the plan of a graph fusion did not follow the nodes its pairs fused, so
    after r2:0 fused with r1:1 and then r1:0, r1:1 still stood for its own trees only: the third
    pair r1:1-r2:1 (half of r2:1's trees are r1:0's) became a loop closure instead of a fusion."""
    rng = np.random.default_rng(8)
    world = {t: rng.uniform(-8, 8, 2) for t in [*range(10), 20, 21]}
    a1, a2, b1, b2 = [*range(8), 20, 21], list(range(10)), list(range(10)), [0, 1, 2, 3, 20, 21]

    def seen(ids, x):  # the trees from a map whose reference is at (x, 0)
        return np.array([world[t] - [x, 0.0] for t in ids])

    # min_shared_trees 1000: no candidates of their own; three pairs make a graph fusion
    mgr = MapManager(SimpleNamespace(fusion=SimpleNamespace(min_shared_trees=1000, min_paired_nodes=3)), robots=[1, 2])
    mgr.submit(_tiny_map(1, 0, seen(a1, 0.0), 1e-4, ids=a1, to_next=(3.0, 0.0, 0.0)))
    mgr.submit(_tiny_map(1, 1, seen(a2, 3.0), 1e-4, ids=a2))
    mgr.submit(_tiny_map(2, 0, seen(b1, 0.0), 1e-4, ids=b1, to_next=(2.0, 0.0, 0.0)))
    mgr.submit(_tiny_map(2, 1, seen(b2, 2.0), 1e-4, ids=b2))
    cov = np.diag([0.1, 0.1, 0.01]) ** 2
    assert mgr.propose_fusion("r1:1", "r2:0", [-3.0, 0.0, 0.0], cov).decision == "pending"  # overlap 1: first
    assert mgr.propose_fusion("r1:0", "r2:0", [0.0, 0.0, 0.0], cov).decision == "pending"  # overlap 2/3
    assert mgr.node_overlap("r1:1", "r2:1") == pytest.approx(1 / 3)  # alone, too little to fuse
    c = mgr.propose_fusion("r1:1", "r2:1", [-1.0, 0.0, 0.0], cov)
    assert (c.decision, c.reason, c.action) == ("accepted", "graph fusion", "fusion")  # 6 of 12 pooled trees
    assert [f.kind for f in mgr.factors.values() if f.kind in ("fusion", "loop")] == ["fusion"] * 3
    assert len(set(map(mgr.node_of, mgr.maps))) == 1


def test_a_region_without_hops_or_radius_takes_the_configured_hops():
    """mutant rm_default_hops: with neither hops nor radius the region was config.regional.hops + 1
    hops deep, not config.regional.hops."""
    mgr = MapManager(SimpleNamespace(regional=SimpleNamespace(hops=2)), robots=[1])
    for i in range(6):  # a chain of six nodes
        mgr.submit(_tiny(1, i, [2.0 * i, 1.0], i, to_next=(10.0, 0.0, 0.0)))
    region = mgr.regional_map("r1:0")
    assert region.nodes == mgr.regional_map("r1:0", hops=2).nodes == (MapKey(1, 0), MapKey(1, 1), MapKey(1, 2))
    assert list(mgr._regions) == [(MapKey(1, 0), None, 2, "minimum")]  # one cached region: the same one


def _one_node_two_maps(ids2):
    """Robot 1's r1:0 and r1:2 (trees ``ids2``) fused into one node (r1:0); r1:1 a node of its own."""
    rng = np.random.default_rng(3)
    xy = rng.uniform(-8, 8, (50, 2))
    mgr = MapManager(SimpleNamespace(), robots=[1, 2])
    ids0 = [*range(6), *range(40, 46)]
    mgr.submit(_tiny_map(1, 0, xy[ids0], 1e-4, ids=ids0, to_next=(30.0, 0.0, 0.0)))
    mgr.submit(_tiny_map(1, 1, xy[10:16], 1e-4, ids=range(10, 16), to_next=(-30.0, 0.0, 0.0)))
    mgr.submit(_tiny_map(1, 2, xy[ids2], 1e-4, ids=ids2))
    assert mgr.node_of("r1:2") == MapKey(1, 0)
    return mgr, rng, xy


def test_two_pairs_between_the_same_two_nodes_are_one_paired_node():
    # the paper's min_paired_nodes counts paired nodes: r2:0 against r1:0 and against r1:2
    # (both in node r1:0) fused the two graphs on one node-to-node link, and the second
    # pair then came back "redundant" although it had just joined the graphs (a review)
    mgr, rng, xy = _one_node_two_maps([0, 1, 2, 3, 4, 40, 41, 42])
    report = mgr.submit(_tiny_map(2, 0, xy[:6] + rng.normal(0, 0.01, (6, 2)), 1e-4, ids=range(6)))
    assert [c.decision for c in report.candidates] == ["pending", "pending"]
    assert report.candidates[1].reason == "1 of 2 agreeing pairs of nodes (2 pairs of maps)"
    assert report.graph_fusions == () and len(mgr.graphs()) == 2 and len(mgr.pending) == 2
    # a proposal between the same two nodes does not complete the group either
    mgr2, rng2, xy2 = _one_node_two_maps(list(range(40, 46)))
    report = mgr2.submit(_tiny_map(2, 0, xy2[:6] + rng2.normal(0, 0.01, (6, 2)), 1e-4, ids=range(6)))
    assert [c.decision for c in report.candidates] == ["pending"]
    c = mgr2.propose_fusion("r1:2", "r2:0", np.zeros(3), _PAIR_COV)
    assert (c.decision, c.reason) == ("pending", "1 of 2 agreeing pairs of nodes (2 pairs of maps)")
    assert len(mgr2.graphs()) == 2 and mgr2.counters["graph_fusions"] == 0


def test_the_pair_that_completes_a_graph_fusion_is_accepted_even_when_the_others_fused_its_maps():
    # four paired nodes (min_paired_nodes = 4), applied by node overlap: r1:0-r2:1 joins the
    # graphs, r1:1-r2:1 and r1:1-r2:0 fuse the rest into one node, and the proposal that
    # completed the group, r1:0-r2:0, then has both maps in that node: no factor of its own,
    # but it is what fused the graphs, so it is accepted (it came back "redundant")
    rng = np.random.default_rng(5)
    east = {10, 11, 12, 13, 60, 61, 62}  # trees by the place 10 m east of the origin
    world = {i: rng.uniform(-4, 4, 2) + ([10.0, 0.0] if i in east else [0.0, 0.0])
             for i in [0, 1, 2, 3, 50, 10, 11, 12, 13, 60, 61, 62]}

    def seen(origin, ids):  # in the frame of a map at origin (no rotation)
        return np.array([world[i] - np.array(origin, float) for i in ids])

    cfg = SimpleNamespace(fusion=SimpleNamespace(min_paired_nodes=4, fuse_overlap=0.01))
    mgr = MapManager(cfg, robots=[1, 2])
    # fewer than min_shared_trees (4) shared anywhere: no candidate of their own
    a, c, x, y = [0, 1, 2, 3], [10, 11, 12, 13], [13, 60, 61, 62], [0, 1, 2, 50, 10, 11]
    for robot, index, origin, ids, to_next in [(1, 0, (0, 0), a, (10.0, 0.0, 0.0)), (1, 1, (10, 0), c, (0.0, 0.0, 0.0)),
                                               (2, 0, (10, 0), x, (-10.0, 0.0, 0.0)), (2, 1, (0, 0), y, (0.0, 0.0, 0.0))]:
        assert mgr.submit(_tiny_map(robot, index, seen(origin, ids), 1e-4, ids=ids, to_next=to_next)).candidates == ()
    proposals = [("r1:0", "r2:1", (0, 0, 0)), ("r1:1", "r2:1", (-10, 0, 0)), ("r1:1", "r2:0", (0, 0, 0))]
    for i, (p, q, z) in enumerate(proposals, start=1):
        assert mgr.propose_fusion(p, q, np.array(z, float), _PAIR_COV).reason == f"{i} of 4 agreeing pairs"
    last = mgr.propose_fusion("r1:0", "r2:0", np.array([10.0, 0.0, 0.0]), _PAIR_COV)
    assert (last.decision, last.action) == ("accepted", "fusion"), last
    assert "no factor of its own" in last.reason
    assert mgr.graphs() == (MapKey(1, 0),) and {mgr.node_of(k) for k in mgr.maps} == {MapKey(1, 0)}
    kinds = [f.kind for f in mgr.factors.values()]
    assert kinds.count("fusion") == mgr.counters["fusions_accepted"] == 3  # one factor per pair that fused
    assert mgr.counters["fusions_redundant"] == 0 and mgr.pending == ()
