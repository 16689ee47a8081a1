"""Tests from a mutation run of config, protocol, runner and localmap: each kills a mutant the suite let live.

Every test names the mutant it kills; each fails on that mutant and passes on the code as it is.
"""

from __future__ import annotations

import dataclasses
from fractions import Fraction
from types import SimpleNamespace

import numpy as np
import pytest

from mrslam.config import C_INT_MAX, config_from_dict, read_setting
from mrslam.errors import ConfigError


# --- config ---------------------------------------------------------------------------------


@pytest.mark.parametrize("key", ["robots", "trees", "observe_every"])
def test_synthetic_counts_of_zero_are_refused_when_the_config_is_read(key):
    # kills config.py:304 `getattr(self, k) >= 1` -> `>= 0` (a park of 0 robots / 0 trees /
    # observe_every 0 passed the loader and failed only later, in synthetic_park)
    with pytest.raises(ConfigError, match=rf"\[data\.synthetic\]: {key}: must be >= 1, got 0"):
        config_from_dict({"data": {"source": "synthetic", "synthetic": {key: 0}}})


def test_relinearize_skip_up_to_the_c_int_bound_is_accepted():
    # kills config.py:230 `1 <= v <= C_INT_MAX` -> `1 <= v < C_INT_MAX` (the bound itself refused)
    cfg = config_from_dict({"solver": {"relinearize_skip": C_INT_MAX}})
    assert cfg.solver.relinearize_skip == C_INT_MAX
    assert read_setting(cfg.solver, "solver", "relinearize_skip") == C_INT_MAX
    with pytest.raises(ConfigError, match="relinearize_skip"):
        config_from_dict({"solver": {"relinearize_skip": C_INT_MAX + 1}})


def test_read_setting_gives_a_python_int_or_float_whatever_number_type_the_section_holds():
    # kills config.py:553 `return v` -> `return value` (a numpy integer or a Fraction reached the
    # manager as is, not the int / float read_setting promises; tests/test_manager.py::test_numpy_settings_are_numbers
    # kills it too, through the manager: this pins read_setting's own contract)
    ns = SimpleNamespace(hops=np.int64(3))
    assert type(read_setting(ns, "regional", "hops")) is int
    solver = SimpleNamespace(relinearize_threshold=Fraction(1, 100), relinearize_skip=np.int32(2))
    threshold = read_setting(solver, "solver", "relinearize_threshold")
    assert type(threshold) is float and threshold == 0.01
    assert type(read_setting(solver, "solver", "relinearize_skip")) is int
    assert type(read_setting(SimpleNamespace(confidence=np.float32(0.5)), "fusion", "confidence")) is float


def test_a_detection_probability_of_one_is_accepted():
    # kills config.py:332 `0 < p <= 1` -> `0 < p < 1` (every tree seen: the upper bound is allowed)
    cfg = config_from_dict({"data": {"source": "synthetic", "synthetic": {"detection_probability": 1.0}}})
    assert cfg.data.synthetic.detection_probability == 1.0


@pytest.mark.parametrize("name", ["", "   ", "\t\n"])
def test_a_blank_name_is_refused(name):
    # kills config.py:579 `bool(self.name.strip())` -> `bool(self.name)` (a name of spaces titled the summary)
    with pytest.raises(ConfigError, match="name: must not be empty"):
        config_from_dict({"name": name})


# --- protocol -------------------------------------------------------------------------------


def _small_synthetic(**protocol):
    from mrslam.config import ProtocolConfig, default_config

    cfg = default_config("synthetic", {"data.synthetic.robots": 2, "data.synthetic.distance": 65.0})
    return dataclasses.replace(cfg, protocol=ProtocolConfig(**protocol)) if protocol else cfg


def test_an_empty_stream_has_no_steps():
    # kills protocol.py:225 `max(..., default=-1)` -> `default=0` (an empty stream claimed one step)
    from mrslam.protocol import Stream

    assert Stream({}, [], "synthetic", 0.0).steps == 0
    assert Stream({}, [], "synthetic", 0.0).num_maps == 0


