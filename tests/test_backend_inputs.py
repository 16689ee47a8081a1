"""Argument checks of the back end's pure helpers (χ², tree alignment), ``rekey`` and the reports.

The rule: bad input gets a clear error naming the function, the argument and the
value, and changes nothing (a caller's arrays stay as they were).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrslam.backend import alignment
from mrslam.backend.alignment import align_trees
from mrslam.backend.chi2 import MAX_DOF, chi2_cdf, chi2_quantile
from mrslam.backend.se2 import rot
from mrslam.keys import MapKey

# --- chi2 ------------------------------------------------------------------------------------


def test_chi2_cdf_of_infinity_is_one_and_of_minus_infinity_zero():
    # review: chi2_cdf(inf, 3) was 0.0 (the continued fraction met inf - inf)
    for dof in (1, 3, 40):
        assert chi2_cdf(math.inf, dof) == 1.0
        assert chi2_cdf(np.float64(np.inf), np.int64(dof)) == 1.0
        assert chi2_cdf(-math.inf, dof) == 0.0
    assert chi2_cdf(10**400, 3) == 1.0 and chi2_cdf(-(10**400), 3) == 0.0  # ints beyond float range
    assert chi2_cdf(1e300, 3) == 1.0


@pytest.mark.parametrize("x", [math.nan, np.float32("nan"), True, np.bool_(False), "1.0", None, [1.0]])
def test_chi2_cdf_refuses_an_x_that_is_no_real_number(x):
    # review: chi2_cdf(nan, 3) was 0.0; NaN has no probability: refused (documented)
    with pytest.raises(ValueError, match=r"^chi2_cdf: x must be a real number"):
        chi2_cdf(x, 3)


_BAD_DOF = [math.nan, math.inf, True, np.bool_(True), 3.0, np.float64(3), "3", None, 0, -1, MAX_DOF + 1,
            pytest.param(10**400, id="10**400")]


@pytest.mark.parametrize("dof", _BAD_DOF)
def test_chi2_cdf_refuses_a_dof_that_is_no_positive_integer(dof):
    # review: chi2_cdf(1.0, nan) was 0.0
    with pytest.raises(ValueError, match=r"^chi2_cdf: dof must be a positive integer"):
        chi2_cdf(1.0, dof)


@pytest.mark.parametrize("dof", _BAD_DOF)
def test_chi2_quantile_refuses_a_dof_that_is_no_positive_integer(dof):
    # review: True was taken as 1, NaN gave "cannot convert float NaN to integer", inf an OverflowError
    with pytest.raises(ValueError, match=r"^chi2_quantile: dof must be a positive integer"):
        chi2_quantile(0.9, dof)


def test_chi2_quantile_checks_its_arguments_before_its_cache():
    # the cache takes True for 1 and 3.0 for 3: a checked call must not let the bool in
    good = chi2_quantile(0.9, 1)
    with pytest.raises(ValueError, match="dof"):
        chi2_quantile(0.9, True)
    assert chi2_quantile(0.9, np.int64(1)) == good
    for confidence in (True, math.nan, "0.9", None):
        with pytest.raises(ValueError, match=r"^chi2_quantile: confidence must be in \(0, 1\)"):
            chi2_quantile(confidence, 3)


def test_chi2_is_accurate_up_to_its_largest_dof():
    # the limit is where the series still converges: the Wilson-Hilferty approximation agrees
    k = MAX_DOF
    z = 2.3263478740408408  # the 0.99 quantile of N(0, 1)
    wilson_hilferty = k * (1 - 2 / (9 * k) + z * math.sqrt(2 / (9 * k))) ** 3
    assert chi2_quantile(0.99, k) == pytest.approx(wilson_hilferty, rel=1e-9)


# --- align_trees -----------------------------------------------------------------------------


def _three_trees():
    pb = np.array([[1.0, 0.0], [0.0, 2.0], [3.0, 1.0]])
    pa = pb @ rot(0.5).T + [2.0, -1.0]
    return pa, pb, np.tile(np.eye(2) * 0.01, (3, 1, 1))


@pytest.mark.parametrize("which", ["cov_a", "cov_b"])
@pytest.mark.parametrize("bad, message", [
    (np.zeros((2, 2)), "not positive definite"),  # review: a NaN pose
    (-np.eye(2) * 0.01, "not positive definite"),  # review: a negative chi2 and covariance
    (np.array([[0.01, 0.001], [-0.001, 0.01]]), "not symmetric"),
    (np.diag([1.0, 1e-13]), "ill-conditioned"),
])
def test_align_trees_refuses_a_covariance_that_is_not_positive_definite(which, bad, message):
    pa, pb, cov = _three_trees()
    covs = {"cov_a": cov.copy(), "cov_b": cov.copy()}
    covs[which][1] = bad
    before = {k: v.copy() for k, v in covs.items()}
    with pytest.raises(ValueError, match=rf"^align_trees: {which}\[1\] is {message}"):
        align_trees(pa, covs["cov_a"], pb, covs["cov_b"])
    for k in covs:  # the caller's arrays are as they were
        np.testing.assert_array_equal(covs[k], before[k])


@pytest.mark.parametrize("which", ["points_a", "cov_a", "points_b", "cov_b"])
@pytest.mark.parametrize("kind", ["text", "bool", "one bool", "complex", "int beyond float"])
def test_align_trees_refuses_text_bools_and_complex_numbers_by_name(which, kind):
    """helper-73's report: dtype=float read "1" and True as numbers and dropped an imaginary
    part with a warning; 10**400 raised Python's own OverflowError."""
    import warnings

    pa, pb, cov = _three_trees()
    args = {"points_a": pa, "cov_a": cov, "points_b": pb, "cov_b": cov}
    good = args[which]
    args[which] = {
        "text": lambda: good.astype(str).tolist(),
        "bool": lambda: good > 0,
        "one bool": lambda: [[True if (i, j) == (0, 0) else x for j, x in enumerate(row)] for i, row in
                             enumerate(good.reshape(len(good), -1).tolist())],
        "complex": lambda: good + 0j,
        "int beyond float": lambda: [[10**400] + row[1:] for row in good.reshape(len(good), -1).tolist()],
    }[kind]()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=rf"^align_trees: {which} must be an array of real numbers, got "):
            align_trees(args["points_a"], args["cov_a"], args["points_b"], args["cov_b"])


