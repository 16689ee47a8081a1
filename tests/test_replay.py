"""mrslam.replay end to end: the Victoria Park six-robot protocol (paper section V)."""

from __future__ import annotations

import pytest

import mrslam
from mrslam.keys import MapKey
from mrslam.reports import ReplayResult, to_jsonable

SUMMARY_KEYS = {
    "maps", "robots", "steps", "fusions_accepted", "fusions_rejected", "graph_fusions", "graphs",
    "cycles", "basis_weight", "verify_checks", "verify_mismatches", "seconds",
}


@pytest.fixture(scope="module")
def vp():
    calls = []
    res = mrslam.replay(mrslam.default_config("victoria_park"), verify=True, on_step=lambda r, m: calls.append(r))
    return res, calls


def test_victoria_park_six_robots_fuse_into_one_graph(vp):
    res, calls = vp
    assert isinstance(res, ReplayResult)
    s = res.summary
    assert SUMMARY_KEYS <= set(s)
    assert (s["maps"], s["robots"], s["steps"]) == (99, 6, 21)
    assert s["graph_fusions"] == 5 and s["graphs"] == 1
    assert s["fusions_accepted"] >= 5
    assert len(calls) == 99 and calls == list(res.steps)
    fusions = [g for r in res.steps for g in r.graph_fusions]
    # robot 1 has the highest priority: its root survives the last fusion
    assert fusions[-1].kept_root == MapKey(1, 0)
    assert all(g.kept_root.robot < g.absorbed_root.robot for g in fusions)
    assert {g.absorbed_root.robot for g in fusions} == {2, 3, 4, 5, 6}
    assert set(res.manager.global_map().graph_of.values()) == {MapKey(1, 0)}


def test_victoria_park_basis_is_minimum_after_every_submission(vp):
    res, _ = vp
    assert res.summary["verify_checks"] == 99
    assert res.summary["verify_mismatches"] == 0
    res.manager.basis.check()


def test_victoria_park_replay_is_fast_and_serialisable(vp):
    res, _ = vp
    assert res.summary["seconds_submit"] < 30  # a few seconds on the reference machine
    data = to_jsonable(res.steps[-1])
    assert data["key"] == "r6:20"


def test_replay_with_the_same_stream_is_deterministic(vp):
    res, _ = vp
    again = mrslam.replay(mrslam.default_config("victoria_park"))
    keys = ("fusions_accepted", "fusions_rejected", "graph_fusions", "cycles", "basis_weight")
    assert {k: again.summary[k] for k in keys} == {k: res.summary[k] for k in keys}