@pytest.mark.parametrize("counts", [(1,), (1, 1, 1)])
def test_a_python_built_synthetic_config_with_one_count_too_few_or_many_is_a_config_error(counts):
    # kills protocol.py:328 (the `len(counts) != park.robots` guard dropped): too few counts gave an
    # IndexError after robot 1's maps were built, too many were silently ignored
    from mrslam.protocol import load_stream

    built = []
    with pytest.raises(ConfigError, match=rf"\[protocol\] maps_per_robot: {len(counts)} counts for 2 synthetic robots"):
        load_stream(_small_synthetic(maps_per_robot=counts, remainder="drop"), progress=lambda d, t: built.append(d))
    assert built == []


def test_a_synthetic_robot_whose_run_gives_no_map_does_not_stop_the_others():
    # kills protocol.py:334 `if not any(totals)` -> `if not all(totals)`: "no local map" is for data
    # that give none at all; here robot 1 drives 29.5 m (no 30 m map), robot 2 30.7 m (one map)
    from mrslam.config import default_config
    from mrslam.keys import MapKey
    from mrslam.protocol import load_stream

    cfg = default_config("synthetic", {"data.synthetic.robots": 2, "data.synthetic.distance": 30.0,
                                       "local_maps.segment_length": 30.0})
    stream = load_stream(cfg)
    assert {r: len(ms) for r, ms in stream.maps_by_robot.items()} == {1: 0, 2: 1}
    assert [str(m.key) for _, m in stream.order] == ["r2:0"] and set(stream.truth) == {MapKey(2, 0)}


def test_the_synthetic_build_time_sums_every_robots_build(monkeypatch):
    # kills protocol.py:359 `seconds += ...` -> `seconds = ...` (only the last robot's build was counted);
    # a clock that ticks one second per reading: two robots, one second each
    import mrslam.protocol as protocol

    ticks = iter(range(1000))
    monkeypatch.setattr(protocol.time, "perf_counter", lambda: float(next(ticks)))
    stream = protocol.load_stream(_small_synthetic())
    monkeypatch.undo()
    assert stream.seconds == 2.0


def test_a_failure_of_the_bundled_victoria_park_does_not_blame_data_path(monkeypatch):
    # kills protocol.py:308 (the `if not config.data.path: raise` branch dropped): with no [data] path
    # the message must not name that setting
    import mrslam.datasets
    from mrslam.config import default_config
    from mrslam.errors import DataError
    from mrslam.protocol import load_stream

    def unreadable(path=None):
        raise DataError("victoria_park.txt: cannot read data file")

    monkeypatch.setattr(mrslam.datasets, "victoria_park", unreadable)
    with pytest.raises(DataError) as info:
        load_stream(default_config("victoria_park"))
    assert str(info.value) == "victoria_park.txt: cannot read data file"
    with pytest.raises(DataError, match=r"^\[data\] path: victoria_park.txt"):  # a path the config gave is named
        load_stream(config_from_dict({"data": {"path": "/somewhere/vp.txt"}}))


# --- runner ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def demo_manager():
    from mrslam.runner import demo_run

    return demo_run()[0]


def test_verify_basis_fails_a_basis_whose_stored_weight_is_not_its_cycles_sum(demo_manager, monkeypatch):
    # kills runner.py:66 (the `close(float(basis.weight()), w_inc)` check dropped) and
    # runner.py:68 `same_weight and as_set(...) == ...` -> `as_set(...) == ...` (identical cycles were
    # reported "same cycles" although the basis failed)
    from mrslam.mcb import CycleBasis
    from mrslam.runner import verify_basis

    assert verify_basis(demo_manager) == (True, True)
    true_weight = CycleBasis.weight
    monkeypatch.setattr(CycleBasis, "weight", lambda self: true_weight(self) + 1.0)
    assert verify_basis(demo_manager) == (False, False)


