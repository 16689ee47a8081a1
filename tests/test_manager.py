"""MapManager: submissions, rejected input leaves everything as it was, wrong matches, regional maps."""

from __future__ import annotations

import copy
import dataclasses
import doctest
import re
import time
from types import SimpleNamespace

import gtsam
import numpy as np
import pytest

from mrslam import manager as manager_module
from mrslam.backend.solver import as_xyt
from mrslam.config import FusionConfig, RegionalConfig, default_config
from mrslam.errors import ConfigError, GraphError, SubmitError, UnknownKeyError
from mrslam.keys import MapKey
from mrslam.localmap import LocalMap
from mrslam.manager import MapManager
from mrslam.protocol import load_stream
from mrslam.backend.chi2 import chi2_quantile
from mrslam.runner import replay, verify_basis


class _PoseLike:
    """Answers Pose2's reads (x, y, theta, rotation) without being a gtsam.Pose2."""

    def x(self) -> float:
        return 1.0

    def y(self) -> float:
        return 0.0

    def theta(self) -> float:
        return 0.0

    def rotation(self) -> gtsam.Rot2:
        return gtsam.Rot2(0.0)


@pytest.fixture(scope="module")
def vp_stream():
    return load_stream(default_config("victoria_park"))


def snapshot(mgr: MapManager, counters: bool = True):
    """Everything observable about a manager's map, comparable with ==."""
    g = mgr.basis.graph()
    edges = sorted(
        (*sorted((str(u), str(v))), round(d["weight"], 9), d["kind"]) for u, v, d in g.edges(data=True)
    )
    gm = mgr.global_map()
    out = {
        "nodes": sorted(map(str, g)),
        "edges": edges,
        "cycles": sorted(tuple(sorted(map(str, c.nodes))) for c in mgr.basis.cycles()),
        "poses": {str(k): tuple(np.round(as_xyt(p), 9)) for k, p in gm.poses.items()},
        "graph_of": {str(k): str(v) for k, v in gm.graph_of.items()},
        "node_of": {str(k): str(mgr.node_of(k)) for k in gm.poses},
        "factors": len(mgr.factors),
        "graphs": mgr.graphs(),
        "maps": sorted(map(str, mgr.maps)),
        "landmarks": {int(t): tuple(np.round(p, 9)) for t, p in gm.landmarks.items()},
    }
    if counters:
        out.update(
            counters=dict(mgr.counters), submissions=mgr.submissions, pending=mgr.pending,
            factor_ids=sorted(mgr.factors), basis_weight=round(mgr.basis.weight(), 9),
        )
    return out


def test_doctests():
    assert doctest.testmod(manager_module).failed == 0


def _manager_after(stream, n):
    mgr = MapManager(default_config("victoria_park"), robots=stream.maps_by_robot.keys())
    for _, m in stream.order[:n]:
        mgr.submit(m)
    return mgr


def _bad_inputs(stream, mgr):
    nxt = stream.order[len(list(mgr.maps))][1]
    last = stream.order[len(list(mgr.maps)) - 1][1]
    asym = np.array(nxt.to_next_covariance, float)
    asym[0, 1] += 0.1
    trees_nan = np.array(nxt.trees, float)
    trees_nan[0, 0] = np.nan
    tree_cov_bad = np.array(nxt.tree_covariances, float)
    tree_cov_bad[0] = -np.eye(2)
    skip = MapKey(nxt.robot, nxt.index + 1)
    k = len(nxt.tree_ids)
    ids_negative = np.array(nxt.tree_ids)
    ids_negative[0] = -5
    trees_far = np.array(nxt.trees, float)
    trees_far[0] = (2e6, 0.0)
    return {
        # (A) positive definite, condition number 1e16: the next iSAM2 update used to throw
        "ill-conditioned covariance": (
            dataclasses.replace(nxt, to_next_covariance=np.diag([1.0, 1.0, 1e-16])), "condition number|smallest eigenvalue"
        ),
        "tiny covariance": (dataclasses.replace(nxt, to_next_covariance=np.eye(3) * 1e-30), "smallest eigenvalue"),
        # (C) finite but absurd: the branch weight overflowed to inf at the next submission
        "huge transform": (dataclasses.replace(nxt, to_next=gtsam.Pose2(1.5e308, 1.5e308, 0.0)), r"exceeds 1e\+06 m"),
        # (B) tree covariances 1e-16 I: a later fusion's iSAM2 update used to throw mid-submission
        "tiny tree covariance": (
            dataclasses.replace(nxt, tree_covariances=np.tile(np.eye(2) * 1e-16, (k, 1, 1))), r"tree_covariances\[0\]"
        ),
        "negative tree id": (dataclasses.replace(nxt, tree_ids=ids_negative), "non-negative"),
        # has Pose2's reads but is not one (its x, y, theta used to be copied into a Pose2)
        "pose-like to_next": (dataclasses.replace(nxt, to_next=_PoseLike()), r"to_next must be a gtsam\.Pose2, got _PoseLike"),
        "far tree": (dataclasses.replace(nxt, trees=trees_far), r"more than 1e\+06 m"),
        "trees wrong shape": (dataclasses.replace(nxt, trees=np.zeros((k, 3))), r"\(k, 2\) array.*shape"),
        "unknown robot": (dataclasses.replace(nxt, robot=9, key=MapKey(9, 0), index=0), "unknown robot 9"),
        "repeated index": (last, "repeated index"),
        "negative index": (dataclasses.replace(nxt, index=-1, key=MapKey(nxt.robot, -1)), "numbered from 0, got index -1"),
        "out-of-order index": (dataclasses.replace(nxt, index=skip.index, key=skip), "out-of-order index"),
        "nan transform": (dataclasses.replace(nxt, to_next=gtsam.Pose2(np.nan, 0.0, 0.0)), "non-finite"),
        "asymmetric covariance": (dataclasses.replace(nxt, to_next_covariance=asym), "not symmetric"),
        "indefinite covariance": (dataclasses.replace(nxt, to_next_covariance=-np.eye(3)), "not positive definite"),
        "nan tree": (dataclasses.replace(nxt, trees=trees_nan), "trees are not finite"),
        "bad tree covariance": (dataclasses.replace(nxt, tree_covariances=tree_cov_bad), "tree_covariances\\[0\\]"),
        "key mismatch": (dataclasses.replace(nxt, key=MapKey(nxt.robot, 99)), "does not match"),
        "not a local map": ("r1:0", "expects a LocalMap"),
        "nan trajectory": (dataclasses.replace(nxt, trajectory=np.where(np.arange(3) == 1, np.nan, nxt.trajectory)),
                           "trajectory is not finite"),
        "flat trajectory": (dataclasses.replace(nxt, trajectory=np.asarray(nxt.trajectory).ravel()), r"\(p, 3\) array"),
        "nan distance": (dataclasses.replace(nxt, distance=float("nan")), "distance must be a finite number"),
        "text distance": (dataclasses.replace(nxt, distance="far"), "distance must be a finite number"),
        "huge distance": (dataclasses.replace(nxt, distance=10**400), "distance must be a finite number.*401 digits"),
        "complex trajectory": (dataclasses.replace(nxt, trajectory=np.asarray(nxt.trajectory) + 0j), r"\(p, 3\) array"),
        "complex trees": (dataclasses.replace(nxt, trees=np.asarray(nxt.trees) + 0j), r"\(k, 2\) array"),
        # regression: complex covariances passed (their real part was checked) and were stored as complex128
        "complex covariance": (
            dataclasses.replace(nxt, to_next_covariance=np.asarray(nxt.to_next_covariance) + 1e3j * np.eye(3)),
            r"to_next_covariance must be a \(3, 3\) array of real numbers.*complex",
        ),
        "complex tree covariances": (
            dataclasses.replace(nxt, tree_covariances=np.asarray(nxt.tree_covariances) + 5j),
            r"tree_covariances must be a \(k, 2, 2\) array of real numbers.*complex",
        ),
        # regression: "could not convert string to float", naming no field
        "text covariance": (dataclasses.replace(nxt, to_next_covariance="abc"), "to_next_covariance must be"),
        "bool covariance": (dataclasses.replace(nxt, to_next_covariance=np.eye(3, dtype=bool)), "to_next_covariance must be"),
        # regression: MapKey(True, 0.0) == MapKey(1, 0), so it passed and was stored as 'rTrue:0.0'
        "bool key": (dataclasses.replace(nxt, key=MapKey(bool(nxt.robot == 1) or nxt.robot, float(nxt.index))),
                     "key fields must be integers"),
        "far trajectory": (dataclasses.replace(nxt, trajectory=np.full((2, 3), 1e300)), r"trajectory pose lies more than 1e\+06 m"),
        # a user's report: a trajectory in another frame (row 0 not the origin) was taken
        "shifted trajectory": (dataclasses.replace(nxt, trajectory=np.asarray(nxt.trajectory) + 5.0),
                               r"trajectory row 0 must be the map's reference, the origin \(0, 0, 0\) within 0\.001; got \[5\.0"),
    }


BAD_SUBMISSIONS = [
    "unknown robot", "repeated index", "negative index", "out-of-order index", "nan transform",
    "asymmetric covariance", "indefinite covariance", "nan tree", "bad tree covariance",
    "key mismatch", "not a local map", "ill-conditioned covariance", "tiny covariance",
    "huge transform", "tiny tree covariance", "negative tree id", "far tree", "trees wrong shape",
    "nan trajectory", "flat trajectory", "nan distance", "text distance", "huge distance",
    "complex trajectory", "complex trees", "complex covariance", "complex tree covariances",
    "text covariance", "bool covariance", "bool key", "far trajectory", "pose-like to_next",
    "shifted trajectory",
]


def test_every_bad_submission_is_a_case(vp_stream):
    # a case written in _bad_inputs but not listed here would never run
    assert sorted(_bad_inputs(vp_stream, _manager_after(vp_stream, 40))) == sorted(BAD_SUBMISSIONS)


@pytest.mark.parametrize("case", BAD_SUBMISSIONS)
def test_bad_submission_is_refused_and_changes_nothing(vp_stream, case):
    # 40 submissions in: several graphs fused, maps fused, loop-closure chords, cycles
    mgr = _manager_after(vp_stream, 40)
    c = mgr.counters
    assert c["graph_fusions"] >= 1 and c["fusions_accepted"] >= 1 and c["chords"] >= 1 and mgr.basis.cycles()
    before = snapshot(mgr)
    bad, message = _bad_inputs(vp_stream, mgr)[case]
    with pytest.raises(SubmitError, match=message) as info:
        mgr.submit(bad)
    assert "local map" in str(info.value) or "LocalMap" in str(info.value)
    assert snapshot(mgr) == before
    # and the manager goes on as if nothing happened
    mgr.submit(vp_stream.order[40][1])
    ref = _manager_after(vp_stream, 41)
    assert snapshot(mgr, counters=False) == snapshot(ref, counters=False)


