"""Local maps: cutting runs by distance, solving segments, and checking the maps against the data."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from mrslam.datasets import Dataset, make_observations, se2, synthetic_park, victoria_park
from mrslam.errors import DataError
from mrslam.keys import MapKey
from mrslam.localmap import LocalMap, build_local_maps, segment_run


@pytest.fixture(scope="session")
def vp() -> Dataset:
    return victoria_park()


@pytest.fixture(scope="session")
def vp_maps(vp) -> list[LocalMap]:
    return build_local_maps(vp, 40.0)  # with the remainder


def _pose_vec(p) -> np.ndarray:
    return np.array([p.x(), p.y(), p.theta()])


def _index_of(data: Dataset) -> dict[int, int]:
    return {int(p): i for i, p in enumerate(data.pose_ids)}


def _sightings_of(obs, idx: dict[int, int], m, last: bool):
    """Mask of the sightings map ``m`` owns: its poses, the boundary pose belonging to
    the next map (except for the last map)."""
    s, e = idx[m.pose_ids[0]], idx[m.pose_ids[1]]
    return (obs["pose"] >= s) & ((obs["pose"] <= e) if last else (obs["pose"] < e))


def test_victoria_park_gives_99_full_maps_and_a_remainder(vp, vp_maps):
    full = [m for m in vp_maps if m.distance >= 40.0]
    assert len(vp_maps) == 100 and len(full) == 99
    longest_step = float(np.hypot(vp.odometry[:, 0], vp.odometry[:, 1]).max())
    for m in full:
        assert 40.0 <= m.distance < 40.0 + longest_step + 1e-9
    assert vp_maps[-1].distance == pytest.approx(36.57, abs=0.01)
    assert sum(m.distance for m in vp_maps) == pytest.approx(vp.distance)
    assert len(build_local_maps(vp, 40.0, keep_remainder=False)) == 99


def test_segments_share_boundary_poses(vp, vp_maps):
    assert vp_maps[0].pose_ids[0] == vp.pose_ids[0]
    assert vp_maps[-1].pose_ids[1] == vp.pose_ids[-1]
    for a, b in zip(vp_maps, vp_maps[1:]):
        assert a.pose_ids[1] == b.pose_ids[0]
    idx = _index_of(vp)
    for m in vp_maps:
        assert len(m.trajectory) == idx[m.pose_ids[1]] - idx[m.pose_ids[0]] + 1


def test_fields_shapes_keys_and_read_only(vp_maps):
    for k, m in enumerate(vp_maps):
        assert (m.robot, m.index, m.key) == (1, k, MapKey(1, k))
        assert isinstance(m.to_next, gtsam.Pose2)
        n = len(m.tree_ids)
        assert m.trees.shape == (n, 2) and m.tree_covariances.shape == (n, 2, 2)
        assert m.to_next_covariance.shape == (3, 3)
        assert list(m.tree_ids) == sorted(set(m.tree_ids.tolist()))
        np.testing.assert_allclose(m.trajectory[0], 0.0, atol=1e-5)
        _close_pose(m.trajectory[-1], _pose_vec(m.to_next))
        for a in (m.trees, m.tree_covariances, m.tree_ids, m.trajectory, m.to_next_covariance):
            assert not a.flags.writeable


def _close_pose(a, b, atol=1e-9):
    np.testing.assert_allclose(a[:2], b[:2], atol=atol)
    assert abs(float(se2.wrap_angle(a[2] - b[2]))) < atol


def test_covariances_symmetric_positive_definite(vp_maps):
    for m in vp_maps:
        for c in (m.to_next_covariance, *m.tree_covariances):
            np.testing.assert_array_equal(c, c.T)
            assert np.linalg.eigvalsh(c)[0] > 0


def test_each_sighting_is_used_by_exactly_one_map(vp, vp_maps):
    """Boundary poses are shared, sightings are not: maps stay statistically independent."""
    idx = _index_of(vp)
    obs = vp.observations
    expected = []
    for k, m in enumerate(vp_maps):
        sel = _sightings_of(obs, idx, m, last=k == len(vp_maps) - 1)
        assert set(m.tree_ids.tolist()) == set(obs["tree"][sel].tolist())
        expected.append(sel)
    assert np.all(np.sum(expected, axis=0) == 1)


def test_trees_land_where_dead_reckoning_puts_them(vp, vp_maps):
    """A local tree carried to the world by the dead-reckoned reference agrees with the run's dead reckoning.

    The bound is three times the observation noise of the mean of the
    segment's sightings of that tree (lateral range*bearing_sigma, radial range_sigma).
    """
    dr = vp.dead_reckoning()
    points = vp.observed_points(dr)
    idx = _index_of(vp)
    obs = vp.observations
    deviations = []
    for k, m in enumerate(vp_maps):
        s, e = idx[m.pose_ids[0]], idx[m.pose_ids[1]]
        in_seg = _sightings_of(obs, idx, m, last=k == len(vp_maps) - 1)
        world = se2.transform_from(dr[s], m.trees)
        for tree, where in zip(m.tree_ids, world):
            sel = in_seg & (obs["tree"] == tree)
            noise = np.mean(np.hypot(obs["range"][sel] * obs["bearing_sigma"][sel], obs["range_sigma"][sel]))
            deviation = np.linalg.norm(where - points[sel].mean(axis=0))
            assert deviation <= 3.0 * noise / np.sqrt(sel.sum()), (m.key, int(tree), deviation)
            deviations.append(deviation)
        # the segment's end, too: odometry is far tighter than the sightings
        to_next_dr = se2.between(dr[s], dr[e])
        np.testing.assert_allclose(_pose_vec(m.to_next)[:2], to_next_dr[:2], atol=0.5)
    assert np.median(deviations) < 0.1


def test_progress_reports_every_map():
    run = synthetic_park(robots=1, seed=2, distance=130.0).runs[0]
    calls = []
    maps = build_local_maps(run, 30.0, robot=3, progress=lambda done, total: calls.append((done, total)))
    assert calls == [(k, len(maps)) for k in range(1, len(maps) + 1)]
    assert all(m.robot == 3 and m.key == MapKey(3, m.index) for m in maps)


@pytest.mark.parametrize("scale", [1e200, 1e-200])
def test_a_noise_scale_whose_square_overflows_is_a_value_error(scale):
    # regression: 1e200 ** 2 raised OverflowError out of build_local_maps
    run = synthetic_park(robots=1, seed=2, distance=40.0).runs[0]
    with pytest.raises(ValueError, match="odometry_sigma_scale"):
        build_local_maps(run, 30.0, odometry_sigma_scale=scale)


def test_segment_run_cuts_by_distance():
    steps = [[1.0, 0.0, 0.0]] * 7 + [[0.0, 0.0, 0.1]] * 2 + [[0.5, 0.0, 0.0]] * 5  # includes turning in place
    n = len(steps) + 1
    d = Dataset("toy", "test", np.arange(n), steps, np.tile(np.eye(3) * 1e-4, (n - 1, 1, 1)),
                make_observations([], [], [], [], [], []))
    segs = segment_run(d, 3.0)
    assert [(s.start, s.end, s.full) for s in segs] == [(0, 3, True), (3, 6, True), (6, 13, True), (13, 14, False)]
    assert [s.distance for s in segs] == [3.0, 3.0, 3.0, 0.5]
    with pytest.raises(ValueError, match="segment_length"):
        segment_run(d, 0.0)


@pytest.mark.parametrize("length", [True, np.bool_(True), "40", float("inf"), -1.0, pytest.param(10**400, id="huge-int"), None])
def test_segment_length_must_be_a_positive_real_not_a_bool(length):
    # regression: True was taken as 1 m while numpy's int64(40) and float32(40) were refused
    run = synthetic_park(robots=1, seed=2, distance=100.0).runs[0]
    with pytest.raises(ValueError, match="segment_length"):
        segment_run(run, length)
    with pytest.raises(ValueError, match="segment_length"):
        build_local_maps(run, length)


def test_numpy_scalars_are_numbers_of_metres_and_scales():
    run = synthetic_park(robots=1, seed=2, distance=100.0).runs[0]
    expected = [(s.start, s.end, s.full) for s in segment_run(run, 40.0)]
    for length in (40, np.int64(40), np.float32(40.0), np.float64(40.0)):
        assert [(s.start, s.end, s.full) for s in segment_run(run, length)] == expected
    ref = build_local_maps(run, 40.0, odometry_sigma_scale=2.0)
    for scale in (2, np.int64(2), np.float32(2.0)):
        maps = build_local_maps(run, np.int64(40), odometry_sigma_scale=scale)
        assert [m.to_next_covariance.tobytes() for m in maps] == [m.to_next_covariance.tobytes() for m in ref]


@pytest.mark.parametrize("kwargs, name", [
    ({"odometry_sigma_scale": True}, "odometry_sigma_scale"),
    ({"odometry_sigma_scale": "10"}, "odometry_sigma_scale"),
    ({"robot": True}, "robot"),
    ({"robot": 0}, "robot"),
    ({"robot": 1.5}, "robot"),
])
def test_build_local_maps_names_a_bad_argument(kwargs, name):
    run = synthetic_park(robots=1, seed=2, distance=40.0).runs[0]
    with pytest.raises(ValueError, match=f"^{name} "):
        build_local_maps(run, 30.0, **kwargs)


def test_build_local_maps_checks_its_data_progress_and_robot_before_solving_a_map(monkeypatch):
    """helper-72's report: a bad progress hook failed after the first map was solved, a
    synthetic park (not one of its runs) failed with an AttributeError, and robot 10**18
    built every map that submit then refused."""
    import mrslam.localmap as localmap

    def no_solve(*args, **kwargs):
        raise AssertionError("a map was solved")

    monkeypatch.setattr(localmap, "_solve_segment", no_solve)
    park = synthetic_park(robots=1, seed=2, distance=40.0)
    with pytest.raises(TypeError, match=r"^build_local_maps: data must be a Dataset \(one robot's run: take its "
                                        r"\.runs\[i\]\), got SyntheticPark$"):
        build_local_maps(park, 30.0)
    for hook in ("x", lambda: None):
        with pytest.raises(TypeError, match=r"^build_local_maps: progress "):
            build_local_maps(park.runs[0], 30.0, progress=hook)
    with pytest.raises(ValueError, match=r"^robot numbers have at most 18 digits"):
        build_local_maps(park.runs[0], 30.0, robot=10**18)


@pytest.mark.parametrize("value", ["no", "yes", 0, 1, None, 1.0])
def test_keep_remainder_must_be_a_bool(value):
    # review: keep_remainder="no" was taken as true (a non-empty string)
    run = synthetic_park(robots=1, seed=2, distance=40.0).runs[0]
    with pytest.raises(ValueError, match=r"^keep_remainder must be a bool, got "):
        build_local_maps(run, 30.0, keep_remainder=value)


def test_keep_remainder_takes_numpy_bools():
    run = synthetic_park(robots=1, seed=2, distance=40.0).runs[0]
    assert len(build_local_maps(run, 30.0, keep_remainder=np.bool_(False))) == 1
    assert len(build_local_maps(run, 30.0, keep_remainder=np.bool_(True))) == 2


_ARRAYS = ("to_next_covariance", "trees", "tree_covariances", "tree_ids", "trajectory")


def test_local_maps_stay_read_only_through_pickle_and_copies():
    # review: pickle and deepcopy gave writable arrays back
    import copy
    import pickle

    m = build_local_maps(synthetic_park(robots=1, seed=1, distance=45.0).runs[0], keep_remainder=False)[0]
    for twin in (pickle.loads(pickle.dumps(m)), copy.deepcopy(m), copy.copy(m)):
        assert isinstance(twin, LocalMap)
        for name in _ARRAYS:
            a, b = getattr(m, name), getattr(twin, name)
            assert not b.flags.writeable, name
            assert a.tobytes() == b.tobytes() and a.dtype == b.dtype and a.shape == b.shape, name
        assert (twin.key, twin.robot, twin.index, twin.pose_ids, twin.distance) == (m.key, m.robot, m.index,
                                                                                   m.pose_ids, m.distance)
        assert twin.to_next.equals(m.to_next, 0.0)


def test_copying_a_map_built_by_hand_leaves_its_arrays_as_they_were():
    import copy

    arrays = dict(to_next_covariance=np.eye(3), trees=np.zeros((1, 2)), tree_covariances=np.eye(2)[None],
                  tree_ids=np.array([4]), trajectory=np.zeros((2, 3)))
    m = LocalMap(1, 0, MapKey(1, 0), gtsam.Pose2(), distance=1.0, **arrays)
    twin = copy.copy(m)
    assert all(a.flags.writeable for a in arrays.values())  # the caller's arrays: not frozen behind its back
    assert not any(getattr(twin, name).flags.writeable for name in _ARRAYS)


def test_max_maps_builds_the_first_maps_of_a_full_build():
    run = synthetic_park(robots=1, seed=2, distance=130.0).runs[0]
    full = build_local_maps(run, 30.0)
    calls = []
    first = build_local_maps(run, 30.0, max_maps=2, progress=lambda done, total: calls.append((done, total)))
    assert calls == [(1, 2), (2, 2)] and len(full) > 2
    for a, b in zip(first, full):
        assert a.key == b.key and a.pose_ids == b.pose_ids
        assert a.to_next_covariance.tobytes() == b.to_next_covariance.tobytes()
        assert a.trees.tobytes() == b.trees.tobytes() and a.trajectory.tobytes() == b.trajectory.tobytes()
    assert len(build_local_maps(run, 30.0, max_maps=99)) == len(full)
    assert build_local_maps(run, 30.0, max_maps=0) == []
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="max_maps"):
            build_local_maps(run, 30.0, max_maps=bad)


def test_a_map_without_trees_is_just_an_edge():
    n = 6
    d = Dataset("bare", "test", np.arange(n), [[1.0, 0.0, 0.1]] * (n - 1), np.tile(np.eye(3) * 1e-4, (n - 1, 1, 1)),
                make_observations([], [], [], [], [], []))
    (m,) = build_local_maps(d, 100.0)
    assert m.trees.shape == (0, 2) and m.tree_covariances.shape == (0, 2, 2)
    _close_pose(_pose_vec(m.to_next), se2.dead_reckon(d.odometry)[-1], atol=1e-6)
    # pure odometry: the covariance is the propagated one
    assert m.to_next_covariance[2, 2] == pytest.approx(5e-4, rel=1e-3)


def test_non_positive_noise_is_a_data_error():
    n = 4
    covs = np.tile(np.eye(3) * 1e-4, (n - 1, 1, 1))
    zero_sigma = make_observations([1], [99], [0.0], [5.0], [0.0], [0.1])
    with pytest.raises(DataError, match="sigma"):
        Dataset("bad", "test", np.arange(n), [[1.0, 0.0, 0.0]] * (n - 1), covs, zero_sigma)
    covs[1, 2, 2] = 0.0
    with pytest.raises(DataError, match="positive definite"):
        Dataset("bad", "test", np.arange(n), [[1.0, 0.0, 0.0]] * (n - 1), covs, make_observations([], [], [], [], [], []))


@pytest.fixture(scope="session")
def synthetic():
    park = synthetic_park(robots=4, seed=0)
    maps = [build_local_maps(run, 30.0, robot=r, keep_remainder=False) for r, run in enumerate(park.runs, start=1)]
    return park, maps


def test_synthetic_maps_agree_with_ground_truth_within_their_covariances(synthetic):
    """Normalised estimation errors (NEES per degree of freedom) average close to 1."""
    park, maps_by_robot = synthetic
    trees = park.tree_positions()
    pose_nees, tree_nees = [], []
    for true, maps in zip(park.true_poses, maps_by_robot):
        assert len(maps) == 20
        for m in maps:
            a, b = m.pose_ids  # synthetic pose ids are indices
            err = se2.logmap(se2.between(se2.between(true[a], true[b]), _pose_vec(m.to_next)))
            pose_nees.append(err @ np.linalg.solve(m.to_next_covariance, err) / 3.0)
            for tree, xy, cov in zip(m.tree_ids, m.trees, m.tree_covariances):
                truth = se2.between(true[a], np.r_[trees[int(tree)], 0.0])[:2]
                d = xy - truth
                tree_nees.append(d @ np.linalg.solve(cov, d) / 2.0)
    assert len(pose_nees) == 80 and len(tree_nees) > 1000
    assert 0.6 < np.mean(pose_nees) < 1.6, np.mean(pose_nees)
    assert 0.7 < np.mean(tree_nees) < 1.4, np.mean(tree_nees)
    # and no wild outliers: chi-square(3) beyond 25 has probability ~1e-5
    assert max(pose_nees) * 3.0 < 25.0


@pytest.mark.parametrize("module", ['mrslam.localmap'])
def test_docstring_examples_run(module):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def test_benchmark_script_runs(tmp_path, capsys):
    import importlib.util
    import json
    from pathlib import Path

    script = Path(__file__).resolve().parent.parent / "scripts" / "bench_localmaps.py"
    spec = importlib.util.spec_from_file_location("bench_localmaps", script)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = tmp_path / "bench.json"
    assert bench.main(["--repeat", "1", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    vp = next(r for r in report["results"] if r["case"] == "victoria_park")
    # the maps the replay builds (keep_remainder = false): it built the 100th, a short remainder, too
    assert (vp["maps"], vp["full_maps"], vp["trees"], vp["remainder_m"]) == (99, 99, 151, 0.0)
    assert report["arguments"] == {"repeat": 1, "large": False, "json": str(out)}
    assert [r["runs"] for r in report["results"]] == [1, 1]
    assert "victoria_park" in capsys.readouterr().out


def test_the_odometry_scale_multiplies_the_odometry_variances_by_its_square():
    # mutant (a mutation run): variances times the scale, not its square; only a 1e200 overflow case noticed
    from mrslam.datasets import Dataset, make_observations

    n = 41
    run = Dataset(name="straight", source="test", pose_ids=np.arange(n), odometry=np.tile([1.0, 0.0, 0.01], (n - 1, 1)),
                  odometry_covariances=np.tile(np.diag([1e-4, 4e-6, 4e-6]), (n - 1, 1, 1)),
                  observations=make_observations([], [], [], [], [], []))
    one = build_local_maps(run, 10.0, odometry_sigma_scale=1.0, keep_remainder=False)
    ten = build_local_maps(run, 10.0, odometry_sigma_scale=10.0, keep_remainder=False)
    assert len(one) == len(ten) >= 3
    for a, b in zip(one, ten):
        np.testing.assert_allclose(b.to_next_covariance, 100.0 * a.to_next_covariance, rtol=1e-4)  # (mutant: 10x)


def test_a_local_maps_repr_is_one_line_of_shapes_whatever_it_holds():
    # a user's report: repr(LocalMap) printed every array (over 100 lines of trajectory)
    import dataclasses

    from mrslam.datasets import synthetic_park

    m = build_local_maps(synthetic_park(robots=1, seed=1, distance=45.0).runs[0], keep_remainder=False)[0]
    text = repr(m)
    assert "\n" not in text and len(text) < 300, text
    assert text.startswith("LocalMap(r1:0, robot=1, index=0, to_next=(33.7265, -21.1435, -0.766657), ")
    assert f"trajectory {len(m.trajectory)}x3" in text and f"trees {len(m.tree_ids)}x2" in text
    odd = dataclasses.replace(m, to_next=None, trees="x", trajectory=object())  # never raises
    assert "to_next=None" in repr(odd) and "trees str" in repr(odd) and "trajectory object" in repr(odd)

    class Unprintable:
        def __repr__(self):
            raise RuntimeError("no")

        __str__ = __repr__

    worse = dataclasses.replace(m, robot=Unprintable(), key=Unprintable(), distance=np.float64(3.0))
    assert repr(worse).startswith("LocalMap(<Unprintable>, robot=<Unprintable>, index=0, ") and "distance=3," in repr(worse)