def test_verify_basis_counts_any_failure_of_the_check_as_a_mismatch(demo_manager, monkeypatch):
    # kills runner.py:58 `except Exception` -> `except AssertionError` (a corrupted basis that throws
    # something else on the way must be a mismatch, not an exception out of verify)
    from mrslam.mcb import CycleBasis
    from mrslam.runner import verify_basis

    def corrupted(self):
        raise KeyError("a chord that is not in the graph")

    monkeypatch.setattr(CycleBasis, "check", corrupted)
    assert verify_basis(demo_manager) == (False, False)


@pytest.fixture(scope="module")
def two_robot_stream():
    from mrslam.config import default_config
    from mrslam.protocol import load_stream

    return load_stream(default_config("synthetic", {"data.synthetic.robots": 2, "data.synthetic.distance": 95.0}))


@pytest.mark.parametrize("verdict, mismatches, identical", [((True, False), 0, 0), ((False, False), 1, 0),
                                                             ((True, True), 0, 1)])
def test_replay_counts_mismatches_by_weight_and_identical_bases_by_cycles(two_robot_stream, monkeypatch, verdict,
                                                                         mismatches, identical):
    # kills runner.py:277 `mismatches += not same_weight` -> `not same_cycles` (a tied basis, minimal but
    # other cycles, was counted a mismatch) and runner.py:278 `identical += same_cycles` -> `same_weight`
    import mrslam.runner
    from mrslam.config import default_config

    monkeypatch.setattr(mrslam.runner, "verify_basis", lambda manager: verdict)
    s = mrslam.runner.replay(default_config("synthetic"), verify=True, stream=two_robot_stream).summary
    assert s["verify_checks"] == s["maps"] == 6
    assert (s["verify_mismatches"], s["verify_identical"]) == (6 * mismatches, 6 * identical)


def test_pairs_pending_are_the_pairs_still_waiting_not_every_pair_that_waited(two_robot_stream):
    # kills runner.py:292 `len(manager.pending)` -> `counters["pairs_queued"]` (here one pair waited,
    # then its graphs fused: none is pending at the end; tests/test_manager.py's counter test kills it too,
    # this one pins the replay summary itself)
    from mrslam.config import default_config
    from mrslam.runner import replay

    res = replay(default_config("synthetic"), stream=two_robot_stream)
    assert res.manager.counters["pairs_queued"] >= 1
    assert res.summary["pairs_pending"] == len(res.manager.pending) == 0


def test_replay_refuses_max_steps_of_zero_with_a_stream_too(two_robot_stream):
    # kills runner.py:250 `max_steps < 1` -> `< 0` (with a stream, max_steps=0 replayed nothing and
    # reported success; without one only load_stream's own check caught it)
    from mrslam.config import default_config
    from mrslam.runner import replay

    with pytest.raises(ValueError, match=r"^replay: max_steps must be a positive integer, got 0"):
        replay(default_config("synthetic"), stream=two_robot_stream, max_steps=0)


def test_replay_lets_every_robot_of_the_stream_submit(two_robot_stream):
    # kills runner.py:256 `MapManager(config, robots=stream.maps_by_robot.keys())` -> `MapManager(config)`:
    # a config that deals to one robot, with a stream of two, refused robot 2 ("unknown robot")
    from mrslam.config import default_config
    from mrslam.runner import replay

    config = default_config("victoria_park", {"protocol.maps_per_robot": [3]})  # robot 1 only
    res = replay(config, stream=two_robot_stream, max_steps=1)
    assert res.manager.robots == frozenset({1, 2}) and res.summary["maps"] == 2


def test_replay_with_max_steps_builds_only_the_maps_it_replays():
    # kills runner.py:255 (load_stream called without max_steps): a synthetic park built all its maps,
    # three per robot here, to replay one
    from mrslam.config import default_config
    from mrslam.runner import replay

    config = default_config("synthetic", {"data.synthetic.robots": 2, "data.synthetic.distance": 95.0})
    seen = []
    res = replay(config, max_steps=1, progress=lambda done, total: seen.append((done, total)))
    assert seen == [(1, 2), (2, 2)] and res.summary["maps"] == 2


