"""MapManager: submissions, rejected input leaves everything as it was, wrong matches, regional maps."""

from __future__ import annotations

import dataclasses
import doctest

import gtsam
import numpy as np
import pytest

from mrslam import manager as manager_module
from mrslam.backend.solver import as_xyt
from mrslam.config import default_config
from mrslam.errors import SubmitError, UnknownKeyError
from mrslam.keys import MapKey
from mrslam.manager import MapManager
from mrslam.protocol import load_stream
from mrslam.runner import replay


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
    }
    if counters:
        out.update(counters=dict(mgr.counters), submissions=mgr.submissions, pending=mgr.pending)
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
    return {
        "unknown robot": (dataclasses.replace(nxt, robot=9, key=MapKey(9, 0), index=0), "unknown robot 9"),
        "repeated index": (last, "repeated index"),
        "out-of-order index": (dataclasses.replace(nxt, index=skip.index, key=skip), "out-of-order index"),
        "nan transform": (dataclasses.replace(nxt, to_next=gtsam.Pose2(np.nan, 0.0, 0.0)), "non-finite"),
        "asymmetric covariance": (dataclasses.replace(nxt, to_next_covariance=asym), "not symmetric"),
        "indefinite covariance": (dataclasses.replace(nxt, to_next_covariance=-np.eye(3)), "not positive definite"),
        "nan tree": (dataclasses.replace(nxt, trees=trees_nan), "trees must be a finite"),
        "bad tree covariance": (dataclasses.replace(nxt, tree_covariances=tree_cov_bad), "tree_covariances\\[0\\]"),
        "key mismatch": (dataclasses.replace(nxt, key=MapKey(nxt.robot, 99)), "does not match"),
        "not a local map": ("r1:0", "expects a LocalMap"),
    }


@pytest.mark.parametrize(
    "case",
    ["unknown robot", "repeated index", "out-of-order index", "nan transform", "asymmetric covariance",
     "indefinite covariance", "nan tree", "bad tree covariance", "key mismatch", "not a local map"],
)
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


def test_unknown_keys_raise_clear_errors(vp_stream):
    mgr = _manager_after(vp_stream, 3)
    with pytest.raises(UnknownKeyError, match="r4:7 has not been submitted"):
        mgr.regional_map(MapKey(4, 7))
    with pytest.raises(UnknownKeyError):
        mgr.estimate("r1:5")
    with pytest.raises(ValueError, match="itself"):
        mgr.propose_fusion(MapKey(1, 0), MapKey(1, 0), np.zeros(3), np.eye(3))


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