@pytest.mark.parametrize("step", [1.9, True, np.bool_(False), "two", None, -2, 2.0])
def test_a_bad_step_is_refused_up_front_and_changes_nothing(vp_stream, step):
    # regression: step=1.9 and step=True were reported as step 1; "two" failed inside the
    # transaction with int()'s message, naming neither the argument nor the map
    mgr = _manager_after(vp_stream, 10)
    before = snapshot(mgr)
    with pytest.raises(SubmitError, match=rf"^submit: step must be an integer >= -1.*got {re.escape(repr(step))}$"):
        mgr.submit(vp_stream.order[10][1], step=step)
    assert snapshot(mgr) == before
    report = mgr.submit(vp_stream.order[10][1], step=np.int64(3))
    assert report.step == 3 and type(report.step) is int


@pytest.mark.parametrize("measured, covariance, name", [
    ("abc", np.eye(3), "measured"),  # regression: a bare "could not convert string to float"
    (np.zeros(3) + 1j, np.eye(3), "measured"),  # regression: the imaginary part was dropped with a warning
    ([0.0, [1.0], 2.0], np.eye(3), "measured"),
    (np.zeros(3), "abc", "covariance"),
    (np.zeros(3), np.eye(3) + 1j, "covariance"),
    (np.zeros(3), np.eye(3, dtype=bool), "covariance"),
    # a bool among numbers: numpy read them as ints, True as 1 (helper-71's report; counted as a rejection)
    ((True, 0, 0), np.eye(3), "measured"),
    ((1.0, 0.0, 0.0), [[True, 0, 0], [0, 1, 0], [0, 0, 1]], "covariance"),
    ((1.0, np.False_, 0.0), np.eye(3), "measured"),
])
def test_a_malformed_proposal_names_the_argument_and_changes_nothing(vp_stream, measured, covariance, name):
    import warnings

    mgr = _manager_after(vp_stream, 10)
    before = snapshot(mgr)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's ComplexWarning is not an answer
        with pytest.raises(ValueError, match=rf"^propose_fusion r1:0–r2:0: {name} must be"):
            mgr.propose_fusion("r1:0", "r2:0", measured, covariance)
    assert snapshot(mgr) == before


def test_counters_count_queued_pairs_and_pending_lists_those_still_waiting(vp_stream):
    # the running total and the pairs still waiting had one name, pairs_pending, for two meanings
    res = replay(default_config("victoria_park"), stream=vp_stream, max_steps=3)
    mgr = res.manager
    queued = sum(c.decision == "pending" for r in res.steps for c in r.candidates)
    assert mgr.counters["pairs_queued"] == queued > len(mgr.pending) == res.summary["pairs_pending"]
    assert "pairs_pending" not in mgr.counters


def test_node_overlap_of_one_node_is_one_even_without_trees():
    # regression: node_overlap(k, k) of a map without trees was 0.0; its docstring promises 1
    def bare(robot, index):
        return LocalMap(robot, index, MapKey(robot, index), gtsam.Pose2(10, 0, 0), np.eye(3) * 0.01,
                        np.zeros((0, 2)), np.zeros((0, 2, 2)), np.zeros(0, int), np.zeros((1, 3)), 10.0)

    mgr = MapManager(SimpleNamespace(), robots=[1, 2])
    for m in (bare(1, 0), bare(1, 1), bare(2, 0)):
        mgr.submit(m)
    assert mgr.node_overlap("r1:0", "r1:0") == 1.0
    assert mgr.node_overlap("r1:0", "r1:1") == 0.0 == mgr.node_overlap("r1:0", "r2:0")


def test_node_overlap_is_jaccard_of_the_nodes_and_one_within_a_node(vp_stream):
    mgr = _manager_after(vp_stream, 40)
    fused = next(n for n in mgr.basis.graph() if len(mgr.members(n)) > 1)
    a, b = mgr.members(fused)[:2]
    assert mgr.node_overlap(a, b) == 1.0 == mgr.node_overlap(a, a)
    u, v = next(iter(mgr.basis.graph().edges))
    ta, tb = (set().union(*(mgr.maps[k].tree_ids.tolist() for k in mgr.members(n))) for n in (u, v))
    assert mgr.node_overlap(u, v) == len(ta & tb) / len(ta | tb)


def test_the_manager_reads_are_documented():
    for name in ("basis", "submissions", "maps", "factors", "pending", "counters"):
        attr = getattr(MapManager, name, None)
        doc = attr.__doc__ if isinstance(attr, property) else MapManager.__doc__
        assert doc and (isinstance(attr, property) or f"{name} :" in doc), name
    # loop closures are factors too (the docstring listed branches, fusions and root priors only)
    assert "loop closures" in MapManager.factors.__doc__


def test_unknown_keys_raise_clear_errors(vp_stream):
    mgr = _manager_after(vp_stream, 3)
    with pytest.raises(UnknownKeyError, match="r4:7 has not been submitted"):
        mgr.regional_map(MapKey(4, 7))
    with pytest.raises(UnknownKeyError):
        mgr.estimate("r1:5")
    with pytest.raises(ValueError, match="itself"):
        mgr.propose_fusion(MapKey(1, 0), MapKey(1, 0), np.zeros(3), np.eye(3))


def test_every_read_takes_a_key_string(vp_stream):
    mgr = _manager_after(vp_stream, 12)
    u, v = next(iter(mgr.basis.graph().edges))
    assert mgr.members(str(u)) == mgr.members(u)
    assert mgr.factors_of_edge(str(u), str(v)) == mgr.factors_of_edge(u, v) != ()
    assert mgr.node_of(str(u)) == mgr.node_of(u) and mgr.root_of(str(u)) == mgr.root_of(u)
    with pytest.raises(UnknownKeyError, match="r9:9 is not a basis node"):
        mgr.members("r9:9")
    with pytest.raises(ValueError, match="not a map key"):
        mgr.members("nowhere")
    for bad in (None, 5, b"r1:5", [1, 5]):
        with pytest.raises(UnknownKeyError, match="is not a map key"):
            mgr.regional_map(bad)
    with pytest.raises(ValueError, match="covariances must be True or False"):
        mgr.regional_map(u, covariances="no")


def _inject_false_candidates(seed: int, every: int = 3):
    """An on_step hook proposing a random pair of maps with a plausible but wrong transform."""
    rng = np.random.default_rng(seed)
    proposed = []

    def on_step(report, mgr):
        if report.submission % every or len(mgr.maps) < 2:
            return
        keys = sorted(mgr.maps)
        for _ in range(20):
            a, b = (keys[i] for i in rng.choice(len(keys), 2, replace=False))
            if mgr.node_of(a) != mgr.node_of(b):
                break
        else:
            return
        # plausible: a few tens of metres and any heading, with an alignment-like covariance
        z = np.array([rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(-np.pi, np.pi)])
        cov = np.diag([0.5, 1.5, 0.08]) ** 2
        if mgr.root_of(a) == mgr.root_of(b):
            rel = as_xyt(mgr.estimate(a).between(mgr.estimate(b)))
            if np.hypot(*(rel[:2] - z[:2])) < 10:  # keep it wrong: well away from the estimate
                z[:2] += 20
        cand = mgr.propose_fusion(a, b, z, cov)
        proposed.append(cand)

    return on_step, proposed


def test_false_candidates_are_never_accepted_victoria_park(vp_stream):
    cfg = default_config("victoria_park")
    clean = replay(cfg, stream=vp_stream)
    on_step, proposed = _inject_false_candidates(seed=7)
    dirty = replay(cfg, stream=vp_stream, on_step=on_step)
    assert len(proposed) >= 30
    assert {c.decision for c in proposed} <= {"rejected", "pending"}
    assert any(c.decision == "rejected" for c in proposed)
    assert dirty.summary["graph_fusions"] == clean.summary["graph_fusions"]
    assert snapshot(dirty.manager, counters=False) == snapshot(clean.manager, counters=False)


def test_step_report_accounts_for_candidates(vp_stream):
    res = replay(default_config("victoria_park"), stream=vp_stream)
    for r in res.steps:
        assert r.accepted == sum(c.decision == "accepted" for c in r.candidates)
        for c in r.candidates:
            if c.decision in ("accepted", "rejected") and c.chi2 is not None and c.kind == "same-graph":
                assert (c.chi2 <= c.threshold) == (c.decision == "accepted")
        assert set(r.timings) >= {"match", "basis", "solve", "total"}
        assert r.cycles_after - r.cycles_before == len(r.cycles_added) - len(r.cycles_removed)
    assert sum(len(r.graph_fusions) for r in res.steps) == 5


def test_regional_map_is_updated_incrementally(vp_stream):
    mgr = _manager_after(vp_stream, 60)
    center = MapKey(1, 0)
    first = mgr.regional_map(center, hops=2)
    assert not first.incremental and first.center == mgr.node_of(center)
    assert first.poses[first.center].equals(mgr.estimate(first.center), 1e-9)  # anchored at the centre
    assert set(first.poses) == {k for n in first.nodes for k in mgr.members(n)}
    assert all(np.all(np.linalg.eigvalsh(c) > 0) for c in first.covariances.values())
    for _, m in vp_stream.order[60:]:
        mgr.submit(m)
    again = mgr.regional_map(center, hops=2)
    assert again.incremental or again.center != first.center
    # the incremental answer equals a fresh solve of the same region
    mgr._regions.clear()
    fresh = mgr.regional_map(center, hops=2)
    assert set(fresh.poses) == set(again.poses)
    for k in fresh.poses:
        assert fresh.poses[k].equals(again.poses[k], 1e-2)


# --------------------------------------------------------------------------- synthetic park (ground truth)
def _truth_chi2(f, truth) -> float:
    """χ² of a fusion / loop-closure factor's measurement against the true relative pose."""
    true = gtsam.Pose2(*truth[f.a]).between(gtsam.Pose2(*truth[f.b]))
    nu = gtsam.Pose2.Logmap(true.between(gtsam.Pose2(*f.measured)))
    return float(nu @ np.linalg.solve(f.covariance, nu))


@pytest.fixture(scope="module")
def syn_stream():
    return load_stream(default_config("synthetic"))


@pytest.fixture(scope="module")
def syn_clean(syn_stream):
    return replay(default_config("synthetic"), stream=syn_stream, verify=True)


def test_synthetic_park_fusions_and_loop_closures_agree_with_ground_truth(syn_stream, syn_clean):
    mgr = syn_clean.manager
    s = syn_clean.summary
    assert s["graphs"] == 1 and s["verify_mismatches"] == 0
    # not collapsed: distinct nodes with loop-closure chords, many basis cycles
    assert s["nodes"] >= 20 and s["cycles"] >= 20 and s["loop_closures"] > s["fusions_accepted"]
    matches = [f for f in mgr.factors.values() if f.kind in ("fusion", "loop")]
    assert {f.kind for f in matches} == {"fusion", "loop"}
    bound = chi2_quantile(0.999, 3)
    worst = max(_truth_chi2(f, syn_stream.truth) for f in matches)
    assert worst < bound, f"a fusion or loop closure contradicts the ground truth (chi2 {worst:.1f})"