# --- localmap -------------------------------------------------------------------------------


def _line(n: int, covariance=None, observations=None):
    """A straight run of ``n`` poses, 1 m apart, made by hand."""
    from mrslam.datasets import Dataset, make_observations

    cov = np.eye(3) * 1e-4 if covariance is None else np.asarray(covariance, dtype=float)
    obs = observations if observations is not None else make_observations([], [], [], [], [], [])
    return Dataset("line", "test", np.arange(n), [[1.0, 0.0, 0.0]] * (n - 1), np.tile(cov, (n - 1, 1, 1)), obs)


def test_segment_run_with_a_length_below_the_runs_float_resolution_ends_every_segment_one_pose_on():
    # kills localmap.py:221 (`end = max(end, start + 1)` dropped): cum[start] + 1e-300 == cum[start], so
    # searchsorted gave end == start and segment_run looped for ever, appending empty segments
    import signal

    from mrslam.localmap import segment_run

    if not hasattr(signal, "setitimer"):
        pytest.skip("needs POSIX interval timers")

    def hung(signum, frame):
        raise TimeoutError("segment_run did not return")

    previous = signal.signal(signal.SIGALRM, hung)
    signal.setitimer(signal.ITIMER_REAL, 2.0)
    try:
        segments = segment_run(_line(5), 1e-300)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert [(s.start, s.end, s.full) for s in segments] == [(0, 1, True), (1, 2, True), (2, 3, True), (3, 4, True)]


def test_sightings_at_the_runs_last_pose_belong_to_the_last_map():
    # kills localmap.py:450 (the bounds end at the last segment's end, not at num_poses): a tree seen
    # only from the run's very last pose was dropped from the last map
    from mrslam.datasets import make_observations
    from mrslam.localmap import build_local_maps

    obs = make_observations([1, 5], [10, 11], [0.3, -0.3], [4.0, 4.0], [0.01, 0.01], [0.1, 0.1])
    maps = build_local_maps(_line(6, observations=obs), 3.0, keep_remainder=True)  # poses 0..3, 3..5
    assert [m.pose_ids for m in maps] == [(0, 3), (3, 5)]
    assert maps[0].tree_ids.tolist() == [10] and maps[1].tree_ids.tolist() == [11]


def test_correlated_odometry_covariances_are_used_in_full():
    # kills localmap.py:248 (every odometry covariance taken as diagonal): one step from a fixed
    # reference, so the map's to_next covariance is the step's own covariance, off-diagonals too
    from mrslam.localmap import build_local_maps

    cov = np.array([[4e-4, 1e-4, 2e-5], [1e-4, 2e-4, 3e-5], [2e-5, 3e-5, 1e-4]])
    (m,) = build_local_maps(_line(2, covariance=cov), 1.0)
    assert np.allclose(m.to_next_covariance, cov, rtol=1e-4, atol=1e-10)


def test_each_sighting_has_the_noise_of_its_own_sigmas():
    # kills localmap.py:256 (the bearing-range model cache keyed by the bearing sigma alone): a sighting
    # with the same bearing sigma but a ten times larger range sigma got the first sighting's model
    from mrslam.datasets import make_observations
    from mrslam.localmap import build_local_maps

    obs = make_observations([0, 0], [1, 2], [0.0, np.pi / 2], [5.0, 5.0], [0.001, 0.001], [0.1, 1.0])
    (m,) = build_local_maps(_line(2, observations=obs), 1.0)
    assert m.tree_ids.tolist() == [1, 2]
    # tree 1 straight ahead (range along x), tree 2 to the left (range along y); the reference is fixed
    assert m.tree_covariances[0][0, 0] == pytest.approx(0.1**2, rel=1e-3)
    assert m.tree_covariances[1][1, 1] == pytest.approx(1.0**2, rel=1e-3)