@pytest.mark.parametrize("kwargs", [{"max_iterations": -1}, {"max_iterations": 2.5}, {"max_iterations": "3"},
                                    {"max_iterations": True}, {"tolerance": "x"}, {"tolerance": math.nan},
                                    {"tolerance": -1.0}])
def test_align_trees_checks_max_iterations_and_tolerance(kwargs):
    # helper-73's report: -1 ran no iteration, 2.5 and "3" failed inside with Python's own errors
    pa, pb, cov = _three_trees()
    (name, _), = kwargs.items()
    with pytest.raises(ValueError, match=rf"^align_trees: {name} must be "):
        align_trees(pa, cov, pb, cov, **kwargs)
    assert align_trees(pa, cov, pb, cov, max_iterations=np.int64(0), tolerance=0).count == 3


def test_the_covariance_checks_refuse_text_and_bools():
    from mrslam.backend.factors import check_conditioning, check_covariance, well_conditioned

    for bad in ([[True, False, False], [False, True, False], [False, False, True]], np.eye(3).astype(str).tolist(),
                np.eye(3) * (1 + 0j)):
        for check in (check_covariance, check_conditioning):
            with pytest.raises(ValueError, match=r"^covariance must be an array of real numbers"):
                check(bad)
        with pytest.raises(ValueError, match=r"^well_conditioned: covs must be an array of real numbers"):
            well_conditioned(bad)


