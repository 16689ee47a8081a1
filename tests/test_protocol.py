"""The paper's multi-robot protocol: dealing, submission order, and the stream a config gives."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mrslam.config import config_from_dict, default_config
from mrslam.datasets import se2, synthetic_park
from mrslam.errors import ConfigError
from mrslam.keys import MapKey
from mrslam.localmap import build_local_maps
from mrslam.protocol import PAPER_COUNTS, Stream, deal, load_stream, schedule


@pytest.fixture(scope="session")
def vp_stream() -> Stream:
    return load_stream(default_config("victoria_park"))


@pytest.fixture(scope="session")
def small_maps():
    return build_local_maps(synthetic_park(robots=1, seed=5, distance=350.0).runs[0], 30.0, keep_remainder=False)


def _pose_vec(p) -> np.ndarray:
    return np.array([p.x(), p.y(), p.theta()])


def test_paper_protocol_counts_and_keys(vp_stream):
    by_robot = vp_stream.maps_by_robot
    assert {r: len(ms) for r, ms in by_robot.items()} == dict(zip(range(1, 7), PAPER_COUNTS))
    for r, ms in by_robot.items():
        assert [m.key for m in ms] == [MapKey(r, i) for i in range(len(ms))]
        assert all(m.robot == r and m.index == i for i, m in enumerate(ms))
        np.testing.assert_allclose(ms[0].trajectory[0], 0.0, atol=1e-5)  # each robot starts at [0, 0, 0]
    assert vp_stream.source == "victoria_park" and vp_stream.seconds > 0
    assert vp_stream.truth is None and vp_stream.true_trees is None


def test_dealing_is_consecutive(vp_stream):
    """Robot r+1's first map continues where robot r's last map ended."""
    flat = [m for r in sorted(vp_stream.maps_by_robot) for m in vp_stream.maps_by_robot[r]]
    assert len(flat) == 99
    assert flat[0].pose_ids[0] == 0
    for a, b in zip(flat, flat[1:]):
        assert a.pose_ids[1] == b.pose_ids[0]


def test_schedule_order_21_steps(vp_stream):
    order = vp_stream.order
    assert len(order) == 99 and vp_stream.steps == 21 and vp_stream.num_maps == 99
    steps = [s for s, _ in order]
    assert steps == sorted(steps) and steps[0] == 0 and steps[-1] == 20
    for step in range(21):
        robots = [m.robot for s, m in order if s == step]
        assert robots == sorted(robots)
        assert robots == [r for r, c in zip(range(1, 7), PAPER_COUNTS) if c > step]  # exhausted robots skipped
    assert all(m.index == s for s, m in order)
    assert [(m.robot, m.index) for _, m in order[:7]] == [(1, 0), (2, 0), (3, 0), (4, 0), (5, 0), (6, 0), (1, 1)]
    assert [m.key for _, m in order[-2:]] == [MapKey(1, 20), MapKey(6, 20)]


def test_deal_rekeys_without_changing_the_maps(small_maps):
    dealt = deal(small_maps, counts=(4, 3, 3))
    flat = [m for r in (1, 2, 3) for m in dealt[r]]
    for original, m in zip(small_maps, flat):
        assert m is not original
        assert m.to_next is original.to_next and m.trees is original.trees
        assert m.pose_ids == original.pose_ids
    assert dealt[2][0].key == MapKey(2, 0)
    assert small_maps[4].key == MapKey(1, 4)  # the input is untouched


@pytest.mark.parametrize(
    "policy, expected",
    [("drop", {1: 4, 2: 3}), ("last_robot", {1: 4, 2: 7}), ("extra_robot", {1: 4, 2: 3, 3: 4})],
)
def test_remainder_policies(small_maps, policy, expected):
    assert len(small_maps) == 11
    dealt = deal(small_maps, counts=(4, 3), remainder=policy)
    assert {r: len(ms) for r, ms in dealt.items()} == expected
    for r, ms in dealt.items():
        assert [m.key for m in ms] == [MapKey(r, i) for i in range(len(ms))]


def test_deal_errors(small_maps):
    # named like every other config error: [section] key (was "protocol: maps per robot ...")
    with pytest.raises(ConfigError, match=r"^\[protocol\] maps_per_robot: \[6, 6\] need 12 maps, the data give 11$"):
        deal(small_maps, counts=(6, 6))
    with pytest.raises(ConfigError, match=r"^\[protocol\] remainder: unknown policy 'keep'; valid: drop, "):
        deal(small_maps, counts=(6,), remainder="keep")
    with pytest.raises(ConfigError, match="positive"):
        deal(small_maps, counts=(3, 0))
    for bad in ((2.5,), (True, 2), ("3",)):  # 2.5 used to deal 2 maps
        with pytest.raises(ConfigError, match=r"^\[protocol\] maps_per_robot: must be positive integer counts"):
            deal(small_maps, counts=bad)
    assert [len(v) for v in deal(small_maps, counts=(np.int64(2), 3)).values()] == [2, 3]
    with pytest.raises(ConfigError, match="remainder"):
        deal(small_maps, counts=(3,), remainder="keep")


def test_schedule_orders_robots_by_number_whatever_the_dict_order():
    # mutant: robots in dict order; deal and load_stream always build the dict sorted, so nothing showed it
    from types import SimpleNamespace as M

    order = schedule({2: [M(key="r2:0")], 1: [M(key="r1:0")]})
    assert [(step, m.key) for step, m in order] == [(0, "r1:0"), (0, "r2:0")]


def test_schedule_skips_exhausted_robots(small_maps):
    dealt = deal(small_maps, counts=(1, 3, 2))
    assert [(s, m.robot) for s, m in schedule(dealt)] == [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 2)]
    assert schedule({}) == []


@pytest.fixture(scope="session")
def synthetic_stream() -> Stream:
    return load_stream(default_config("synthetic"))


def test_synthetic_stream_has_each_robots_own_run_and_truth(synthetic_stream):
    s = synthetic_stream
    assert s.source == "synthetic"
    assert {r: len(ms) for r, ms in s.maps_by_robot.items()} == {1: 20, 2: 20, 3: 20, 4: 20}
    assert s.steps == 20 and s.num_maps == 80
    assert set(s.truth) == {m.key for _, m in s.order}
    park = synthetic_park(**default_config("synthetic").data.synthetic.park_arguments())
    for r in (1, 2, 3, 4):
        np.testing.assert_allclose(s.truth[MapKey(r, 0)], park.true_poses[r - 1][0])
    assert set(s.true_trees) == set(park.tree_ids.tolist())


def test_synthetic_truth_links_consecutive_maps(synthetic_stream):
    """to_next of map k matches the true pose of map k+1's reference in map k's (within 3 sigma-ish)."""
    s = synthetic_stream
    nees = []
    for r, maps in s.maps_by_robot.items():
        for a, b in zip(maps, maps[1:]):
            true = se2.between(s.truth[a.key], s.truth[b.key])
            err = se2.logmap(se2.between(true, _pose_vec(a.to_next)))
            nees.append(err @ np.linalg.solve(a.to_next_covariance, err) / 3.0)
            world = se2.transform_from(s.truth[a.key], a.trees)
            truth = np.array([s.true_trees[int(t)] for t in a.tree_ids])
            assert np.all(np.linalg.norm(world - truth, axis=1) < 2.0)
    assert 0.5 < np.mean(nees) < 1.7


def test_synthetic_counts_can_be_fixed():
    base = dataclasses.asdict(default_config("synthetic"))
    base["protocol"]["maps_per_robot"] = [3, 1]
    base["data"]["synthetic"].update(robots=2, distance=130.0)
    s = load_stream(config_from_dict(base))
    assert {r: len(ms) for r, ms in s.maps_by_robot.items()} == {1: 3, 2: 1}
    assert set(s.truth) == {MapKey(1, 0), MapKey(1, 1), MapKey(1, 2), MapKey(2, 0)}
    base["protocol"]["maps_per_robot"] = [3]
    with pytest.raises(ConfigError, match="1 counts for 2 synthetic robots"):
        load_stream(config_from_dict(base))
    base["protocol"]["maps_per_robot"] = [3, 9]
    with pytest.raises(ConfigError, match="robot 2 needs 9 maps"):
        load_stream(config_from_dict(base))


def test_victoria_park_with_too_many_maps_requested():
    base = dataclasses.asdict(default_config("victoria_park"))
    base["protocol"]["maps_per_robot"] = [50, 50]
    with pytest.raises(ConfigError, match="need 100 maps, the data give 99"):
        load_stream(config_from_dict(base))


def test_load_stream_progress():
    base = dataclasses.asdict(default_config("synthetic"))
    base["data"]["synthetic"].update(robots=2, distance=100.0)
    calls = []
    s = load_stream(config_from_dict(base), progress=lambda done, total: calls.append((done, total)))
    assert calls == [(k, s.num_maps) for k in range(1, s.num_maps + 1)]


def _same_map(a, b) -> bool:
    arrays = ("to_next_covariance", "trees", "tree_covariances", "tree_ids", "trajectory")
    return (a.key, a.pose_ids, a.distance) == (b.key, b.pose_ids, b.distance) and \
        _pose_vec(a.to_next).tobytes() == _pose_vec(b.to_next).tobytes() and \
        all(np.asarray(getattr(a, n)).tobytes() == np.asarray(getattr(b, n)).tobytes() for n in arrays)


def test_synthetic_counts_build_only_the_maps_kept():
    # regression: maps_per_robot = (1, 1, 1, 1) built all 80 maps, reported 80 progress calls and timed them all
    base = dataclasses.asdict(default_config("synthetic"))
    base["protocol"]["maps_per_robot"] = [3, 1]
    base["data"]["synthetic"].update(robots=2, distance=160.0)
    config = config_from_dict(base)
    calls = []
    s = load_stream(config, progress=lambda done, total: calls.append((done, total)))
    assert calls == [(k, 4) for k in range(1, 5)]
    # the kept maps are those of a full build, bit for bit
    park = synthetic_park(**config.data.synthetic.park_arguments())
    for r, run in enumerate(park.runs, start=1):
        full = build_local_maps(run, config.local_maps.segment_length, robot=r, keep_remainder=False,
                                odometry_sigma_scale=config.local_maps.odometry_sigma_scale)
        assert len(full) > len(s.maps_by_robot[r])
        assert all(_same_map(a, b) for a, b in zip(s.maps_by_robot[r], full, strict=False))


def test_victoria_park_builds_only_the_maps_dealt():
    base = dataclasses.asdict(default_config("victoria_park"))
    base["protocol"]["maps_per_robot"] = [5, 5]
    calls = []
    s = load_stream(config_from_dict(base), progress=lambda done, total: calls.append((done, total)))
    assert calls == [(k, 10) for k in range(1, 11)]
    assert {r: len(ms) for r, ms in s.maps_by_robot.items()} == {1: 5, 2: 5}
    # the remainder policies that keep every map still build every map
    base["protocol"]["remainder"] = "last_robot"
    calls.clear()
    s = load_stream(config_from_dict(base), progress=lambda done, total: calls.append((done, total)))
    assert s.num_maps == 99 and calls[-1] == (99, 99) and len(calls) == 99


def test_max_steps_builds_only_the_synthetic_maps_replayed(synthetic_stream):
    # regression: replay(max_steps=1) built all of synthetic_large's 520 maps first
    calls = []
    s = load_stream(default_config("synthetic"), progress=lambda done, total: calls.append((done, total)),
                    max_steps=2)
    robots = len(synthetic_stream.maps_by_robot)
    assert calls == [(k, 2 * robots) for k in range(1, 2 * robots + 1)]
    assert s.steps == 2 and {r: len(ms) for r, ms in s.maps_by_robot.items()} == {r: 2 for r in range(1, robots + 1)}
    full = [m for _, m in synthetic_stream.order[: s.num_maps]]
    assert all(_same_map(a, b) for (_, a), b in zip(s.order, full, strict=True))
    assert set(s.truth) == {m.key for _, m in s.order}
    assert all(np.array_equal(s.truth[k], synthetic_stream.truth[k]) for k in s.truth)


def test_max_steps_keeps_victoria_parks_first_steps(vp_stream):
    s = load_stream(default_config("victoria_park"), max_steps=3)
    assert s.steps == 3 and s.num_maps == 18
    assert all(_same_map(a, b) for (_, a), (_, b) in zip(s.order, vp_stream.order[:18], strict=True))
    for bad in (0, 2.5, True, "3"):
        with pytest.raises(ValueError, match="max_steps must be a positive integer"):
            load_stream(default_config("victoria_park"), max_steps=bad)


@pytest.mark.parametrize("table", [
    {"data": {"source": "synthetic", "synthetic": {"robots": 2, "distance": 20.0}},
     "local_maps": {"segment_length": 30.0}, "protocol": {"maps_per_robot": []}},
    {"local_maps": {"segment_length": 5000.0}, "protocol": {"maps_per_robot": []}},
])
def test_data_that_give_no_local_map_are_a_config_error(table):
    # regression: the replay ran, submitted nothing and reported success with every count 0
    with pytest.raises(ConfigError, match=r"\[local_maps\] segment_length: .* m gives no local map"):
        load_stream(config_from_dict(table))


@pytest.mark.parametrize("source, counts, message", [
    ("synthetic", (-1, 20, 20, 20), r"\[protocol\] maps_per_robot: counts must be positive integers"),  # was 79 maps
    ("synthetic", (0, 1, 1, 1), r"\[protocol\] maps_per_robot: counts must be positive integers"),  # robot 1 had none
    ("synthetic", (1.5, 1, 1, 1), r"\[protocol\] maps_per_robot: counts must be positive integers"),
    ("victoria_park", (-10,), r"\[protocol\] maps_per_robot: counts must be positive integers"),
    ("victoria_park", (1.5, 2), r"\[protocol\] maps_per_robot: counts must be positive integers"),  # was 1 map
    ("victoria_park", (True, 2), r"\[protocol\] maps_per_robot: counts must be positive integers"),
    ("victoria_park", ("x", 2), r"\[protocol\] maps_per_robot: counts must be positive integers"),  # int() error
    ("victoria_park", (None,), r"\[protocol\] maps_per_robot: counts must be positive integers"),  # TypeError
])
def test_bad_counts_of_a_config_built_in_python_are_config_errors(source, counts, message):
    from types import SimpleNamespace

    config = dataclasses.replace(
        default_config(source), protocol=SimpleNamespace(maps_per_robot=counts, remainder="drop")
    )
    built = []
    with pytest.raises(ConfigError, match=message):
        load_stream(config, progress=lambda done, total: built.append(done))
    assert built == []  # refused before any map is built


def test_a_config_naming_a_device_as_its_data_is_a_data_error():
    # /dev/zero was read until MemoryError (tested through the CLI in tests/test_config.py, under a memory
    # cap); /dev/null, the same kind of file, was "no ODOMETRY lines"
    import os

    from mrslam.errors import DataError

    if not os.path.exists("/dev/null"):
        pytest.skip("no /dev/null")
    built = []
    # the message names the setting too (it named the file alone)
    with pytest.raises(DataError, match=r"^\[data\] path: /dev/null: cannot read data file: it is a character device, "
                                        r"not a regular file$"):
        load_stream(config_from_dict({"data": {"path": "/dev/null"}}), progress=lambda done, total: built.append(done))
    assert built == []


def test_load_stream_checks_its_config_and_progress_before_building_a_map(monkeypatch):
    """helper-72's report: a bad progress hook failed after the first map ('str' object is
    not callable), a config name or None with an AttributeError, and a remainder of a
    config built in Python only in deal, after every map was built (never, for a synthetic
    source)."""
    import mrslam.localmap as localmap

    def no_solve(*args, **kwargs):
        raise AssertionError("a map was solved")

    monkeypatch.setattr(localmap, "_solve_segment", no_solve)
    with pytest.raises(TypeError, match=r"^load_stream: config must be a Config, not the str 'synthetic'; "
                                        r"use mrslam\.default_config\('synthetic'\)$"):
        load_stream("synthetic")
    with pytest.raises(TypeError, match=r"^load_stream: config must be a Config, got NoneType"):
        load_stream(None)
    with pytest.raises(TypeError, match=r"^load_stream: progress must be None or a callable\(done, total\), got 'x'"):
        load_stream(default_config("synthetic"), progress="x")
    for name in ("victoria_park", "synthetic"):
        c = default_config(name)
        c = dataclasses.replace(c, protocol=dataclasses.replace(c.protocol, remainder="bogus"))
        with pytest.raises(ConfigError, match=r"^\[protocol\] remainder: must be one of drop, last_robot, "
                                              r"extra_robot, got 'bogus'$"):
            load_stream(c)


def test_rekey_refuses_numbers_submit_would_refuse():
    from mrslam.protocol import rekey

    m = build_local_maps(synthetic_park(robots=1, distance=45.0).runs[0], keep_remainder=False)[0]
    assert str(rekey(m, 10**18 - 1, 0).key) == "r999999999999999999:0"
    for robot, index in ((10**18, 0), (1, 10**18), (10**5000, 0)):
        with pytest.raises(ValueError, match=r"^rekey: (robot|index) numbers have at most 18 digits"):
            rekey(m, robot, index)


def test_a_synthetic_config_built_in_python_beyond_the_size_limits_is_refused_by_the_park():
    # the loader never saw it: synthetic_park itself names the argument, before allocating anything
    config = default_config("synthetic")
    for change, message in (
        ({"trees": 2**63 - 1}, r"^synthetic_park: trees must be an integer in \[1, 1000000\]"),
        ({"distance": 1e13}, r"^synthetic_park: distance = 1e\+13 m at step_length = 1 m gives 10,000,000,000,001 poses"),
        ({"step_length": 1e-300}, r"^synthetic_park: distance = 620 m at step_length = 1e-300 m gives about 6.2e\+302"),
    ):
        syn = dataclasses.replace(config.data.synthetic, **change)
        with pytest.raises(ValueError, match=message):
            load_stream(dataclasses.replace(config, data=dataclasses.replace(config.data, synthetic=syn)))


@pytest.mark.parametrize("module", ['mrslam.protocol'])
def test_docstring_examples_run(module):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def test_victoria_park_remainder_as_an_extra_robot():
    base = dataclasses.asdict(default_config("victoria_park"))
    base["local_maps"]["keep_remainder"] = True
    base["protocol"]["remainder"] = "extra_robot"
    s = load_stream(config_from_dict(base))
    assert {r: len(ms) for r, ms in s.maps_by_robot.items()} == {**dict(zip(range(1, 7), PAPER_COUNTS)), 7: 1}
    assert s.maps_by_robot[7][0].distance == pytest.approx(36.57, abs=0.01)
    assert s.order[6][1].key == MapKey(7, 0)  # step 0: robots 1..7 in turn


def _two_robot_synthetic():
    base = dataclasses.asdict(default_config("synthetic"))
    base["data"]["synthetic"].update(robots=2, distance=130.0)
    base["protocol"]["maps_per_robot"] = []
    return base


def test_synthetic_counts_may_ask_for_exactly_what_a_run_gives_and_no_more():
    # kills Q4 (c > have off by one)
    base = _two_robot_synthetic()
    have = {r: len(ms) for r, ms in load_stream(config_from_dict(base)).maps_by_robot.items()}
    base["protocol"]["maps_per_robot"] = [have[1], have[2]]
    assert {r: len(ms) for r, ms in load_stream(config_from_dict(base)).maps_by_robot.items()} == have
    base["protocol"]["maps_per_robot"] = [have[1], have[2] + 1]
    with pytest.raises(ConfigError, match=f"robot 2 needs {have[2] + 1} maps, its run gives {have[2]}"):
        load_stream(config_from_dict(base))