def test_accepted_candidates_fuse_or_close_loops_by_node_overlap(syn_clean):
    mgr = syn_clean.manager
    seen = set()
    for r in syn_clean.steps:
        assert len(r.loop_closures) >= r.chords_added
        for c in r.candidates:
            if c.decision != "accepted":
                assert c.action == ""
                continue
            seen.add(c.action)
            if c.reason != "graph fusion":  # the joining pair of a graph fusion always fuses
                assert (c.action == "fusion") == (c.node_overlap >= mgr.fuse_overlap), c
    assert seen == {"fusion", "loop closure"}
    assert syn_clean.summary["fusions_accepted"] == sum(len(r.fusions) for r in syn_clean.steps)
    assert syn_clean.summary["loop_closures"] == sum(len(r.loop_closures) for r in syn_clean.steps)


def test_a_partial_overlap_adds_a_chord_between_distinct_nodes(syn_stream):
    mgr = MapManager(default_config("synthetic"), robots=syn_stream.maps_by_robot.keys())
    for _, m in syn_stream.order[:40]:
        mgr.submit(m)
    graph = mgr.basis.graph()
    a = MapKey(1, 0)
    # a map of robot 1 far along its own chain, whose node is not adjacent to r1:0's and shares no tree with it
    b = next(
        k for k in sorted(mgr.maps) if k.robot == 1 and k.index > 3 and mgr.node_of(k) != mgr.node_of(a)
        and mgr.node_of(k) not in graph[mgr.node_of(a)] and mgr.node_overlap(a, k) == 0.0
    )
    cycles, factors = len(mgr.basis.cycles()), len(mgr.factors)
    t = syn_stream.truth
    aTb = gtsam.Pose2(*t[a]).between(gtsam.Pose2(*t[b]))
    z, cov = as_xyt(aTb), np.diag([0.3, 0.3, 0.02]) ** 2
    cand = mgr.propose_fusion(a, b, z, cov)
    assert (cand.decision, cand.action, cand.node_overlap) == ("accepted", "loop closure", 0.0)
    kept_z, kept_cov = z.copy(), cov.copy()
    z[0] += 30.0  # the caller reuses its buffers: the stored factor must not follow
    cov[0, 0] = 99.0
    assert mgr.node_of(a) != mgr.node_of(b)  # the two maps stay distinct nodes
    assert mgr.basis.edge_kind(mgr.node_of(a), mgr.node_of(b)) == "chord"
    assert len(mgr.basis.cycles()) == cycles + 1 and len(mgr.factors) == factors + 1
    (f,) = [f for f in mgr.factors.values() if f.kind == "loop" and {f.a, f.b} == {a, b}]
    assert mgr.factors_of_edge(mgr.node_of(a), mgr.node_of(b)) == (f,)
    assert np.array_equal(f.measured, kept_z) and np.array_equal(f.covariance, kept_cov)
    with pytest.raises(ValueError, match="read-only"):  # nor can a reader write into it
        f.measured[0] += 50.0
    mgr.basis.check()
    assert verify_basis(mgr)[0]


def test_false_candidates_are_never_accepted_synthetic_park(syn_stream, syn_clean):
    cfg = default_config("synthetic")
    on_step, proposed = _inject_false_candidates(seed=11, every=2)
    dirty = replay(cfg, stream=syn_stream, on_step=on_step)
    assert len(proposed) >= 30
    assert {c.decision for c in proposed} <= {"rejected", "pending"}
    assert sum(c.decision == "rejected" for c in proposed) >= 20
    assert dirty.summary["graph_fusions"] == syn_clean.summary["graph_fusions"]
    assert snapshot(dirty.manager, counters=False) == snapshot(syn_clean.manager, counters=False)


def _relative_errors(poses, truth, center):
    c, tc = poses[center], gtsam.Pose2(*truth[center])
    return [
        float(np.linalg.norm(c.between(p).translation() - tc.between(gtsam.Pose2(*truth[k])).translation()))
        for k, p in poses.items() if k != center
    ]


@pytest.mark.slow
def test_regional_maps_from_the_mcb_are_nearly_as_accurate_as_the_global_solve():
    # a sparser park than the default: 2-hop regions are a small part of the map (README, regional benchmark)
    cfg = default_config("synthetic")
    syn = dataclasses.replace(cfg.data.synthetic, robots=4, distance=1300.0, size=(400.0, 400.0), trees=3300,
                              sensor_range=10.0)
    cfg = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, synthetic=syn))
    stream = load_stream(cfg)
    mgr = replay(cfg, stream=stream).manager
    assert mgr.graphs() == (MapKey(1, 0),)
    gm = mgr.global_map()
    nodes = sorted(mgr.basis.graph(), key=str)
    centres = [nodes[i] for i in np.random.default_rng(0).choice(len(nodes), 20, replace=False)]
    err = {"minimum": [], "fundamental": []}
    glob = {"minimum": [], "fundamental": []}
    size = {"minimum": [], "fundamental": []}
    for c in centres:
        for basis in err:
            reg = mgr.regional_map(c, hops=2, covariances=False, cycle_basis=basis)
            assert len(reg.poses) < len(gm.poses) / 4  # regional, not global
            err[basis] += _relative_errors(reg.poses, stream.truth, reg.center)
            glob[basis] += _relative_errors({k: gm.poses[k] for k in reg.poses}, stream.truth, reg.center)
            size[basis].append(len(reg.poses))
    ratio = {b: np.mean(err[b]) / np.mean(glob[b]) for b in err}
    assert ratio["minimum"] <= 1.25, ratio
    # the fundamental basis of the same graph gives fewer local cycles: smaller, less accurate regions
    assert ratio["fundamental"] > ratio["minimum"]
    assert np.mean(size["fundamental"]) < np.mean(size["minimum"])


# --------------------------------------------------------------------------- submit is transactional
def _tiny_map(robot, index, trees, tree_cov, ids=None, to_next=(0.0, 0.0, 0.0)):
    trees = np.asarray(trees, float)
    ids = np.arange(len(trees)) if ids is None else np.asarray(ids)
    return LocalMap(robot, index, MapKey(robot, index), gtsam.Pose2(*to_next), np.eye(3) * 0.01, trees,
                    np.tile(np.eye(2) * tree_cov, (len(trees), 1, 1)), ids, np.zeros((1, 3)), 0.5)


def test_three_maps_of_one_place_with_degenerate_tree_covariances_are_refused_up_front():
    # case (B): identical trees, tree covariances 1e-16 I; the fusion's iSAM2 update threw mid-submission,
    # leaving 3 maps and 2 submissions
    rng = np.random.default_rng(0)
    trees = rng.uniform(-10, 10, (8, 2))
    mgr = MapManager(SimpleNamespace(), robots=[1])
    with pytest.raises(SubmitError, match=r"r1:0: tree_covariances\[0\].*ill-conditioned"):
        mgr.submit(_tiny_map(1, 0, trees, 1e-16))
    assert (mgr.submissions, len(mgr.maps), len(mgr.basis.graph())) == (0, 0, 0)
    for i in range(3):  # the same maps with sane covariances fuse as before
        report = mgr.submit(_tiny_map(1, i, trees + rng.normal(0, 1e-6, trees.shape), 1e-4))
    assert [c.decision for c in report.candidates] == ["accepted"]
    assert mgr.submissions == 3 and len(mgr.basis.graph()) == 2  # r1:2 fused into r1:0 (r1:1 is its branch)


def _raise_after(original, exc):
    """``original`` with a failure once it has done its work (its changes are made, then it throws)."""
    def wrapper(*args, **kwargs):
        original(*args, **kwargs)
        raise exc
    return wrapper


# the first Victoria Park submission (from 7, several graphs) that reaches each step of submit
_FAULT_SITES = {
    "_add_node": 7, "_fuse_graphs": 7, "_contract": 7, "_link": 7, "_fuse_same_graph": 8, "_loop_closure": 10,
}


class _Injected(Exception):
    """A failure no code handles (gtsam's RuntimeError in a candidate rejects just that candidate)."""


@pytest.mark.parametrize("site", sorted(_FAULT_SITES))
def test_a_failure_inside_submit_leaves_the_manager_exactly_as_before(vp_stream, site, monkeypatch):
    n = _FAULT_SITES[site]
    mgr = _manager_after(vp_stream, n)
    before = snapshot(mgr)
    regions = len(mgr._regions)
    called = []
    original = getattr(mgr, site)
    monkeypatch.setattr(mgr, site, _raise_after(lambda *a, **k: called.append(original(*a, **k)),
                                                _Injected("\ninjected\nfailure\n\nadvice that is cut")))
    key = vp_stream.order[n][1].key
    with pytest.raises(SubmitError, match=f"local map {key} refused, the manager is unchanged: _Injected: injected failure$"):
        mgr.submit(vp_stream.order[n][1])
    assert called, f"{site} was not reached at submission {n}"
    assert snapshot(mgr) == before and len(mgr._regions) == regions
    mgr.basis.check()
    monkeypatch.undo()
    # the same map again, then the next: exactly what a run that never failed gives (the iSAM2 undo is faithful)
    for i in (n, n + 1):
        mgr.submit(vp_stream.order[i][1])
        assert snapshot(mgr) == snapshot(_manager_after(vp_stream, i + 1))


def test_a_gtsam_failure_in_a_later_isam2_update_rejects_that_candidate(vp_stream, monkeypatch):
    # submission 8: the branch update succeeds, the fusion's update changes iSAM2 and then throws;
    # the submission is undone and redone with that candidate rejected (it used to refuse the map)
    from mrslam.backend.solver import IncrementalSolver

    n = 8
    mgr = _manager_after(vp_stream, n)
    before = snapshot(mgr)
    original = IncrementalSolver.update
    calls = []

    def update(self, *args, **kwargs):
        original(self, *args, **kwargs)
        calls.append(self)
        if len(calls) == 2:
            time.sleep(0.25)  # a slow failed round
            raise RuntimeError("\nIndeterminate linear system detected while working near variable\n1 (Symbol: 1).")

    monkeypatch.setattr(IncrementalSolver, "update", update)
    considered = []
    consider = MapManager._consider

    def slow_consider(self, *args):
        considered.append(1)
        if len(considered) == 1:  # the first round's first candidate: matching that the undo throws away
            time.sleep(0.25)
        return consider(self, *args)

    monkeypatch.setattr(MapManager, "_consider", slow_consider)
    report = mgr.submit(vp_stream.order[n][1])
    monkeypatch.undo()
    assert len(calls) > 2  # the failed round's two updates, then the redo's
    # the report's phases count the undone round too (they covered the last round only; then its matching
    # was still lost, the candidate loop raising before "match" was set)
    assert report.timings["solve"] >= 0.25 and report.timings["match"] >= 0.25
    assert report.timings["total"] >= report.timings["solve"] + report.timings["match"]
    rejected = [c for c in report.candidates if c.reason.startswith("the solver could not apply it")]
    assert len(rejected) == 1 and rejected[0].decision == "rejected"
    assert rejected[0].reason.endswith("RuntimeError: Indeterminate linear system detected while working near variable 1 (Symbol: 1).")
    assert mgr.submissions == before["submissions"] + 1
    assert mgr.counters["fusions_rejected"] == before["counters"].get("fusions_rejected", 0) + 1
    mgr.basis.check()
    assert verify_basis(mgr) == (True, True)
    for i in (n + 1, n + 2):
        mgr.submit(vp_stream.order[i][1])


