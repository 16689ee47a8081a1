"""Map accuracy against ground truth: rigid 2-D alignment per graph, then pooled errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrslam.evaluation import MapAccuracy, align_se2, map_accuracy


def _moved(xyt: np.ndarray, theta: float, t) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    xy = xyt[:, :2] @ np.array([[c, s], [-s, c]]) + np.asarray(t)
    return np.column_stack([xy, xyt[:, 2] + theta])


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(2, 30),
    theta=st.floats(-math.pi + 1e-6, math.pi - 1e-6),
    tx=st.floats(-1e3, 1e3),
    ty=st.floats(-1e3, 1e3),
    seed=st.integers(0, 2**31 - 1),
)
def test_a_rigidly_moved_map_has_no_error_and_the_motion_is_found(n, theta, tx, ty, seed):
    rng = np.random.default_rng(seed)
    truth = np.column_stack([rng.uniform(-50, 50, (n, 2)), rng.uniform(-3, 3, n)])
    if np.ptp(truth[:, :2], axis=0).max() < 1e-3:
        return  # all points in one place: no rotation to find
    seen = _moved(truth, theta, (tx, ty))  # the estimate is the truth in another frame
    th, t = align_se2(seen[:, :2], truth[:, :2])
    back = _moved(seen, th, t)
    assert np.allclose(back[:, :2], truth[:, :2], atol=1e-6)
    acc = map_accuracy(dict(enumerate(seen)), dict(enumerate(truth)))
    assert acc.maps == n and acc.graphs == 1
    assert acc.rmse < 1e-6 and acc.max < 1e-6 and acc.heading_rmse < 1e-9


def test_known_errors_are_measured():
    corners = [(10.0, 10.0), (-10.0, 10.0), (-10.0, -10.0), (10.0, -10.0)]
    truth = {i: (x, y, 0.0) for i, (x, y) in enumerate(corners)}
    # every corner 1 m further out (a scale no rigid motion undoes; by symmetry the best fit is the identity),
    # and the headings off by +-0.1 rad
    out = 1.0 + 1.0 / math.hypot(10.0, 10.0)
    seen = {i: (x * out, y * out, 0.1 if i % 2 else -0.1) for i, (x, y) in enumerate(corners)}
    acc = map_accuracy(seen, truth)
    assert acc.max == pytest.approx(1.0, abs=1e-9) and acc.rmse == pytest.approx(1.0, abs=1e-9)
    assert acc.heading_rmse == pytest.approx(0.1, abs=1e-9)
    # a map with its points in the wrong places is far off: the measure can fail
    shuffled = {0: seen[3], 1: seen[0], 2: seen[2], 3: seen[1]}
    assert map_accuracy(shuffled, truth).rmse > 5.0


def test_each_graph_is_aligned_in_its_own_frame():
    truth = {k: (float(k), 2.0 * k, 0.1 * k) for k in range(6)}
    t = np.array([list(v) for v in truth.values()])
    a = _moved(t[:3], 1.0, (5.0, 5.0))
    b = _moved(t[3:], -2.0, (-40.0, 3.0))
    seen = {**dict(zip(range(3), a)), **dict(zip(range(3, 6), b))}
    graph = {k: ("A" if k < 3 else "B") for k in truth}
    acc = map_accuracy(seen, truth, graph)
    assert acc == MapAccuracy(maps=6, graphs=2, rmse=acc.rmse, max=acc.max, heading_rmse=acc.heading_rmse)
    assert acc.rmse < 1e-9 and acc.heading_rmse < 1e-9
    assert map_accuracy(seen, truth).rmse > 1.0  # one frame for both: the two graphs disagree


def test_headings_wrap():
    acc = map_accuracy({0: (0.0, 0.0, math.pi - 0.01), 1: (1.0, 0.0, 0.0)},
                       {0: (0.0, 0.0, -math.pi + 0.01), 1: (1.0, 0.0, 0.0)})
    assert acc.heading_rmse == pytest.approx(0.02 / math.sqrt(2), abs=1e-9) and acc.maps == 2 and acc.max == 0.0


def test_a_graph_of_one_map_is_left_out():
    # its frame is arbitrary: with the rotation fixed at 0 its "heading error" was the robot's true start heading
    truth = {"a": (5.0, 5.0, 1.2), "b": (0.0, 0.0, 0.0), "c": (3.0, 0.0, 0.0)}
    seen = {"a": (0.0, 0.0, 0.0), "b": (0.0, 0.0, 0.0), "c": (3.0, 0.0, 0.0)}
    graph = {"a": 1, "b": 2, "c": 2}
    assert map_accuracy(seen, truth, graph) == MapAccuracy(maps=2, graphs=1, rmse=0.0, max=0.0, heading_rmse=0.0)
    with pytest.raises(ValueError, match="no graph has two poses"):
        map_accuracy({"a": seen["a"]}, truth, graph)
    with pytest.raises(ValueError, match="the pose of a must be three finite numbers"):  # checked all the same
        map_accuracy({**seen, "a": (math.nan, 0.0, 0.0)}, truth, graph)


def test_gtsam_poses_are_read():
    gtsam = pytest.importorskip("gtsam")
    acc = map_accuracy({0: gtsam.Pose2(1.0, 2.0, 0.5), 1: gtsam.Pose2(3.0, 2.0, 0.5)},
                       {0: (0.0, 0.0, 0.0), 1: (2.0, 0.0, 0.0)})
    assert acc.rmse < 1e-12 and acc.heading_rmse == pytest.approx(0.5, abs=1e-12)  # moved by (1, 2), not turned


@pytest.mark.parametrize("poses, truth, graph_of, message", [
    ({0: (0, 0, 0)}, {1: (0, 0, 0)}, None, "no pose has a true pose"),
    ({0: (0, 0), 1: (1, 0, 0)}, {0: (0, 0, 0), 1: (1, 0, 0)}, None, "the pose of 0 must be three finite numbers"),
    ({0: (0, 0, float("nan")), 1: (1, 0, 0)}, {0: (0, 0, 0), 1: (1, 0, 0)}, None, "three finite numbers"),
    ({0: (0, 0, 0)}, {0: (0, 0, 0)}, {}, "pose 0 has no graph in graph_of"),
])
def test_bad_input_is_named(poses, truth, graph_of, message):
    with pytest.raises(ValueError, match=message):
        map_accuracy(poses, truth, graph_of)


def test_align_refuses_mismatched_shapes():
    with pytest.raises(ValueError, match=r"two \(n, 2\) arrays"):
        align_se2(np.zeros((3, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        align_se2([[0.0, math.inf]], [[0.0, 0.0]])


@pytest.mark.parametrize("bad", [[["1", "0"], ["1", "0"]], [[True, 0], [1, 0]], [[0.0, np.False_], [1.0, 0.0]]])
def test_align_refuses_text_and_bools_as_map_accuracy_does(bad):
    # helper-72's report: dtype=float read "1" and True as 1.0, where finite_xyt refuses both
    with pytest.raises(ValueError, match=r"^align_se2: estimated must be an \(n, 2\) array of real numbers, got "):
        align_se2(bad, [[0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(ValueError, match=r"^align_se2: true must be"):
        align_se2([[0.0, 0.0], [1.0, 0.0]], bad)


def test_a_synthetic_replay_reports_its_error_against_the_truth():
    import mrslam
    from mrslam.backend.se2 import compose
    from mrslam.protocol import load_stream

    config = mrslam.default_config("synthetic")
    stream = load_stream(config, max_steps=8)
    s = mrslam.replay(config, stream=stream).summary
    assert 0.0 < s["map_error_rmse"] <= s["map_error_max"] < 1.0 and 0.0 < s["map_heading_rmse"] < 0.05
    # the maps' own odometry chained, each robot aligned on its own, is far worse: the back end did something
    poses, graph = {}, {}
    for robot, maps in stream.maps_by_robot.items():
        x = np.zeros(3)
        for m in maps:
            poses[m.key], graph[m.key] = x.copy(), robot
            x = compose(x, np.array([m.to_next.x(), m.to_next.y(), m.to_next.theta()]))
    assert map_accuracy(poses, stream.truth, graph).rmse > 3 * s["map_error_rmse"]
    # after one step every robot's graph is one map: nothing to measure, no keys (it said 1.18 rad)
    one = mrslam.replay(config, stream=stream, max_steps=1).summary
    assert not any(k.startswith(("map_error", "map_heading")) for k in one)
    # Victoria Park has no ground truth: no such keys
    vp = mrslam.replay(mrslam.default_config("victoria_park"), max_steps=1).summary
    assert not any(k.startswith(("map_error", "map_heading")) for k in vp)