@pytest.mark.parametrize("frame", ["A", "B"])
def test_align_trees_says_when_the_trees_do_not_fix_the_pose(frame):
    # review: all trees at one point failed deep in numpy with "LinAlgError: Singular matrix"
    pa, pb, cov = _three_trees()
    point = np.full((3, 2), 7.0)
    args = (point, cov, pb, cov) if frame == "A" else (pa, cov, point, cov)
    with pytest.raises(ValueError, match=rf"^align_trees: degenerate geometry: .* in map {frame}'s frame"):
        align_trees(*args)


def test_align_trees_turns_singular_normal_equations_into_a_value_error():
    # nearly (not exactly) coincident trees: the normal equations are singular to rounding
    pa, _, cov = _three_trees()
    nearly = np.ones((3, 2)) + [[0.0, 0.0], [1e-12, 0.0], [0.0, 1e-12]]
    try:
        align_trees(pa, cov, nearly, cov)
    except ValueError as e:
        assert str(e).startswith("align_trees: degenerate geometry")
    except np.linalg.LinAlgError as e:  # pragma: no cover - the defect
        pytest.fail(f"a raw LinAlgError: {e}")


def test_the_manager_counts_a_degenerate_alignment_as_failed(monkeypatch):
    from mrslam import manager as manager_module
    from mrslam.config import default_config
    from mrslam.datasets import synthetic_park
    from mrslam.localmap import build_local_maps
    from mrslam.manager import MapManager

    original = manager_module.align_trees

    def coincident(pa, ca, pb, cb, **kwargs):  # every tree of map B at one point
        return original(pa, ca, np.zeros_like(pb), cb, **kwargs)

    monkeypatch.setattr(manager_module, "align_trees", coincident)
    park = synthetic_park(robots=2, size=(60.0, 50.0), trees=60, distance=95.0)  # as runner.demo_run
    manager = MapManager(default_config("synthetic"))
    steps = [
        manager.submit(m)
        for r, run in enumerate(park.runs, 1)
        for m in build_local_maps(run, 30.0, robot=r, keep_remainder=False)
    ]
    candidates = [c for s in steps for c in s.candidates]
    assert candidates and all(c.decision == "rejected" for c in candidates)
    assert all(c.reason.startswith("alignment failed: align_trees: degenerate geometry") for c in candidates)
    assert manager.submissions == 6


def test_align_trees_says_it_holds_the_weights_fixed_not_that_it_minimises():
    # review: the docstrings said the result "minimises" the weighted objective; Gauss-Newton
    # holds the weights fixed, so with anisotropic covariances it is a nearby fixed point
    text = (alignment.__doc__ or "") + (align_trees.__doc__ or "")
    assert "minimises" not in text
    assert "holds them fixed" in text and "not the exact minimiser" in text
    # and that is what it does: the gradient with the weights frozen vanishes, the full one does not
    rng = np.random.default_rng(4)
    pb = rng.uniform(-10, 10, (3, 2))
    a = rng.normal(size=(3, 2, 2))
    ca = a @ a.transpose(0, 2, 1) + 0.05 * np.eye(2)
    cb = ca[::-1].copy()
    pa = pb @ rot(0.3).T + [1.0, 2.0] + rng.normal(0, 0.5, (3, 2))
    res = align_trees(pa, ca, pb, cb, max_iterations=50, tolerance=1e-30)

    def objective(p):
        R = rot(p[2])
        r = pa - (pb @ R.T + p[:2])
        return float(np.einsum("ki,kij,kj->", r, np.linalg.inv(ca + R @ cb @ R.T), r))

    _, g, _ = alignment._normal_equations(res.pose, pa, ca, pb, cb)
    assert np.abs(g).max() < 1e-8
    h = 1e-6
    d_theta = (objective(res.pose + [0, 0, h]) - objective(res.pose - [0, 0, h])) / (2 * h)
    assert abs(d_theta) > 1e-3  # not a stationary point of the full objective


# --- rekey -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def a_map():
    from mrslam.datasets import synthetic_park
    from mrslam.localmap import build_local_maps

    return build_local_maps(synthetic_park(robots=1, seed=1, distance=45.0).runs[0], keep_remainder=False)[0]