def test_a_failing_proposal_leaves_the_manager_unchanged(vp_stream, monkeypatch):
    mgr = _manager_after(vp_stream, 30)
    a = MapKey(1, 0)
    b = next(k for k in sorted(mgr.maps) if mgr.root_of(k) == mgr.root_of(a) and mgr.node_of(k) != mgr.node_of(a))
    z = mgr.estimate(a).between(mgr.estimate(b))  # consistent: would be accepted
    before = snapshot(mgr)
    for site in ("_fuse_same_graph", "_loop_closure"):
        monkeypatch.setattr(mgr, site, _raise_after(getattr(mgr, site), RuntimeError("injected")))
    with pytest.raises(GraphError, match="unchanged: RuntimeError: injected"):
        mgr.propose_fusion(a, b, z, np.diag([0.3, 0.3, 0.02]) ** 2)
    assert snapshot(mgr) == before
    with pytest.raises(ValueError, match="ill-conditioned"):
        mgr.propose_fusion(a, b, z, np.diag([1.0, 1.0, 1e-16]))


def test_tree_ids_group_correctly_whatever_their_size():
    # the landmark key was graph * (max id + 1) + id: with ids near 2**62 it overflowed int64
    big = 2**62
    mgr = MapManager(SimpleNamespace(), robots=[1, 2, 3])
    for r in (1, 2, 3):
        mgr.submit(_tiny_map(r, 0, [[r, 0.0], [0.0, r]], 0.01, ids=np.array([1, big], np.int64)))
    gm = mgr.global_map()
    assert set(gm.landmarks) == {1, big}
    assert set(gm.landmark_graph.values()) == {MapKey(1, 0)}  # robot 1's graph has priority
    assert np.allclose(gm.landmarks[1], [1, 0]) and np.allclose(gm.landmarks[big], [0, 1])
    with pytest.raises(SubmitError, match=r"r1:1: tree ids must be non-negative"):
        mgr.submit(_tiny_map(1, 1, [[1.0, 2.0]], 0.01, ids=[-1]))


def test_submit_keeps_its_own_read_only_copy_of_the_arrays():
    m = _tiny_map(1, 0, [[1.0, 2.0], [3.0, 4.0]], 0.01)
    mgr = MapManager(SimpleNamespace(), robots=[1])
    mgr.submit(m)
    before = snapshot(mgr)
    stored = mgr.maps[MapKey(1, 0)]
    for name in ("to_next_covariance", "trees", "tree_covariances", "tree_ids", "trajectory"):
        assert not getattr(stored, name).flags.writeable, name
        assert not np.shares_memory(getattr(stored, name), getattr(m, name)), name
    m.trees[0] = (100.0, 100.0)
    m.tree_covariances[:] = 1e3
    m.tree_ids[0] = 7
    m.to_next_covariance[:] = 0.0
    assert snapshot(mgr) == before
    assert np.allclose(mgr.global_map().landmarks[0], [1, 2])


def test_submit_keeps_its_own_pose_ids_and_refuses_malformed_ones():
    # review: pose_ids was never checked and the caller's object was stored, so a list stayed shared
    ids = [10, 20]
    mgr = MapManager(SimpleNamespace(), robots=[1])
    mgr.submit(dataclasses.replace(_tiny_map(1, 0, [[1.0, 2.0]], 0.01), pose_ids=ids))
    ids[0] = 99
    assert mgr.maps[MapKey(1, 0)].pose_ids == (10, 20) and type(mgr.maps[MapKey(1, 0)].pose_ids[0]) is int
    before = snapshot(mgr)
    for bad in ((1,), (1, 2, 3), ("1", "2"), (1.5, 2), None, np.array([[0, 1], [2, 3]])):
        with pytest.raises(SubmitError, match=r"^local map r1:1: pose_ids must be two integers") as info:
            mgr.submit(dataclasses.replace(_tiny_map(1, 1, [[1.0, 2.0]], 0.01), pose_ids=bad))
        assert "\n" not in str(info.value), str(info.value)  # review: an array's repr spanned lines
        assert snapshot(mgr) == before


# --------------------------------------------------------------------------- regional_map arguments and cache
@pytest.mark.parametrize(
    "kwargs,name",
    [({"radius": float("nan")}, "radius"), ({"radius": float("inf")}, "radius"), ({"radius": -1.0}, "radius"),
     ({"radius": "5"}, "radius"), ({"radius": True}, "radius"), ({"hops": 1.5}, "hops"), ({"hops": True}, "hops"),
     ({"hops": "2"}, "hops"), ({"hops": -1}, "hops"), ({"hops": float("nan")}, "hops"),
     ({"hops": 2, "radius": "x"}, "radius"), ({"cycle_basis": "nope"}, "cycle_basis")],
)
def test_regional_map_refuses_bad_hops_and_radius(vp_stream, kwargs, name):
    mgr = _manager_after(vp_stream, 20)
    mgr.regional_map(MapKey(1, 2), hops=1)
    before, cache = snapshot(mgr), list(mgr._regions)
    value = kwargs[name]
    with pytest.raises(ValueError, match=rf"regional_map: {name} must .*got {re.escape(repr(value))}$"):
        mgr.regional_map(MapKey(1, 3), **kwargs)
    assert snapshot(mgr) == before and list(mgr._regions) == cache


def test_regional_cache_keeps_the_most_recently_used_regions(vp_stream):
    mgr = _manager_after(vp_stream, 60)
    keys = sorted(mgr.maps)
    assert len(keys) > manager_module.REGION_CACHE_SIZE + 2
    first = keys[0]
    mgr.regional_map(first, hops=1)
    for k in keys[1 : manager_module.REGION_CACHE_SIZE + 3]:
        mgr.regional_map(k, hops=1, covariances=False)
        if k == keys[5]:
            assert mgr.regional_map(first, hops=1).incremental  # still cached, and now recently used
    assert len(mgr._regions) == manager_module.REGION_CACHE_SIZE
    assert (first, None, 1, "minimum") in mgr._regions
    assert (keys[1], None, 1, "minimum") not in mgr._regions  # the least recently used went first
    assert mgr.regional_map(keys[1], hops=np.int64(1)).incremental is False
    assert mgr.regional_map(keys[1], hops=1).incremental  # np.int64(1) and 1 are the same region


def test_regional_map_without_the_cache_leaves_it_exactly_as_it_was(vp_stream):
    # a viewer solving its own regions used to fill the cache, so later calls depended on it
    mgr = _manager_after(vp_stream, 30)
    a, b = sorted(mgr.maps)[:2]
    mgr.regional_map(a, hops=1)
    mgr.regional_map(b, hops=1)
    order = list(mgr._regions)
    solvers = {k: v.solver for k, v in mgr._regions.items()}
    fresh = mgr.regional_map(a, hops=1, cache=False)
    assert fresh.incremental is False
    again = mgr.regional_map(MapKey(2, 0), hops=2, cache=False)  # a region not cached at all
    assert again.incremental is False
    assert list(mgr._regions) == order  # nothing added, nothing moved to most recent
    assert {k: v.solver for k, v in mgr._regions.items()} == solvers
    assert mgr.regional_map(a, hops=1).incremental  # the cached one is still there
    with pytest.raises(ValueError, match=r"regional_map: cache must be True or False, got 'no'"):
        mgr.regional_map(a, hops=1, cache="no")


def test_a_chi2_of_an_indefinite_covariance_is_not_a_number_that_passes():
    # np.linalg.solve took diag(1, 1, -1): a chi2 of -4 would pass every threshold
    nu = np.array([0.0, 0.0, 2.0])
    assert manager_module._mahalanobis(nu, np.diag([1.0, 1.0, 4.0])) == 1.0
    with pytest.raises(np.linalg.LinAlgError):
        manager_module._mahalanobis(nu, np.diag([1.0, 1.0, -1.0]))  # its callers make it None: not testable


def _tight_manager(factorization: str) -> MapManager:
    """The synthetic park's first 6 steps with every to_next covariance at MIN_VARIANCE (1e-12):
    all accepted, and r3:4's region then meets "Indeterminate linear system" in its
    marginals under Cholesky (its update does not)."""
    config = default_config("synthetic", overrides={"solver.factorization": factorization})
    mgr = MapManager(config)
    for _, lm in load_stream(default_config("synthetic"), max_steps=6).order:
        mgr.submit(dataclasses.replace(lm, to_next_covariance=np.eye(3) * 1e-12))
    return mgr


def test_regional_covariances_fall_back_to_qr_as_updates_do():
    # regional_map raised gtsam's bare RuntimeError (its page of advice, no centre named)
    # and kept the broken region cached, so every later call failed the same way
    mgr = _tight_manager("auto")
    region = mgr.regional_map("r3:4")
    assert set(region.covariances) == set(region.poses)
    assert all(np.all(np.isfinite(c)) for c in region.covariances.values())
    (entry,) = mgr._regions.values()
    # auto switched, as a failed update makes it (if Cholesky no longer fails here, find another case)
    assert entry.solver.factorization == "qr", "the region's marginals no longer fail with Cholesky"
    assert mgr.regional_map("r3:4").incremental  # cached once it worked
    fresh = mgr.regional_map("r3:4", cache=False)
    assert max(abs(fresh.poses[k].x() - region.poses[k].x()) for k in region.poses) < 1e-6


def test_covariances_that_fail_with_cholesky_say_where_and_leave_the_solver_usable():
    from mrslam.backend.solver import IncrementalSolver

    mgr = _tight_manager("auto")
    mgr.regional_map("r3:4", covariances=False)
    (entry,) = mgr._regions.values()  # the region's factors, solved with Cholesky alone
    chol = IncrementalSolver(factorization="cholesky")
    chol.update(dict(entry.solver.factors), entry.solver.estimates(), iterate=True)
    failing = []
    for k in chol.keys():
        try:
            chol.marginal_covariance(k)
        except RuntimeError as e:
            failing.append((k, str(e)))
    assert failing, "the case no longer fails with Cholesky: find another"
    key, message = failing[0]
    assert re.match(rf"IncrementalSolver.marginal_covariance\({re.escape(repr(key))}\): iSAM2 failed with cholesky: "
                    r"Indeterminate linear system", message), message
    assert chol.factorization == "cholesky" and chol.estimates()  # a read does not break the solver
    chol.update(iterate=True)
    with pytest.raises(RuntimeError, match=r"joint_covariance\(.*\): iSAM2 failed with cholesky"):
        chol.joint_covariance([key])
    auto = IncrementalSolver(factorization="auto")
    auto.update(dict(entry.solver.factors), entry.solver.estimates(), iterate=True)
    assert np.all(np.isfinite(auto.marginal_covariance(key))) and auto.factorization == "qr"


def test_an_extra_robot_for_the_remainder_is_known_to_the_manager():
    """``remainder = "extra_robot"`` deals the maps beyond ``maps_per_robot`` to one
    more robot: a manager built from the config alone must accept its maps."""
    from mrslam.config import config_from_dict
    from mrslam.protocol import load_stream

    cfg = config_from_dict({"protocol": {"maps_per_robot": [5, 5], "remainder": "extra_robot"}})
    stream = load_stream(cfg)
    assert sorted(stream.maps_by_robot) == [1, 2, 3]
    mgr = MapManager(cfg)
    assert mgr.robots == frozenset({1, 2, 3})
    first = {}
    for _, m in stream.order:
        first.setdefault(m.robot, m)
    mgr.submit(first[3])  # robot 3's first map is accepted
    other = config_from_dict({"protocol": {"maps_per_robot": [5, 5], "remainder": "last_robot"}})
    assert MapManager(other).robots == frozenset({1, 2})


@pytest.mark.parametrize(
    "config, needle",
    [
        (SimpleNamespace(solver=SimpleNamespace(relinearize_skip=0)), "relinearize_skip"),
        (SimpleNamespace(solver=SimpleNamespace(relinearize_skip=2**40)), "relinearize_skip"),
        (SimpleNamespace(solver=SimpleNamespace(relinearize_threshold=float("nan"))), "relinearize_threshold"),
        (SimpleNamespace(regional=SimpleNamespace(hops=-5)), "hops"),
        (dataclasses.replace(default_config(), solver=dataclasses.replace(default_config().solver, relinearize_skip=0)),
         "relinearize_skip"),
    ],
)
def test_a_config_built_in_python_is_checked_before_it_reaches_isam2(config, needle):
    # relinearize_skip = 0 used to kill the process (SIGFPE in gtsam) at the first submit
    with pytest.raises(ConfigError, match=needle):
        MapManager(config, robots=[1])


@pytest.mark.parametrize(
    "section, values, needle",
    [
        ("fusion", {"min_shared_trees": 2.7}, "min_shared_trees must be an integer"),
        ("fusion", {"min_shared_trees": 1}, "min_shared_trees must be >= 2"),
        ("fusion", {"min_paired_nodes": True}, "min_paired_nodes must be an integer"),
        ("fusion", {"confidence": 1.5}, "confidence must be in (0, 1)"),
        ("fusion", {"min_shared_ratio": "0.3"}, "min_shared_ratio must be a finite real number"),
        ("fusion", {"fuse_overlap": 0.0}, "fuse_overlap must be in (0, 1]"),
        ("solver", {"root_prior_sigmas": (0.001, 0.001)}, "root_prior_sigmas must be three numbers in"),
        ("solver", {"root_prior_sigmas": (0.001, 0.001, -1.0)}, "root_prior_sigmas must be three numbers in"),
        ("solver", {"root_prior_sigmas": (1e6, 1e6, 1e6)}, "root_prior_sigmas must be three numbers in"),
        ("solver", {"root_prior_sigmas": (True, True, True)}, "root_prior_sigmas must be three numbers in"),
        ("solver", {"root_prior_sigmas": ("0.001",) * 3}, "root_prior_sigmas must be three numbers in"),
        ("solver", {"factorization": "QR"}, "factorization must be one of ['auto', 'cholesky', 'qr'], got 'QR'"),
        ("solver", {"factorization": None}, "factorization must be one of"),
        ("fusion", {"confidence": 10**400}, "confidence must be a finite real number"),
        ("regional", {"hops": 1.5}, "hops must be an integer"),
    ],
)
def test_every_setting_the_manager_reads_is_checked(section, values, needle):
    # int() used to turn 2.7 into 2 and True into 1 without a word
    with pytest.raises(ConfigError) as err:
        MapManager(SimpleNamespace(**{section: SimpleNamespace(**values)}), robots=[1])
    assert f"[{section}] {needle}" in str(err.value)


@dataclasses.dataclass(slots=True)
class _SlottedRegional:
    hops: int


@dataclasses.dataclass(slots=True)
class _SlottedConfig:
    regional: object = None


@dataclasses.dataclass(slots=True)
class _SlottedWithNotes:
    regional: object = None
    notes: str = ""


@pytest.mark.parametrize("config, error, needle", [
    # a user's report: each of these ran with the built-in defaults, the settings dropped without a word
    ({"fusion": {"confidence": 0.5}}, TypeError,
     "MapManager: config must be a mrslam Config (a dict: mrslam.config.config_from_dict(...)), got dict"),
    ("synthetic", TypeError, "(a name or path: mrslam.default_config(...) / mrslam.load_config(...)), got str"),
    (3, TypeError, "MapManager: config must be a mrslam Config, got int"),
    (SimpleNamespace(fusion={"confidence": 0.5}), TypeError,
     "MapManager: config.fusion must be a FusionConfig (or an object with its settings as attributes), got dict"),
    (SimpleNamespace(solver="qr"), TypeError, "config.solver must be a SolverConfig"),
    (SimpleNamespace(fusoin=SimpleNamespace(confidence=0.5)), ConfigError,
     "MapManager: config has unknown section 'fusoin'; valid sections: data, local_maps, protocol, fusion, regional, solver"),
    (SimpleNamespace(fusion=SimpleNamespace(confidnce=0.5, min_tree=1)), ConfigError,
     "MapManager: config.fusion: unknown keys 'confidnce', 'min_tree'; valid keys: min_shared_trees, min_shared_ratio,"),
    # the protocol says which robots may submit: a dict or a misspelling let any robot in
    (SimpleNamespace(protocol={"maps_per_robot": [3, 3]}), TypeError, "config.protocol must be a ProtocolConfig"),
    (SimpleNamespace(protocol=SimpleNamespace(maps_per_robots=[3, 3])), ConfigError,
     "MapManager: config.protocol: unknown key 'maps_per_robots'; valid keys: maps_per_robot, remainder, robots"),
    (_SlottedWithNotes(regional=RegionalConfig(2), notes="x"), ConfigError, "config has unknown section 'notes'"),
])
def test_a_config_whose_settings_would_be_ignored_is_refused(config, error, needle):
    with pytest.raises(error) as info:
        MapManager(config)
    assert needle in str(info.value)


def test_configs_built_in_python_still_work():
    from collections import namedtuple

    mgr = MapManager(SimpleNamespace(name="mine", fusion=SimpleNamespace(confidence=0.5)))
    assert mgr.confidence == 0.5
    # review: a namedtuple or a slotted dataclass section has its settings as attributes too
    assert MapManager(SimpleNamespace(regional=namedtuple("R", "hops")(3))).regional_hops == 3
    assert MapManager(SimpleNamespace(regional=_SlottedRegional(4))).regional_hops == 4
    assert MapManager(_SlottedConfig(regional=RegionalConfig(5))).regional_hops == 5
    assert MapManager(SimpleNamespace(protocol=SimpleNamespace(robots=3))).robots == {1, 2, 3}
    # the docstring's other two: a sequence of one entry per robot, and the counts a Config deals
    assert MapManager(SimpleNamespace(protocol=SimpleNamespace(robots=["run a", "run b"]))).robots == {1, 2}
    assert MapManager(default_config("victoria_park")).robots == set(range(1, 7))
    assert MapManager(None).confidence == FusionConfig.confidence  # None: every default
    cfg = default_config("synthetic")
    mgr = MapManager(dataclasses.replace(cfg, fusion=dataclasses.replace(cfg.fusion, confidence=0.9)))
    assert mgr.confidence == 0.9 and mgr.min_shared_trees == cfg.fusion.min_shared_trees


def test_numpy_settings_are_numbers():
    mgr = MapManager(SimpleNamespace(fusion=SimpleNamespace(min_shared_trees=np.int64(5), confidence=np.float32(0.95))))
    assert mgr.min_shared_trees == 5 and isinstance(mgr.min_shared_trees, int) and abs(mgr.confidence - 0.95) < 1e-6


@pytest.mark.parametrize("robots, error, needle", [
    ([1.7], TypeError, "MapManager: robots must be ints >= 1, got 1.7 (float)"),  # was robot 1, without a word
    ([1, True], TypeError, "got True (bool)"),
    ([0, 1], ValueError, "got 0"),
    (5, TypeError, "robots must be an iterable of robot numbers (ints >= 1), got 5 (int)"),  # was "'int' object is not iterable"
    # was accepted, and every submit then refused as "unknown robot 1 (known: [])"
    ([], ValueError, "MapManager: robots=[] (list) admits no robot; give robot numbers >= 1 (or None: any robot)"),
])
def test_robots_are_checked(robots, error, needle):
    with pytest.raises(error, match=re.escape(needle)):
        MapManager(SimpleNamespace(), robots=robots)
    assert MapManager(SimpleNamespace(), robots=[np.int64(2), 1]).robots == {1, 2}


@pytest.mark.parametrize("protocol", [SimpleNamespace(robots=0), SimpleNamespace(robots=-3)])
def test_a_config_that_admits_no_robot_is_refused(protocol):
    with pytest.raises(ValueError, match=r"^MapManager: the config's \[protocol\] \(robots, maps_per_robot\) admits no robot"):
        MapManager(SimpleNamespace(protocol=protocol))
    assert MapManager(SimpleNamespace(protocol=SimpleNamespace())).robots is None  # says nothing: any robot


@pytest.mark.parametrize("value", ["foo", float("inf"), float("nan"), 0.5, True, None])
def test_alignment_inflation_is_checked(value):
    # "foo" gave a bare float() error; inf was taken, and every candidate then failed with numpy warnings
    with pytest.raises(ValueError, match=r"alignment_inflation must be 'trees' or a finite number >= 1"):
        MapManager(SimpleNamespace(), alignment_inflation=value)
    assert MapManager(SimpleNamespace(), alignment_inflation=2).alignment_inflation == 2


# ----------------------------------------------------- gaps a mutation run of the suite found (each test
# fails with the mutant it names: the code it guards was changed and no test noticed)
def _tiny(robot, index, xy, tree_id, to_next=(0.0, 0.0, 0.0)):
    return _tiny_map(robot, index, [xy], 0.01, ids=[tree_id], to_next=to_next)


_PAIR_COV = np.diag([0.1, 0.1, 0.01]) ** 2