@pytest.mark.parametrize("robot, error", [
    (2.7, TypeError), (True, TypeError), (np.bool_(True), TypeError), ("3", TypeError), (None, TypeError),
    (2.0, TypeError), (0, ValueError), (-1, ValueError),
])
def test_rekey_refuses_what_deal_and_robot_numbers_refuse(a_map, robot, error):
    # review: 2.7 became r2, True r1, "3" r3; 0 and -1 were taken
    from mrslam.protocol import rekey

    with pytest.raises(error, match=r"^rekey: robot must be an int >= 1, got "):
        rekey(a_map, robot, 0)
    assert a_map.key == MapKey(1, 0) and a_map.robot == 1


@pytest.mark.parametrize("index, error", [(1.5, TypeError), (True, TypeError), ("0", TypeError), (-1, ValueError)])
def test_rekey_refuses_an_index_that_is_no_integer_from_0(a_map, index, error):
    from mrslam.protocol import rekey

    with pytest.raises(error, match=r"^rekey: index must be an int >= 0, got "):
        rekey(a_map, 2, index)


def test_rekey_takes_numpy_integers(a_map):
    from mrslam.protocol import rekey

    m = rekey(a_map, np.int64(3), np.int32(5))
    assert m.key == MapKey(3, 5) and type(m.robot) is int and type(m.index) is int


# --- reports ---------------------------------------------------------------------------------


def test_to_jsonable_takes_numpy_time_deltas():
    # helper-74's report: np.timedelta64 is an np.integer to numpy, and int() of it raised TypeError
    import json

    from mrslam.reports import to_jsonable

    assert to_jsonable(np.timedelta64(5, "s")) == "0:00:05" and to_jsonable(np.datetime64("2020-01-01")) == "2020-01-01"
    assert json.loads(json.dumps(to_jsonable({"dt": np.timedelta64(3, "D")}))) == {"dt": "3 days, 0:00:00"}
    assert to_jsonable(np.int64(3)) == 3


def test_to_jsonable_converts_long_doubles_without_recursing():
    # review: np.longdouble(1.5).item() is a longdouble again: RecursionError
    import json

    from mrslam.reports import to_jsonable

    assert to_jsonable(np.longdouble(1.5)) == 1.5 and type(to_jsonable(np.longdouble(1.5))) is float
    assert to_jsonable(np.array([np.longdouble(2.5), np.longdouble(np.inf)])) == [2.5, "inf"]
    assert to_jsonable(np.clongdouble(1 + 2j)) == str(1 + 2j) == to_jsonable(np.complex128(1 + 2j))
    assert to_jsonable(np.array([[1, 2]], dtype=np.uint8)) == [[1, 2]]
    assert to_jsonable({"a": np.int16(3), "b": np.bool_(True), "c": np.float16(0.5)}) == {"a": 3, "b": True, "c": 0.5}
    json.dumps(to_jsonable([np.longdouble(1.5), np.clongdouble(1j), np.float32(np.nan)]))


def test_a_report_copies_the_callers_arrays_before_freezing_them():
    # review: StepReport(..., timings={"t": a}) made the caller's array a read-only
    from mrslam.reports import GlobalMap, RegionalMap, StepReport

    a = np.array([1.0])
    report = StepReport(0, 0, 1, 0, MapKey(1, 0), MapKey(1, 0), (), (), (), 0, 0, 0.0, timings={"t": a})
    assert a.flags.writeable
    a[0] = 2.0  # the caller's own array: the report does not change
    assert report.timings["t"].tolist() == [1.0] and not report.timings["t"].flags.writeable
    b = np.array([3.0, 4.0])
    world = GlobalMap(poses={}, landmarks={7: b}, graph_of={})
    c = np.eye(3)
    region = RegionalMap("x", (), {}, {}, (), {"x": c}, 0.0)
    assert b.flags.writeable and c.flags.writeable
    assert not world.landmarks[7].flags.writeable and not region.covariances["x"].flags.writeable