def test_a_failed_submission_takes_back_the_cross_graph_pair_it_queued(monkeypatch):
    # mutant: the transaction saved `_pending` by reference, so a pair queued before the failure stayed
    from mrslam.datasets import synthetic_park
    from mrslam.localmap import build_local_maps

    park = synthetic_park(robots=2, size=(60.0, 50.0), trees=60, distance=95.0)
    maps = [m for r, run in enumerate(park.runs, 1) for m in build_local_maps(run, 30.0, robot=r, keep_remainder=False)]
    mgr = MapManager(default_config("synthetic"))
    for m in maps[:3]:
        mgr.submit(m)
    before = snapshot(mgr)
    monkeypatch.setattr(mgr, "_consider", _raise_after(mgr._consider, RuntimeError("injected")))
    with pytest.raises(SubmitError):
        mgr.submit(maps[3])
    assert mgr.pending == () and snapshot(mgr) == before
    monkeypatch.undo()
    mgr.submit(maps[3])  # and then the same as a manager that never failed
    clean = MapManager(default_config("synthetic"))
    for m in maps[:4]:
        clean.submit(m)
    assert snapshot(mgr) == snapshot(clean)


def test_a_cached_region_whose_centre_was_fused_away_is_solved_afresh(vp_stream):
    # mutant: without the anchor test the cache kept r3:0's old node, and the update raised KeyError
    mgr = _manager_after(vp_stream, 7)
    first = mgr.regional_map("r3:0", hops=1)
    assert first.center == MapKey(3, 0)
    mgr.submit(vp_stream.order[7][1])  # r2:1: r3:0 is fused into node r2:0
    assert mgr.node_of("r3:0") == MapKey(2, 0)
    again = mgr.regional_map("r3:0", hops=1)
    assert again.center == MapKey(2, 0) and again.incremental is False


def test_the_reported_chi2_of_a_graph_fusion_tests_the_pairs_against_each_other():
    # mutant: the pairwise tests of the agreeing pairs were dropped; only the reported chi2 showed it
    mgr = MapManager(SimpleNamespace(fusion=SimpleNamespace(min_paired_nodes=3)), robots=[1, 2])
    mgr.submit(_tiny(1, 0, [1, 1], 1, to_next=(10.0, 0.0, 0.0)))
    mgr.submit(_tiny(1, 1, [2, 2], 2, to_next=(10.0, 0.0, 0.0)))
    mgr.submit(_tiny(1, 2, [4, 4], 4))
    mgr.submit(_tiny(2, 0, [3, 3], 3))
    cov = np.diag([0.2, 0.2, 0.02]) ** 2
    mgr.propose_fusion("r1:0", "r2:0", np.array([5.25, 5.0, 0.0]), cov)
    c2 = mgr.propose_fusion("r1:1", "r2:0", np.array([-5.25, 5.0, 0.0]), cov)
    c3 = mgr.propose_fusion("r1:2", "r2:0", np.array([-15.0, 5.0, 0.0]), cov)
    assert c3.decision == "accepted" and len(mgr.graphs()) == 1
    assert c3.chi2 == pytest.approx(c2.chi2, rel=0.05)  # the two waiting pairs disagree by 0.5 m (mutant: 0.65)


def test_an_absorbed_graphs_root_prior_is_dropped():
    # mutant: the prior of the graph absorbed by a graph fusion stayed among the factors
    from mrslam.runner import demo_run

    mgr, _ = demo_run()
    assert len(mgr.graphs()) == 1
    assert [f.a for f in mgr.factors.values() if f.kind == "prior"] == list(mgr.graphs())


def test_waiting_pairs_are_tested_again_after_their_graphs_fuse():
    # mutant: the pairs left waiting were forgotten after the graph fusion (no test ran that code at all)
    mgr = MapManager(SimpleNamespace(), robots=[1, 2])
    mgr.submit(_tiny(1, 0, [1, 1], 1, to_next=(10.0, 0.0, 0.0)))
    mgr.submit(_tiny(1, 1, [2, 2], 2))
    mgr.submit(_tiny(2, 0, [3, 3], 3))
    c1 = mgr.propose_fusion("r1:1", "r2:0", np.array([20.0, 20.0, 1.0]), _PAIR_COV)  # wrong: waits
    c2 = mgr.propose_fusion("r1:0", "r2:0", np.array([5.0, 5.0, 0.0]), _PAIR_COV)  # right: waits
    assert (c1.decision, c2.decision) == ("pending", "pending") and len(mgr.pending) == 2
    mgr.propose_fusion("r1:1", "r2:0", np.array([-5.0, 5.0, 0.0]), _PAIR_COV)  # right: the graphs fuse
    assert len(mgr.graphs()) == 1
    assert mgr.pending == ()  # the wrong pair was taken up again, within one graph now


def test_a_regional_map_is_anchored_by_its_centre_alone():
    # mutant: the region also kept its nodes' root prior, a second anchor pinning the graph's root
    from mrslam.runner import demo_run

    mgr, _ = demo_run()
    region = mgr.regional_map("r1:2", hops=1)
    root = MapKey(1, 0)
    assert root in region.poses and root != region.center
    assert np.trace(region.covariances[root]) > 100 * np.trace(mgr.root_prior_covariance)


@pytest.mark.parametrize("shared, candidates", [(3, 0), (4, 1)])
def test_two_maps_are_a_candidate_from_min_shared_trees_on(shared, candidates):
    # mutant: `>=` became `>`; only a fault-injection site's submission number noticed, never the threshold
    xy = [[3.0 * i, 2.0 + i * i] for i in range(shared)]
    mgr = MapManager(SimpleNamespace(), robots=[1, 2])  # min_shared_trees = 4 (the default)
    mgr.submit(_tiny_map(1, 0, xy, 0.01, ids=list(range(shared))))
    report = mgr.submit(_tiny_map(2, 0, xy, 0.01, ids=list(range(shared))))
    assert len(report.candidates) == candidates
    assert all(c.shared_trees == shared for c in report.candidates)


def test_a_refused_submission_undoes_the_basis_and_counters_the_caller_holds(vp_stream):
    # the undo used to put saved copies in place: a held manager.basis kept the refused map
    mgr = _manager_after(vp_stream, 40)
    basis, counters = mgr.basis, mgr.counters
    nodes, weight, counted = sorted(map(str, basis.nodes())), basis.weight(), dict(counters)
    nxt = vp_stream.order[40][1]

    def fail(*args, **kwargs):
        raise RuntimeError("injected failure after the node was added")

    mgr._overlaps = fail  # runs after the node and its branch are in
    with pytest.raises(SubmitError, match="injected failure"):
        mgr.submit(nxt)
    del mgr._overlaps
    assert mgr.basis is basis and mgr.counters is counters
    assert sorted(map(str, basis.nodes())) == nodes and basis.weight() == weight and dict(counters) == counted
    basis.check()
    mgr.submit(nxt)
    assert mgr.basis is basis and mgr.node_of(nxt.key) in basis
    assert snapshot(mgr, counters=False) == snapshot(_manager_after(vp_stream, 41), counters=False)


def test_the_poses_a_manager_hands_out_are_copies(vp_stream):
    # writing into maps[k].to_next or estimate(k) (Pose2.deserialize) changed the manager
    mgr = _manager_after(vp_stream, 6)
    ref = _manager_after(vp_stream, 7)
    k = MapKey(1, 0)
    far = gtsam.Pose2(-5e5, 0, 0).serialize()
    mgr.maps[k].to_next.deserialize(far)
    mgr.estimate(k).deserialize(far)
    mgr.submit(vp_stream.order[6][1])
    assert snapshot(mgr) == snapshot(ref)


def _submit_with_a_poor_covariance(factorization):
    """The synthetic stream's first 4 steps, r2:0's to_next covariance at the edge of what
    check_conditioning accepts (sigma_theta 1e-6): (manager, candidates gtsam could not apply)."""
    config = default_config("synthetic", {"solver.factorization": factorization})
    stream = load_stream(config, max_steps=4)
    mgr = MapManager(config)
    unsolvable = []
    for step, m in stream.order:
        if m.key == MapKey(2, 0):
            m = dataclasses.replace(m, to_next_covariance=np.diag([1e-2, 1e-2, 1e-12]))
        report = mgr.submit(m, step=step)
        unsolvable += [c for c in report.candidates if "the solver could not apply it" in c.reason]
    assert len(mgr.maps) == len(stream.order)  # every map accepted
    mgr.basis.check()
    assert verify_basis(mgr) == (True, True)
    return mgr, unsolvable


def test_a_candidate_gtsam_cannot_solve_is_rejected_and_the_robot_goes_on():
    # with Cholesky, that covariance made the graph fusion of r2's next map indeterminate in
    # iSAM2: that map was refused at every try (so robot 2 could never go on), blamed on 'variable 0'
    mgr, unsolvable = _submit_with_a_poor_covariance("cholesky")
    assert unsolvable and all(c.decision == "rejected" for c in unsolvable)
    assert "Indeterminate linear system" in unsolvable[0].reason
    assert set(mgr.factorizations().values()) == {"cholesky"}


def test_under_auto_the_candidate_cholesky_cannot_solve_is_applied_with_qr():
    mgr, unsolvable = _submit_with_a_poor_covariance("auto")
    assert unsolvable == []
    cholesky, _ = _submit_with_a_poor_covariance("cholesky")
    assert mgr.counters["fusions_accepted"] > cholesky.counters["fusions_accepted"]
    assert mgr.counters.get("fusions_rejected", 0) == 0
    assert "qr" in mgr.factorizations().values()
    config = default_config("synthetic", {"solver.factorization": "qr"})
    qr = MapManager(config)
    qr.submit(load_stream(config, max_steps=1).order[0][1])
    assert list(qr.factorizations().values()) == ["qr"]


def test_a_waiting_pair_gtsam_cannot_solve_is_rejected_itself(vp_stream, monkeypatch):
    # a waiting pair re-tested after its graphs fused was blamed on the submission's own
    # candidate: the fusion was undone, the pair stayed waiting, and 42 innocent candidates
    # were rejected over the next 48 submissions, the two graphs never fusing
    mgr = _manager_after(vp_stream, 12)
    q = (MapKey(1, 1), MapKey(6, 0))
    assert mgr.root_of(q[0]) != mgr.root_of(q[1])
    assert mgr.propose_fusion(*q, np.array([50.0, 0, 0]), np.eye(3) * 0.01).decision == "pending"
    original = mgr._decide

    def decide(a, b, *args):
        if (a, b) == q:  # stands for gtsam failing on that pair
            raise RuntimeError("\nIndeterminate linear system detected while working near variable\n7 (Symbol: 7).")
        return original(a, b, *args)

    monkeypatch.setattr(mgr, "_decide", decide)
    unsolvable = []
    for _, m in vp_stream.order[12:60]:
        unsolvable += [c for c in mgr.submit(m).candidates if "could not apply" in c.reason]
    assert [(c.a, c.b) for c in unsolvable] == [q]
    assert unsolvable[0].reason.startswith("waiting pair re-tested after graph fusion: the solver could not apply it")
    assert mgr.pending == () and len(mgr.graphs()) == len(_manager_after(vp_stream, 60).graphs()) == 1


def test_a_bug_inside_a_candidate_refuses_the_map_rather_than_the_candidate(vp_stream, monkeypatch):
    # only gtsam's plain RuntimeError rejects a candidate: a RecursionError (a RuntimeError
    # subclass) from our own code was taken for one, and the map was accepted without an error
    mgr = _manager_after(vp_stream, 12)
    before = snapshot(mgr)

    def add_edge(*args, **kwargs):
        raise RecursionError("maximum recursion depth exceeded")

    monkeypatch.setattr(mgr.basis, "add_edge", add_edge)
    with pytest.raises(SubmitError, match="refused, the manager is unchanged: RecursionError"):
        mgr.submit(vp_stream.order[12][1])
    monkeypatch.undo()
    assert snapshot(mgr) == before


def test_an_ill_conditioned_alignment_rejects_its_candidate_not_the_map(vp_stream, monkeypatch):
    # PoseFactor now checks its covariance: an alignment covariance it refuses would have
    # refused the whole submission (a ValueError while the factor was built)
    mgr = _manager_after(vp_stream, 12)
    original = manager_module.align_trees

    def degenerate(*args, **kwargs):
        res = original(*args, **kwargs)
        return dataclasses.replace(res, covariance=np.diag([1.0, 1.0, 1e-16]))

    monkeypatch.setattr(manager_module, "align_trees", degenerate)
    report = mgr.submit(vp_stream.order[12][1])
    assert report.candidates and all(c.decision == "rejected" for c in report.candidates)
    assert all(c.reason.startswith("alignment failed: the alignment's covariance") for c in report.candidates)
    assert mgr.submissions == 13


def test_regional_map_with_every_basis_edge_runs_and_keeps_only_real_cycles():
    # cycle_basis="all" had no test; it broke when select_region began to refuse the two-node
    # "cycles" the manager passed for its extra edges (it takes them as edges now)
    from mrslam.runner import demo_run

    mgr, _ = demo_run()
    every = mgr.regional_map("r2:2", hops=1, cycle_basis="all")
    mcb = mgr.regional_map("r2:2", hops=1)
    assert set(every.nodes) == set(mcb.nodes) and set(every.poses) == set(mcb.poses)
    assert every.cycles and all(len(c) >= 3 for c in every.cycles)
    for k in mcb.poses:
        d = every.poses[k].between(mcb.poses[k])
        assert np.hypot(d.x(), d.y()) < 1.0


def test_a_manager_pickles_and_goes_on_as_the_original(vp_stream):
    # "cannot pickle 'gtsam.gtsam.ISAM2' object": a run could not be saved and resumed
    import pickle

    n = len(vp_stream.order) // 2
    mgr = _manager_after(vp_stream, n)
    mgr.regional_map("r1:3", hops=2)  # a cached regional solver goes with it
    again = pickle.loads(pickle.dumps(mgr))
    assert snapshot(again) == snapshot(mgr)  # reads are exactly the saved ones
    for root, solver in mgr._solvers.items():  # iSAM2 rebuilt at the same linearization point: same covariances
        keys = solver.keys()[:6]
        a, b = solver.joint_covariance(keys), again._solvers[root].joint_covariance(keys)
        assert np.abs(a - b).max() <= 1e-10 * np.abs(a).max()
    deep = copy.deepcopy(mgr)  # through IncrementalSolver.copy: exact
    assert snapshot(deep) == snapshot(mgr)
    assert again.regional_map("r1:3", hops=2).poses.keys() == mgr.regional_map("r1:3", hops=2).poses.keys()
    again.basis.check()
    for _, m in vp_stream.order[n:]:
        a, b = mgr.submit(m), again.submit(m)
        assert (a.fusions, a.loop_closures, a.graph_fusions) == (b.fusions, b.loop_closures, b.graph_fusions)
    assert again.counters == mgr.counters and again.graphs() == mgr.graphs()
    worst = max(np.abs(gtsam.Pose2.Logmap(mgr.estimate(k).between(again.estimate(k)))).max() for k in mgr.maps)
    assert worst < 1e-5, worst  # iSAM2's Bayes tree was built afresh: the last digits may differ


def test_copy_copy_of_a_manager_or_a_solver_is_an_independent_copy(syn_stream):
    """``copy.copy`` shared every table, the basis and the solvers (helper-71's report): a
    submission to the copy changed the original, which then refused its own next map
    ("factor id 172 already in the solver"). It is now ``deepcopy``, as ``CycleBasis`` has it."""
    order = syn_stream.order
    mgr = MapManager(default_config("synthetic"), robots=syn_stream.maps_by_robot.keys())
    for _, m in order[:40]:
        mgr.submit(m)
    twin = copy.deepcopy(mgr)
    shallow = copy.copy(mgr)
    assert shallow.basis is not mgr.basis and shallow._solvers is not mgr._solvers
    shallow.submit(order[40][1])
    assert snapshot(mgr) == snapshot(twin)  # the original did not see it
    for _, m in order[40:44]:
        a, b = mgr.submit(m), twin.submit(m)
        assert (a.fusions, a.loop_closures, a.graph_fusions) == (b.fusions, b.loop_closures, b.graph_fusions)
    assert snapshot(mgr) == snapshot(twin)
    solver = next(iter(mgr._solvers.values()))
    other = copy.copy(solver)
    assert other._isam is not solver._isam and other._factors is not solver._factors
    assert other.estimates().keys() == solver.estimates().keys()


def test_a_map_key_pickled_in_another_process_hashes_as_a_fresh_key(monkeypatch):
    """A key cached its hash in its __dict__, and pickle carried it: unpickled in a process
    with another hash seed, a key of text fields was equal to a fresh one but hashed
    differently, so every dict lookup missed (helper-71's report). A pickle made before the
    fix, with the writer's hash inside, loads with the hash dropped."""
    import os
    import pickle
    import subprocess
    import sys

    from mrslam.keys import MapKey

    write = "import pickle, sys; from mrslam.keys import MapKey; k = MapKey('a', 'b'); {k: 1}; " \
            "sys.stdout.buffer.write(pickle.dumps([k, MapKey(1, 2)]))"

    with monkeypatch.context() as patch:  # the reduction a key had before: its __dict__, cached hash included
        patch.setattr(MapKey, "__reduce__", object.__reduce__)
        key = MapKey("a", "b")
        hash(key)
        old = pickle.dumps([key])
        assert b"_hash" in old
    read = "import pickle, sys; from mrslam.keys import MapKey; ks = pickle.loads(sys.stdin.buffer.read()); " \
           "f = MapKey('a', 'b'); print(ks[0] == f, hash(ks[0]) == hash(f), f in {ks[0]: 1})"
    for seed, data in (("1", None), ("2", old)):
        if data is None:
            env = dict(os.environ, PYTHONHASHSEED=seed)
            data = subprocess.run([sys.executable, "-c", write], env=env, capture_output=True, check=True).stdout
        got = subprocess.run([sys.executable, "-c", read], input=data, capture_output=True, check=True,
                             env=dict(os.environ, PYTHONHASHSEED="3")).stdout.decode().split()
        assert got == ["True", "True", "True"], (seed, got)
    key = MapKey(1, 2)
    hash(key)
    assert b"_hash" not in pickle.dumps(key) and pickle.loads(pickle.dumps(key)) == key


_OLD_PROTOCOLS = """
import pickle
from mrslam.runner import demo_run

manager, steps = demo_run()
objects = {
    "MapManager": manager, "LocalMap": next(iter(manager.maps.values())), "GlobalMap": manager.global_map(),
    "RegionalMap": manager.regional_map("r1:1", hops=1), "IncrementalSolver": next(iter(manager._solvers.values())),
}
for name, obj in objects.items():
    for protocol in (0, 1):
        try:
            pickle.dumps(obj, protocol=protocol)
            print(name, protocol, "pickled")
        except Exception as e:
            print(name, protocol, type(e).__name__, e)
    print(name, 2, type(pickle.loads(pickle.dumps(obj, protocol=2))).__name__)
"""


def test_pickle_protocols_0_and_1_are_refused_where_gtsam_would_abort_the_process():
    # a user's report: pickle.dumps(local_map, protocol=1) killed the interpreter (gtsam's Pose2
    # has no reduction for them: "instance allocation failed"), a manager gave an unhelpful
    # "a class that defines __slots__ without defining __getstate__" (the basis's exact sum).
    # In a child process: without the fix the first LocalMap would abort the test run.
    import pickle
    import subprocess
    import sys

    from mrslam.runner import demo_run

    out = subprocess.run([sys.executable, "-c", _OLD_PROTOCOLS], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stdout.splitlines()
    names = ("MapManager", "LocalMap", "GlobalMap", "RegionalMap", "IncrementalSolver")
    assert len(lines) == 3 * len(names), lines
    for name in names:
        for protocol in (0, 1):
            (line,) = [ln for ln in lines if ln.startswith(f"{name} {protocol} ")]
            assert line.startswith(f"{name} {protocol} PicklingError {name} needs pickle protocol 2 or higher, got "
                                   f"{protocol}: the gtsam Pose2 values"), line
        assert f"{name} 2 {name}" in lines  # protocol 2 and up as before
    # the basis is pure Python: every protocol works, and gives the same basis back
    manager, steps = demo_run()
    for protocol in (0, 1):
        back = pickle.loads(pickle.dumps(manager.basis, protocol=protocol))
        back.check(minimum=True)
        assert back.weight() == manager.basis.weight() and back.cycles() == manager.basis.cycles()
    assert pickle.loads(pickle.dumps(steps[-1], protocol=0)) == steps[-1]  # no Pose2 in a step report


def test_a_solver_pickles_with_its_settings_and_an_unusable_one_refuses():
    import pickle

    from mrslam.backend.factors import PoseFactor
    from mrslam.backend.solver import IncrementalSolver

    s = IncrementalSolver(relinearize_threshold=0.05, relinearize_skip=3, extra_iterations=1, factorization="cholesky")
    prior = PoseFactor("prior", "a", None, np.zeros(3), np.eye(3) * 1e-6)
    step = PoseFactor("branch", "a", "b", np.array([1.0, 0.0, 0.1]), np.eye(3) * 0.01)
    s.update({0: prior, 1: step}, {"a": gtsam.Pose2(), "b": gtsam.Pose2(0.9, 0.0, 0.0)})
    t = pickle.loads(pickle.dumps(s))
    assert t._settings == (0.05, 3, 1, "cholesky") and sorted(t.factors) == [0, 1] and t.keys() == s.keys()
    assert t.estimate("b").equals(s.estimate("b"), 0.0)
    # linearized where the original is (still at the first guess, theta 0, not the estimate's 0.1)
    assert np.allclose(t.marginal_covariance("b"), s.marginal_covariance("b"), rtol=1e-12, atol=1e-15)
    u = copy.deepcopy(s)
    assert np.array_equal(u.marginal_covariance("b"), s.marginal_covariance("b"))
    assert pickle.loads(pickle.dumps(IncrementalSolver())).keys() == []
    s._failure = "injected"
    with pytest.raises(RuntimeError, match=r"IncrementalSolver\.pickle: this solver is unusable"):
        pickle.dumps(s)


def test_to_next_covariance_is_in_the_next_references_frame():
    # pins the convention README and LocalMap state: right perturbation to_next * Exp(d), so x and y of
    # to_next_covariance are along the next reference's axes (here turned by 90 degrees)
    from mrslam.localmap import LocalMap

    trees = np.array([[3.0, 4.0], [-6.0, 2.0], [5.0, -5.0], [0.0, 8.0], [12.0, 6.0]])
    cov = np.diag([1.0, 1e-4, 1e-6])  # 1 m^2 along the next reference's own x axis
    to_next = gtsam.Pose2(10.0, 0.0, np.pi / 2)

    def local_map(index, wTr):
        local = np.array([wTr.transformTo(t) for t in trees])
        return LocalMap(robot=1, index=index, key=MapKey(1, index), to_next=to_next, to_next_covariance=cov,
                        trees=local, tree_covariances=np.tile(np.eye(2) * 0.01, (len(trees), 1, 1)),
                        tree_ids=np.arange(len(trees)), trajectory=np.zeros((1, 3)), distance=10.0)

    mgr = MapManager(default_config("synthetic"), robots=[1])
    mgr.submit(local_map(0, gtsam.Pose2()))
    mgr.submit(local_map(1, to_next))
    region = mgr.regional_map("r1:0", hops=1)  # anchored at r1:0 (its anchor adds ~1e-6 rad^2 on theta)
    got = region.covariances[MapKey(1, 1)]
    assert np.allclose(got, cov, rtol=0.02, atol=1e-6), got  # in r1:1's tangent, as given
    R = region.poses[MapKey(1, 1)].rotation().matrix()
    in_root = R @ got[:2, :2] @ R.T  # the same uncertainty in r1:0's frame: along its y axis
    assert np.allclose(in_root, np.diag([1e-4, 1.0]), rtol=0.02, atol=1e-6), in_root


# --- from a mutation run on this session's commits: each test kills a mutant the suite let live
# kills manager.py:273 with another default than SolverConfig.factorization ("cholesky"): a config without
# the setting (SimpleNamespace(), or a [solver] section without it) must give "auto", like default_config
@pytest.mark.parametrize("config", [SimpleNamespace(), SimpleNamespace(solver=SimpleNamespace(relinearize_skip=1))])
def test_a_config_that_does_not_say_gives_factorization_auto(config):
    mgr = MapManager(config, robots=[1])
    assert mgr.factorization == "auto"
    mgr.submit(_tiny_map(1, 0, [[1.0, 2.0]], 0.01))
    assert [s.settings.factorization for s in mgr._solvers.values()] == ["auto"]


# kills manager.py:399 ordering factorizations() by the solvers' creation instead of graphs() (documented:
# "by root (graphs() order)"): robot 2's graph came first
def test_factorizations_lists_the_graphs_in_graphs_order():
    mgr = MapManager(SimpleNamespace(), robots=[1, 2])
    mgr.submit(_tiny_map(2, 0, [[50.0, 50.0]], 0.01, ids=[7]))
    mgr.submit(_tiny_map(1, 0, [[1.0, 2.0]], 0.01, ids=[3]))
    assert mgr.graphs() == (MapKey(1, 0), MapKey(2, 0))
    assert list(mgr.factorizations().items()) == [(MapKey(1, 0), "cholesky"), (MapKey(2, 0), "cholesky")]


# kills manager.py:583 without np.ndarray among the accepted pose_ids types, and manager.py:590 storing
# tuple(pose_ids) (numpy integers kept): a map's pose_ids taken from a data set's id array, e.g.
# data.pose_ids[[start, end]], must be accepted and stored as two ints
def test_submit_takes_pose_ids_of_numpy_integers_and_stores_ints():
    mgr = MapManager(SimpleNamespace(), robots=[1])
    mgr.submit(dataclasses.replace(_tiny_map(1, 0, [[1.0, 2.0]], 0.01), pose_ids=np.array([10, 20])))
    mgr.submit(dataclasses.replace(_tiny_map(1, 1, [[1.0, 2.0]], 0.01), pose_ids=(np.int64(20), np.int32(30))))
    for key, ids in ((MapKey(1, 0), (10, 20)), (MapKey(1, 1), (20, 30))):
        stored = mgr.maps[key].pose_ids
        assert stored == ids and type(stored) is tuple and all(type(i) is int for i in stored), stored


def test_a_manager_pickled_before_factorization_existed_goes_on_as_auto():
    # review: such a manager loaded, but every submit that started a graph and every regional_map failed
    # with "AttributeError: 'MapManager' object has no attribute 'factorization'"
    import pickle

    mgr = MapManager(SimpleNamespace(), robots=[1, 2])
    mgr.submit(_tiny_map(1, 0, [[1.0, 2.0]], 0.01))
    old = pickle.loads(pickle.dumps(mgr))
    del vars(old)["factorization"]  # as in a pickle from before the setting
    old.submit(_tiny_map(2, 0, [[50.0, 50.0]], 0.01, ids=[7]))  # a new graph: a new solver
    assert old.factorization == "auto" and set(old.factorizations().values()) == {"cholesky"}
    assert old.regional_map(MapKey(1, 0)).poses


def test_covariance_of_a_map_is_its_graphs_marginal_and_a_read_only_copy():
    # a user's report: the global map had no uncertainty at all; covariance(key) reads it
    from mrslam.backend.solver import gtsam_factor
    from mrslam.runner import demo_run

    mgr, _ = demo_run()
    (root,) = mgr.graphs()
    keys = list(mgr.maps)
    index = {k: i for i, k in enumerate(keys)}
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    for f in mgr.factors.values():
        graph.add(gtsam_factor(f, index))
    for k in keys:
        values.insert(index[k], mgr.estimate(k))
    batch = gtsam.Marginals(graph, values)  # an independent solve of the same factors at iSAM2's estimate
    for k in keys:
        cov = mgr.covariance(k)
        assert cov.shape == (3, 3) and not cov.flags.writeable
        ref = batch.marginalCovariance(index[k])  # iSAM2 linearizes where it last relinearized: ~1% apart
        assert np.linalg.norm(cov - ref) <= 0.02 * np.linalg.norm(ref), (k, cov, ref)
    assert np.array_equal(mgr.covariance(str(keys[-1])), mgr.covariance(keys[-1]))
    assert mgr.covariance(root)[0, 0] < mgr.covariance(keys[-1])[0, 0]
    with pytest.raises(UnknownKeyError, match="map r9:0 has not been submitted"):
        mgr.covariance(MapKey(9, 0))


@pytest.mark.parametrize("data, submitted", [("synthetic", 20), ("victoria_park", None)])
def test_a_regional_map_is_selected_locally_as_from_the_whole_graph(data, submitted, request, monkeypatch):
    """regional_map finds its nodes and cycles from the centre outwards (it built the whole basis
    graph and listed every cycle, then every fundamental cycle of the component: O(map) per call);
    the region is the one the whole graph gives, for hops, radii and both, in every basis."""
    import math
    from collections import Counter

    import networkx as nx

    from mrslam.backend.regions import fundamental_cycles, region_nodes, select_region
    from mrslam.mcb import CycleBasis

    stream = request.getfixturevalue("syn_stream" if data == "synthetic" else "vp_stream")
    mgr = MapManager(default_config(data), robots=stream.maps_by_robot.keys())
    for _, m in stream.order[:submitted]:
        mgr.submit(m)
    G = mgr.basis.graph()
    assert submitted is None or len(mgr.graphs()) > 1  # several graphs, mid-replay

    def whole_graph_region(center, hops, radius, basis):
        est = mgr._solvers[mgr.root_of(center)].estimate
        dist = lambda u, v: math.hypot(*(lambda d: (d.x(), d.y()))(est(u).between(est(v))))
        nodes = region_nodes(G, center, hops=hops, radius=radius, distance=dist)
        comp = G.subgraph(nx.node_connected_component(G, center))
        cycles = fundamental_cycles(comp) if basis == "fundamental" else [c.nodes for c in mgr.basis.cycles()]
        return select_region(G, cycles, center, nodes, G.subgraph(nodes).edges() if basis == "all" else ())

    def ring(c):
        return frozenset(frozenset(p) for p in zip(c, c[1:] + c[:1]))

    monkeypatch.setattr(CycleBasis, "graph", lambda self: pytest.fail("regional_map built the whole basis graph"))
    centres = list(G)[::4]
    for center in centres:
        for hops, radius in [(0, None), (1, None), (2, None), (None, 15.0), (None, 60.0), (3, 25.0)]:
            for basis in ("minimum", "fundamental", "all"):
                got = mgr.regional_map(center, radius=radius, hops=hops, covariances=False, cycle_basis=basis, cache=False)
                want = whole_graph_region(center, hops, radius, basis)
                assert got.nodes == want.nodes, (center, hops, radius, basis)
                assert Counter(map(ring, got.cycles)) == Counter(map(ring, want.cycles))
                assert set(got.poses) == {k for n in want.nodes for k in mgr.members(n)}
                if basis != "fundamental":
                    assert got.cycles == want.cycles  # the basis's order, lightest first


def test_a_regions_hop_counts_go_through_nodes_beyond_its_radius():
    """With hops and a radius, hops count in the whole graph (a shortest path may leave the
    radius): the local search must not prune at the radius then, or it loses nodes the region keeps.
    c-a1-a2-a3-a4-y are branches within 10 m of c; c-x-y is a short cut through x, 50 m away."""
    from mrslam.backend.regions import region_nodes
    from mrslam.mcb import CycleBasis

    b = CycleBasis()
    b.add_node("c")
    for parent, key in [("c", "a1"), ("a1", "a2"), ("a2", "a3"), ("a3", "a4"), ("a4", "y"), ("c", "x")]:
        b.add_node(key, parent=parent, weight=1.0)
    b.add_edge("x", "y", 1.0)
    far = {"x"}
    mgr = MapManager(default_config("synthetic"))
    mgr._basis = b
    distance = lambda u, v: 50.0 if v in far else 1.0
    local = mgr._region_graph("c", 3, 10.0, distance)
    assert region_nodes(local, "c", hops=3, radius=10.0, distance=distance) == {"c", "a1", "a2", "a3", "a4", "y"}
    assert set(mgr._region_graph("c", None, 10.0, distance)) == {"c", "a1", "a2", "a3", "a4", "y"}  # radius only
