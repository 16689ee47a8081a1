"""Back end: tree alignment, χ² quantiles, factor records, the iSAM2 adapter, region selection."""

from __future__ import annotations

import doctest
import pickle

import gtsam
import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrslam.backend import alignment, chi2, factors, regions, se2, solver
from mrslam.backend.alignment import align_trees
from mrslam.backend.chi2 import chi2_cdf, chi2_quantile
from mrslam.backend.factors import PoseFactor, check_covariance
from mrslam.backend.regions import fundamental_cycles, region_nodes, select_region
from mrslam.backend.se2 import rot
from mrslam.backend.solver import IncrementalSolver, SolverSettings, as_xyt, batch_solve, pose2


@pytest.mark.parametrize("module", [alignment, chi2, factors, regions, se2, solver])
def test_doctests(module):
    assert doctest.testmod(module).failed == 0


@pytest.mark.parametrize(
    "p,dof,expected", [(0.99, 3, 11.344867), (0.95, 2, 5.991465), (0.999, 1, 10.827566), (0.5, 40, 39.335345)]
)
def test_chi2_quantile_known_values(p, dof, expected):
    assert chi2_quantile(p, dof) == pytest.approx(expected, abs=1e-5)


@given(st.floats(0.01, 0.999), st.integers(1, 30))
def test_chi2_quantile_inverts_cdf(p, dof):
    assert chi2_cdf(chi2_quantile(p, dof), dof) == pytest.approx(p, abs=1e-9)


def test_chi2_rejects_bad_arguments():
    with pytest.raises(ValueError, match="confidence"):
        chi2_quantile(1.0, 3)
    with pytest.raises(ValueError, match="dof"):
        chi2_quantile(0.9, 0)


poses = st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-3.1, 3.1))


@settings(max_examples=40, deadline=None)
@given(poses, st.integers(0, 2**31 - 1))
def test_alignment_recovers_known_transform(aTb, seed):
    rng = np.random.default_rng(seed)
    aTb = np.array(aTb)
    pb = rng.uniform(-20, 20, (8, 2))
    pa = se2.transform_points(aTb, pb)
    cov = np.tile(np.eye(2) * 0.01, (8, 1, 1))
    res = align_trees(pa, cov, pb, cov)
    err = res.pose - aTb
    err[2] = se2.wrap_angle(err[2])
    assert np.abs(err).max() < 1e-8
    assert res.chi2 < 1e-12


def test_alignment_covariance_scales_with_noise_and_matches_monte_carlo():
    rng = np.random.default_rng(1)
    aTb = np.array([3.0, -2.0, 1.2])
    pb = rng.uniform(-20, 20, (10, 2))
    pa = se2.transform_points(aTb, pb)
    cov = np.tile(np.eye(2) * 0.04, (10, 1, 1))
    base = align_trees(pa, cov, pb, cov).covariance
    assert np.allclose(align_trees(pa, 4 * cov, pb, 4 * cov).covariance, 4 * base)
    errs = []
    for _ in range(1000):
        res = align_trees(pa + rng.normal(0, 0.2, pa.shape), cov, pb + rng.normal(0, 0.2, pb.shape), cov)
        e = res.pose - aTb
        e[:2] = se2.rot(-aTb[2]) @ e[:2]  # right-tangent error, gtsam's convention
        errs.append(e)
    mc = np.cov(np.array(errs).T)
    assert np.allclose(np.diag(mc), np.diag(base), rtol=0.2)


def test_alignment_rejects_too_few_or_bad_points():
    cov = np.tile(np.eye(2), (1, 1, 1))
    with pytest.raises(ValueError, match="at least 2"):
        align_trees(np.zeros((1, 2)), cov, np.zeros((1, 2)), cov)
    two = np.tile(np.eye(2), (2, 1, 1))
    with pytest.raises(ValueError, match="non-finite"):
        align_trees(np.array([[0, 0], [np.nan, 1]]), two, np.zeros((2, 2)), two)


@pytest.mark.parametrize(
    "cov,match",
    [(np.ones((2, 2)), "shape"), (np.diag([1, 1, np.nan]), "non-finite"), (np.array([[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]), "symmetric"), (np.diag([1, -1, 1.0]), "positive definite")],
)
def test_check_covariance_says_what_is_wrong(cov, match):
    with pytest.raises(ValueError, match=match):
        check_covariance(cov, what="c")


def test_relative_covariance_matches_gtsam_marginals():
    # a chain with a loop: the relative covariance from the joint marginal equals the
    # marginal of b when a is the anchored root
    s = IncrementalSolver()
    prior = PoseFactor("prior", "a", None, np.zeros(3), np.diag([1e-6, 1e-6, 1e-8]))
    f1 = PoseFactor("branch", "a", "b", np.array([5.0, 0, 0.3]), np.diag([0.01, 0.02, 0.001]))
    s.update({0: prior, 1: f1}, {"a": gtsam.Pose2(), "b": gtsam.Pose2(5, 0, 0.3)})
    _, rel = s.relative("a", "b")
    assert np.allclose(rel, s.marginal_covariance("b"), atol=1e-5)
    assert np.allclose(rel, f1.covariance, atol=1e-5)


def test_solver_remove_and_batch_agree():
    s = IncrementalSolver()
    prior = PoseFactor("prior", 0, None, np.zeros(3), np.eye(3) * 1e-8)
    fs = {0: prior}
    vals = {0: gtsam.Pose2()}
    for i in range(1, 6):
        fs[i] = PoseFactor("branch", i - 1, i, np.array([1.0, 0.0, np.pi / 3]), np.eye(3) * 0.01)
        vals[i] = vals[i - 1].compose(gtsam.Pose2(1.05, 0.02, np.pi / 3 + 0.01))  # dead reckoning
    fs[6] = PoseFactor("fusion", 5, 0, np.array([1.0, 0.0, np.pi / 3]), np.eye(3) * 0.01)  # hexagon closes
    s.update(fs, vals)
    est, _ = batch_solve(fs.values(), vals)
    for k in vals:
        assert s.estimate(k).equals(est[k], 1e-3)
    s.update(remove=[6])
    assert 6 not in s.factors
    with pytest.raises(KeyError):
        s.update(remove=[6])


def test_removing_a_loop_that_bent_the_chain_re_solves_it():
    # mutant (a mutation run): no extra iterations after a removal; the loop of the test above agrees with
    # the chain, so nothing showed it. This loop disagrees: the chain must spring back to odometry
    s = IncrementalSolver()
    fs = {0: PoseFactor("prior", 0, None, np.zeros(3), np.eye(3) * 1e-8)}
    vals = {0: gtsam.Pose2()}
    for i in range(1, 6):
        fs[i] = PoseFactor("branch", i - 1, i, np.array([1.0, 0.0, np.pi / 3]), np.eye(3) * 0.01)
        vals[i] = vals[i - 1].compose(gtsam.Pose2(1.05, 0.02, np.pi / 3 + 0.01))
    fs[6] = PoseFactor("fusion", 5, 0, np.array([3.0, 1.0, 0.5]), np.eye(3) * 0.01)  # wrong, and strong
    s.update(fs, vals)
    s.update(remove=[6])
    est, _ = batch_solve([fs[i] for i in range(6)], vals)
    assert max(np.abs(s.estimate(k).localCoordinates(est[k])).max() for k in est) < 1e-6


def test_a_solver_copy_is_independent_of_the_original():
    # mutant: copy() shared the factor-slot table, so the original removed the wrong iSAM2 factor
    def chain():
        s = IncrementalSolver()
        s.update({0: PoseFactor("prior", 0, None, np.zeros(3), np.eye(3) * 1e-8)}, {0: gtsam.Pose2()})
        for i in range(1, 4):
            s.update({i: PoseFactor("branch", i - 1, i, np.array([1.0, 0, 0.2]), np.eye(3) * 0.01)},
                     {i: s.estimate(i - 1).compose(gtsam.Pose2(1, 0, 0.2))})
        return s

    loop = PoseFactor("loop", 3, 0, np.array([-2.0, 1.0, -0.6]), np.eye(3) * 0.01)
    extra = PoseFactor("loop", 3, 1, np.array([-1.0, 1.0, -0.4]), np.eye(3) * 0.01)
    s = chain()
    c = s.copy()
    s.update({8: loop})
    c.update({7: extra, 8: loop})  # the copy's factor 8 sits at another iSAM2 slot
    s.update(remove=[8])
    twin = chain()  # never copied
    twin.update({8: loop})
    twin.update(remove=[8])
    assert max(np.abs(s.estimate(k).localCoordinates(twin.estimate(k))).max() for k in twin.keys()) < 1e-9
    assert sorted(c.factors) == [0, 1, 2, 3, 7, 8]


def test_region_selection_uses_only_cycles_inside():
    g = nx.Graph()
    nx.add_path(g, range(10), kind="branch")
    g.add_edge(0, 3, kind="chord")  # short cycle 0-1-2-3
    g.add_edge(0, 9, kind="chord")  # long cycle through everything
    cycles = [(0, 1, 2, 3), tuple(range(10))]
    nodes = region_nodes(g, 1, hops=2)
    r = select_region(g, cycles, 1, nodes)
    assert r.cycles == ((0, 1, 2, 3),)
    assert (0, 3) in r.edges and all(9 not in e for e in r.edges)
    assert sorted(fundamental_cycles(g), key=len)[0] in {(3, 2, 1, 0), (0, 1, 2, 3)}


@st.composite
def sym2(draw):
    """Symmetric 2x2 matrices from eigenvalues over 40 orders of magnitude (some negative) and a rotation."""
    exps = st.floats(-20, 14)
    l1, l2 = 10.0 ** draw(exps), 10.0 ** draw(exps)
    if draw(st.booleans()) and draw(st.booleans()):
        l2 = -l2
    a = draw(st.floats(0, np.pi))
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    c = R @ np.diag([l1, l2]) @ R.T
    return 0.5 * (c + c.T)


@settings(max_examples=200, deadline=None)
@given(st.lists(sym2(), min_size=1, max_size=6))
def test_well_conditioned_agrees_with_check_conditioning(mats):
    stack = np.array(mats)
    expected = []
    for c in mats:
        try:
            factors.check_conditioning(c, (2, 2))
            expected.append(True)
        except ValueError:
            expected.append(False)
    assert factors.well_conditioned(stack).tolist() == expected


@pytest.mark.parametrize(
    "cov,match",
    [(np.diag([1.0, 1.0, 1e-16]), "smallest eigenvalue 1e-16"), (np.eye(3) * 1e-30, "smallest eigenvalue"),
     (np.diag([1e-6, 1e-6, 1e5]), "condition number 1e\\+11"), (np.eye(3) * 1e13, "largest eigenvalue"),
     (np.diag([1, -1, 1.0]), "positive definite")],
)
def test_check_conditioning_refuses_what_isam2_cannot_use(cov, match):
    with pytest.raises(ValueError, match=match):
        factors.check_conditioning(cov, what="c")
    factors.check_conditioning(np.diag([factors.MIN_VARIANCE, 1e-3, factors.MIN_VARIANCE * factors.MAX_CONDITION]))


def test_solver_copy_is_independent_and_behaves_like_the_original():
    def chain(s, start, stop):
        for i in range(start, stop):
            f = PoseFactor("branch", i - 1, i, np.array([1.0, 0.0, 0.2]), np.eye(3) * 0.01)
            s.update({i: f}, {i: s.estimate(i - 1).compose(gtsam.Pose2(1.02, 0.01, 0.21))})

    s = IncrementalSolver()
    s.update({0: PoseFactor("prior", 0, None, np.zeros(3), np.eye(3) * 1e-8)}, {0: gtsam.Pose2()})
    chain(s, 1, 6)
    c = s.copy()
    ref = s.copy()
    s.update({99: PoseFactor("loop", 5, 0, np.array([3.0, 3.0, 1.0]), np.eye(3) * 1e-4)})  # changes s only
    assert 99 not in c.factors and set(c.keys()) == set(ref.keys())
    assert not s.estimate(5).equals(c.estimate(5), 1e-3)
    chain(c, 6, 9)
    chain(ref, 6, 9)
    c.update({50: PoseFactor("loop", 8, 2, np.array([-5.0, 1.0, 0.0]), np.eye(3) * 0.05)})
    ref.update({50: PoseFactor("loop", 8, 2, np.array([-5.0, 1.0, 0.0]), np.eye(3) * 0.05)})
    for k in ref.keys():  # the copy and its twin agree bit for bit
        assert np.array_equal(as_xyt(c.estimate(k)), as_xyt(ref.estimate(k)))
        assert np.array_equal(c.marginal_covariance(k), ref.marginal_covariance(k))


@pytest.mark.parametrize(
    "kwargs,name",
    [({"hops": 1.5}, "hops"), ({"hops": True}, "hops"), ({"hops": "2"}, "hops"), ({"hops": -1}, "hops"),
     ({"radius": float("nan")}, "radius"), ({"radius": "5"}, "radius"), ({"radius": -0.5}, "radius"),
     ({"radius": float("inf")}, "radius"), ({"radius": False}, "radius"), ({"radius": 2**1100}, "radius")],
)
def test_region_nodes_refuses_bad_hops_and_radius(kwargs, name):
    with pytest.raises(ValueError, match=f"{name} must"):
        region_nodes(nx.path_graph(4), 1, distance=lambda u, v: abs(u - v), **kwargs)
    assert region_nodes(nx.path_graph(4), 1, hops=np.int64(1), radius=np.float64(0.5), distance=lambda u, v: abs(u - v)) == {1}


@pytest.mark.parametrize("w", [1e-9, 1e-7, 1e-4, 0.3])
def test_backend_expmap_has_no_cancellation_near_zero_rotation(w):
    # review: (1 - cos w) / w cancelled to 0 just above the 1e-10 cut (x = 0 for (0, 3, 1e-9), not -1.5e-9)
    from mrslam.datasets import se2 as data_se2

    got = se2.expmap(np.array([0.0, 3.0, w]))
    np.testing.assert_allclose(got, data_se2.expmap([0.0, 3.0, w]), rtol=1e-12, atol=0)
    assert got[0] == pytest.approx(-3.0 * w / 2.0, rel=1e-6 if w < 1e-3 else 1e-1)


def test_region_nodes_and_edges_come_in_map_key_order():
    # a user's report: RegionalMap.nodes read r1:1, r1:13, r1:16, r1:2 (sorted as text)
    from mrslam.keys import MapKey

    keys = [MapKey(1, i) for i in (0, 2, 13, 1)] + [MapKey(2, 0)]
    g = nx.path_graph(keys)
    nx.set_edge_attributes(g, "branch", "kind")
    r = select_region(g, [], MapKey(1, 2), set(keys))
    assert [str(k) for k in r.nodes] == ["r1:0", "r1:1", "r1:2", "r1:13", "r2:0"]
    assert r.edges == tuple(sorted(r.edges))
    # keys of no common order keep a stable order (by repr), as before
    g = nx.path_graph([1, "a", (2, 3)])
    nx.set_edge_attributes(g, "branch", "kind")
    assert select_region(g, [], 1, {1, "a", (2, 3)}).nodes == ("a", (2, 3), 1)


def test_region_radius_includes_the_nodes_exactly_at_it():
    # mutant (a mutation run): `<=` became `<`; only a CLI test of radius 0 noticed
    g = nx.path_graph(6)
    dist = lambda u, v: float(abs(u - v))  # noqa: E731
    assert region_nodes(g, 2, radius=1.0, distance=dist) == {1, 2, 3}
    assert region_nodes(g, 2, radius=0.999, distance=dist) == {2}
    assert region_nodes(g, 2, hops=2, radius=1.0, distance=dist) == {1, 2, 3}


# -- input checks: a refused call says what and where, and changes nothing ----------------------------

_COV = np.diag([0.01, 0.01, 0.001])


@pytest.mark.parametrize(
    "kwargs,error,match",
    [({"relinearize_skip": 0}, ValueError, "relinearize_skip must be in \\[1, "),  # was SIGFPE at the first update
     ({"relinearize_skip": -1}, ValueError, "relinearize_skip"), ({"relinearize_skip": 2**31}, ValueError, "relinearize_skip must be .*C int"),
     ({"relinearize_skip": 1.5}, TypeError, "relinearize_skip must be an integer"),
     ({"relinearize_skip": True}, TypeError, "relinearize_skip"),
     ({"relinearize_threshold": float("nan")}, ValueError, "relinearize_threshold must be a finite"),
     ({"relinearize_threshold": -1}, ValueError, "relinearize_threshold must be >= 0"),
     ({"relinearize_threshold": float("inf")}, ValueError, "relinearize_threshold"),
     ({"relinearize_threshold": "0.1"}, TypeError, "relinearize_threshold"),
     ({"extra_iterations": -2}, ValueError, "extra_iterations must be >= 0"),
     ({"extra_iterations": 2.7}, TypeError, "extra_iterations must be an integer"),
     ({"extra_iterations": True}, TypeError, "extra_iterations"),
     ({"factorization": "QR"}, ValueError, "factorization must be one of \\['auto', 'cholesky', 'qr'\\], got 'QR'"),
     ({"factorization": None}, TypeError, "factorization must be one of .*, got None")],
)
def test_solver_refuses_bad_settings(kwargs, error, match):
    with pytest.raises(error, match=f"IncrementalSolver: {match}"):
        IncrementalSolver(**kwargs)


@pytest.mark.parametrize("name,value", [("relinearize_skip", v) for v in (0, 1, 7, 2**31 - 1, 2**31, -3, 1.0)]
                         + [("relinearize_threshold", v) for v in (0, 0.0, 0.5, 100, -1e-9, float("nan"), True)])
def test_solver_settings_follow_the_managers_rules(name, value):
    # one range for the two ways in: MapManager's [solver] settings and IncrementalSolver's arguments
    from types import SimpleNamespace

    from mrslam.config import read_setting
    from mrslam.errors import ConfigError

    try:
        read_setting(SimpleNamespace(**{name: value}), "solver", name)
        config_ok = True
    except ConfigError:
        config_ok = False
    try:
        IncrementalSolver(**{name: value})
        solver_ok = True
    except (TypeError, ValueError):
        solver_ok = False
    assert solver_ok == config_ok


def _solver_state(s):
    """Everything a refused update must leave alone, the iSAM2 inside included."""
    fs = {i: (f.kind, f.keys, f.measured.tolist(), f.covariance.tolist()) for i, f in s.factors.items()}
    return (s.keys(), fs, dict(s._slot), {k: as_xyt(p).tolist() for k, p in s.estimates().items()},
            s._isam.getFactorsUnsafe().size(), s._isam.getLinearizationPoint().size(), getattr(s, "_failure", None))


def _two_pose_solver(factorization="auto"):
    s = IncrementalSolver(factorization=factorization)
    s.update({0: PoseFactor("prior", "a", None, np.zeros(3), np.eye(3) * 1e-6),
              1: PoseFactor("branch", "a", "b", np.array([1.0, 0, 0]), np.eye(3) * 0.01)},
             {"a": gtsam.Pose2(), "b": gtsam.Pose2(0.9, 0, 0)})
    return s


def _step(a, b, cov=np.eye(3) * 0.01, z=(1.0, 0, 0), kind="branch"):
    return PoseFactor(kind, a, b, np.array(z, float), cov)


@pytest.mark.parametrize(
    "bad,error,match",
    [  # a factor that cannot be built (iSAM2 took these, threw, and every later update failed)
     (lambda s: s.update({2: _step("b", "c", z=(np.nan, 0, 0))}, {"c": gtsam.Pose2(2, 0, 0)}), ValueError, "measured is not finite"),
     (lambda s: s.update({2: _step("b", "c", np.zeros((3, 3)))}, {"c": gtsam.Pose2(2, 0, 0)}), ValueError, "not positive definite"),
     (lambda s: s.update({2: _step("b", "c", np.diag([1, np.inf, 1]))}, {"c": gtsam.Pose2(2, 0, 0)}), ValueError, "non-finite"),
     (lambda s: s.update({2: _step("b", "c", np.diag([1, 1, 1e-16]))}, {"c": gtsam.Pose2(2, 0, 0)}), ValueError, "ill-conditioned"),
     (lambda s: s.update({2: _step("b", "b")}), ValueError, "two different keys"),
     (lambda s: s.update({2: _step("b", "c", kind="odometry")}, {"c": gtsam.Pose2()}), ValueError, "kind must be one of"),
     # an update the solver refuses before touching iSAM2 or its tables
     (lambda s: s.update({2: _step("b", "c")}, {"c": np.array([2.0, 0, 0])}), TypeError, "initial value of key 'c' must be a gtsam.Pose2"),
     (lambda s: s.update({2: _step("b", "c")}, {"c": gtsam.Pose2(np.inf, 0, 0)}), ValueError, "initial value of key 'c' is not finite"),
     (lambda s: s.update(remove=[1, 1]), ValueError, "factor id 1 is twice in remove"),
     (lambda s: s.update(remove=[1]), ValueError, "key 'b' would be left without any factor"),
     (lambda s: s.update({2: _step("b", "a")}, remove=[0]), ValueError, "no chain of factors to a prior \\(removing factors \\[0\\]\\)"),
     (lambda s: s.update({2: _step("c", "d")}, {"c": gtsam.Pose2(), "d": gtsam.Pose2()}), ValueError, "key 'c' would have no chain"),
     (lambda s: s.update({2: _step("b", "c")}, {"c": gtsam.Pose2(), "z": gtsam.Pose2()}), ValueError, "keys no new factor uses: \\['z'\\]"),
     (lambda s: s.update({2: _step("b", "c")}), KeyError, "factor 2 \\(branch\\) uses keys neither in the solver nor in initial: \\['c'\\]"),
     (lambda s: s.update({2: _step("a", "b")}, {"b": gtsam.Pose2()}), ValueError, "key 'b', which is already in the solver"),
     (lambda s: s.update({1: _step("b", "c")}, {"c": gtsam.Pose2()}), ValueError, "factor id 1 already in the solver"),
     (lambda s: s.update(remove=[9]), KeyError, "factor id 9 not in the solver"),
     (lambda s: s.update({2: "branch"}), TypeError, "factor 2 must be a PoseFactor"),
     (lambda s: s.update({2: _step("b", "c")}, {"c": gtsam.Pose2(2, 0, 0)}, iterate="yes"), TypeError, "iterate")],
)
def test_a_refused_update_leaves_the_solver_as_it_was(bad, error, match):
    # review: gtsam threw after iSAM2 had taken the new factor and value (or update raised after
    # _slot/_factors had changed): the solver refused every later update
    s = _two_pose_solver()
    before = _solver_state(s)
    with pytest.raises(error, match=match):
        bad(s)
    assert _solver_state(s) == before
    nxt = {7: _step("a", "c", z=(2.0, 0, 0)), 8: _step("b", "c", cov=np.eye(3) * 0.02)}
    s.update(nxt, {"c": gtsam.Pose2(1.9, 0.1, 0)})
    twin = _two_pose_solver()
    twin.update(nxt, {"c": gtsam.Pose2(1.9, 0.1, 0)})
    assert _solver_state(s) == _solver_state(twin)
    assert np.array_equal(s.marginal_covariance("c"), twin.marginal_covariance("c"))


class _FailingISAM2:
    """An iSAM2 that takes the update, then throws as gtsam does on an indeterminate system."""

    def __init__(self, isam):
        self.isam = isam

    def update(self, *args):
        self.isam.update(*args)
        raise RuntimeError("\nIndeterminate linear system detected while working near variable\n2 (Symbol: 2).\n\n"
                           "Thrown when a linear system is ill-posed. ...")


def test_an_isam2_failure_says_so_and_the_solver_refuses_to_go_on():
    s = _two_pose_solver("cholesky")  # "auto" would rebuild itself with QR (next tests)
    undo = s.copy()
    estimates = {k: as_xyt(p).tolist() for k, p in s.estimates().items()}
    s._isam = _FailingISAM2(s._isam)
    with pytest.raises(RuntimeError) as info:
        s.update({2: _step("b", "c")}, {"c": gtsam.Pose2(2, 0, 0)})
    assert type(info.value) is RuntimeError  # what the manager treats as gtsam's failure
    msg = str(info.value)
    assert "near variable 2 (Symbol: 2), key 'c'" in msg and "unusable" in msg and "copy()" in msg, msg
    assert "\n" not in msg and "Thrown when" not in msg
    assert s.keys() == ["a", "b"] and sorted(s.factors) == [0, 1]  # its tables: from before the update
    assert {k: as_xyt(p).tolist() for k, p in s.estimates().items()} == estimates
    for call in (lambda: s.update({3: _step("a", "d")}, {"d": gtsam.Pose2()}), s.copy, lambda: s.marginal_covariance("a")):
        with pytest.raises(RuntimeError, match="unusable since an update failed inside iSAM2 \\(Indeterminate"):
            call()
    undo.update({2: _step("b", "c")}, {"c": gtsam.Pose2(2, 0, 0)})  # the copy taken before is the undo
    assert undo.estimate("c").x() == pytest.approx(2.0)


def test_a_valid_update_gtsam_cannot_solve_leaves_an_unusable_solver_that_says_so():
    # a covariance check_conditioning accepts, far from the root prior's scale: iSAM2 with
    # Cholesky finds the next system indeterminate (not predictable from one factor)
    cov = np.diag([1e11, 1e11, 1e11])
    if not factors.well_conditioned(cov):
        pytest.skip("the variance bounds now refuse this covariance")
    s = IncrementalSolver(factorization="cholesky")
    s.update({0: PoseFactor("prior", "a", None, np.zeros(3), np.eye(3) * 1e-6)}, {"a": gtsam.Pose2()})
    s.update({1: _step("a", "b", cov)}, {"b": gtsam.Pose2(1, 0, 0)})
    undo = s.copy()
    with pytest.raises(RuntimeError, match="Indeterminate linear system .* key 'b'; .* unusable"):
        s.update({2: _step("b", "c")}, {"c": gtsam.Pose2(2, 0, 0)})
    with pytest.raises(RuntimeError, match="unusable"):
        s.update({3: _step("a", "d")}, {"d": gtsam.Pose2()})
    assert sorted(undo.keys()) == ["a", "b"]


@pytest.mark.parametrize("factorization", ["auto", "qr"])
def test_where_cholesky_fails_qr_solves_and_auto_switches_to_it(factorization):
    # the update of the test above: under Cholesky the solver was unusable, and in the manager
    # such a to_next covariance made the robot's next map unsolvable at every try (40 % of random
    # accepted covariances did, scripts/study_covariance_bounds.py)

    s = IncrementalSolver(factorization=factorization)
    s.update({0: PoseFactor("prior", "a", None, np.zeros(3), np.eye(3) * 1e-6)}, {"a": gtsam.Pose2()})
    s.update({1: _step("a", "b", np.diag([1e11, 1e11, 1e11]))}, {"b": gtsam.Pose2(1, 0, 0)})
    assert s.factorization == ("qr" if factorization == "qr" else "cholesky")
    s.update({2: _step("b", "c")}, {"c": gtsam.Pose2(2.1, 0.1, 0)})
    assert s.factorization == "qr" and s.keys() == ["a", "b", "c"] and sorted(s.factors) == [0, 1, 2]
    s.update({3: _step("c", "d")}, {"d": gtsam.Pose2(3, 0, 0)})  # it goes on, with QR
    s.update({4: _step("a", "d", z=(3.5, 0, 0), kind="loop")})  # a loop closure: extra iterations
    batch, _ = batch_solve(s.factors.values(), s.estimates())
    for k in "abcd":
        assert np.allclose(as_xyt(s.estimate(k)), as_xyt(batch[k]), atol=1e-6), k
    assert s.estimate("d").x() == pytest.approx(3.5, abs=1e-3)  # the loop's measurement wins over b's
    assert np.all(np.linalg.eigvalsh(s.marginal_covariance("c")) > 0)
    assert s.copy().factorization == "qr" and s.copy()._isam.params().getFactorization() == "QR"
    twin = pickle.loads(pickle.dumps(s))
    assert twin.factorization == "qr" and twin._settings == s._settings
    assert twin._isam.params().getFactorization() == "QR"  # the iSAM2 itself, not only the flag
    assert np.allclose(twin.marginal_covariance("c"), s.marginal_covariance("c"), rtol=1e-6)


def test_auto_rebuilds_with_qr_after_a_cholesky_failure_half_way_through_an_update():
    s = _two_pose_solver()
    s._isam = _FailingISAM2(s._isam)  # Cholesky takes part of the update, then throws
    s.update({2: _step("b", "c")}, {"c": gtsam.Pose2(2.2, 0, 0)})
    assert s.factorization == "qr" and s.keys() == ["a", "b", "c"] and sorted(s.factors) == [0, 1, 2]
    assert s.estimate("c").x() == pytest.approx(2.0)
    reference = _two_pose_solver("qr")
    reference.update({2: _step("b", "c")}, {"c": gtsam.Pose2(2.2, 0, 0)})
    for k in "abc":
        assert np.allclose(as_xyt(s.estimate(k)), as_xyt(reference.estimate(k)), atol=1e-9)
    s.update({3: _step("a", "c", z=(2.0, 0, 0), kind="loop")}, remove=[2])  # it goes on, with QR
    assert sorted(s.factors) == [0, 1, 3] and s.estimate("c").x() == pytest.approx(2.0)


def test_the_qr_rebuild_keeps_every_key_its_number():
    # gtsam's "variable n" is named from the failed update's numbering: the rebuilt solver must
    # number the keys the same way, whatever order its estimates happen to be kept in
    s = _two_pose_solver()
    s._estimate = dict(reversed(list(s._estimate.items())))
    s._isam = _FailingISAM2(s._isam)
    s.update({2: _step("b", "c")}, {"c": gtsam.Pose2(2.2, 0, 0)})
    assert s.factorization == "qr" and s._index == {"a": 0, "b": 1, "c": 2}


def test_settings_read_back_by_name_and_pickle_as_a_plain_tuple():
    s = IncrementalSolver(0.2, 4, 0, factorization="qr")
    assert s.settings == SolverSettings(0.2, 4, 0, "qr") and s.settings.relinearize_skip == 4
    assert s.copy().settings == s.settings
    data = pickle.dumps(s)
    assert b"SolverSettings" not in data  # the pickle's format is the same as before the named tuple
    twin = pickle.loads(data)
    assert isinstance(twin.settings, SolverSettings) and twin.settings == s.settings
    with pytest.raises(AttributeError):
        s.settings.factorization = "auto"  # type: ignore[misc]


def test_a_solver_pickled_before_factorization_existed_loads_as_auto():
    # review: such a pickle's _rebuilt_solver call had three settings and no qr flag: a TypeError
    prior = PoseFactor("prior", "a", None, np.zeros(3), np.eye(3) * 1e-6)
    s = solver._rebuilt_solver((0.05, 2, 1), {0: prior}, {"a": gtsam.Pose2(0.1, 0, 0)}, {"a": gtsam.Pose2()})
    assert s._settings == (0.05, 2, 1, "auto") and s.factorization == "cholesky"
    assert s.estimate("a").x() == 0.1 and sorted(s.factors) == [0]


class _FailingIteration:
    """An iSAM2 that takes an update with factors, then throws at the first extra iteration,
    naming gtsam's ``variable``."""

    def __init__(self, isam, variable=1):
        self.isam, self.variable = isam, variable

    def update(self, *args):
        if not args:
            v = self.variable
            raise RuntimeError(f"Indeterminate linear system detected while working near variable {v} (Symbol: {v}).")
        return self.isam.update(*args)


@pytest.mark.parametrize("factorization", ["cholesky", "auto"])
def test_a_failure_at_an_extra_iteration_leaves_the_tables_from_before_the_update(factorization, monkeypatch):
    # review: a failure after iSAM2 took the update (at its extra iterations) left keys and factors of
    # the new state next to the old estimates: keys() had 'd' and estimate('d') was a KeyError
    s = _two_pose_solver(factorization)
    s.update({2: _step("b", "c")}, {"c": gtsam.Pose2(2, 0, 0)})
    before = (s.keys(), dict(s.factors), dict(s._slot), s.estimates())
    s._isam = _FailingIteration(s._isam)
    built = solver._new_isam
    monkeypatch.setattr(solver, "_new_isam", lambda *args: _FailingIteration(built(*args)))  # QR fails too
    with pytest.raises(RuntimeError, match="unusable"):
        s.update({3: _step("a", "d", z=(2.0, 0, 0), kind="loop"), 4: _step("c", "d", z=(0.0, 0, 0))},
                 {"d": gtsam.Pose2(2, 0, 0)}, remove=[2])
    assert (s.keys(), dict(s.factors), dict(s._slot), s.estimates()) == before


def test_when_qr_fails_too_the_solver_says_both_and_refuses_to_go_on(monkeypatch):
    s = _two_pose_solver()
    s._isam = _FailingISAM2(s._isam)
    built = solver._new_isam
    monkeypatch.setattr(solver, "_new_isam", lambda *args: _FailingISAM2(built(*args)))
    with pytest.raises(RuntimeError) as info:
        s.update({2: _step("b", "c")}, {"c": gtsam.Pose2(2, 0, 0)})
    msg = str(info.value)
    assert msg.startswith("IncrementalSolver.update: iSAM2 failed with Cholesky, then with QR after a rebuild: "
                          "Indeterminate linear system detected while working near variable 2 (Symbol: 2), key 'c';"), msg
    assert "unusable" in msg and s.keys() == ["a", "b"] and sorted(s.factors) == [0, 1]
    with pytest.raises(RuntimeError, match="unusable since an update failed"):
        s.copy()


@pytest.mark.parametrize(
    "args,error,match",
    [(("loop", "a", "b", np.array([np.nan, 0, 0]), _COV), ValueError, "PoseFactor\\('loop', 'a', 'b'\\): measured is not finite"),
     (("loop", "a", "b", np.array([np.inf, 0, 0]), _COV), ValueError, "measured is not finite"),
     (("loop", "a", "b", np.zeros(2), _COV), ValueError, "measured has shape \\(2,\\), expected \\(3,\\)"),
     (("loop", "a", "b", ["1", "2", "3"], _COV), TypeError, "measured must be an array \\(3,\\) of real numbers"),
     (("loop", "a", "b", np.array([1j, 0, 0]), _COV), TypeError, "measured must be an array"),
     # a bool among numbers (numpy reads [True, 0, 0] as ints): the twin of the manager's and Dataset's check
     (("loop", "a", "b", [True, 0.0, 0.0], _COV), TypeError, "measured must be an array \\(3,\\) of real numbers"),
     (("loop", "a", "b", np.zeros(3), [[True, 0, 0], [0, 1, 0], [0, 0, 1]]), TypeError, "covariance must be an array"),
     (("loop", "a", "b", gtsam.Pose2(), _COV), TypeError, "measured must be an array"),
     (("loop", "a", "b", np.zeros(3), np.eye(2)), ValueError, "covariance has shape \\(2, 2\\)"),
     (("loop", "a", "b", np.zeros(3), np.full((3, 3), True)), TypeError, "covariance must be an array"),
     (("loop", "a", "b", np.zeros(3), [[1, 0], [0, 1, 2], [0]]), TypeError, "covariance must be an array"),
     (("loop", "a", "b", np.zeros(3), np.diag([1.0, np.inf, 1.0])), ValueError, "'b'\\): covariance has non-finite entries"),
     (("loop", "a", "b", np.zeros(3), np.zeros((3, 3))), ValueError, "covariance is not positive definite"),
     (("loop", "a", "b", np.zeros(3), np.diag([1.0, 1.0, 1e-16])), ValueError, "covariance is ill-conditioned"),
     (("loop", "a", "b", np.zeros(3), np.eye(3) * 1e13), ValueError, "covariance is implausibly large"),
     (("loop", "a", "b", np.zeros(3), np.triu(np.ones((3, 3))) + np.eye(3)), ValueError, "covariance is not symmetric"),
     (("prior", "a", None, np.zeros(3), -np.eye(3)), ValueError, "PoseFactor\\('prior', 'a', None\\): covariance is not positive definite"),
     (("loop", "a", "a", np.zeros(3), _COV), ValueError, "must join two different keys"),
     (("loop", "a", None, np.zeros(3), _COV), ValueError, "a loop factor needs a second key b"),
     (("prior", "a", "b", np.zeros(3), _COV), ValueError, "a prior has no second key"),
     (("odometry", "a", "b", np.zeros(3), _COV), ValueError, "kind must be one of 'branch', 'fusion', 'loop', 'prior', got 'odometry'"),
     (([], "a", "b", np.zeros(3), _COV), ValueError, "kind must be one of"),
     (("loop", None, "b", np.zeros(3), _COV), ValueError, "a must be a map key"),
     (("loop", ["a"], "b", np.zeros(3), _COV), TypeError, "a must be a hashable map key"),
     (("loop", "a", {"b": 1}, np.zeros(3), _COV), TypeError, "b must be a hashable map key")],
)
def test_a_pose_factor_cannot_be_built_from_bad_input(args, error, match):
    with pytest.raises(error, match=match):
        PoseFactor(*args)


def test_a_pose_factor_takes_real_arrays_of_any_numeric_type_and_a_tight_prior():
    f = PoseFactor("loop", "a", "b", [1, 2, 3], np.eye(3, dtype=np.float32))
    assert f.measured.dtype == f.covariance.dtype == np.float64 and f.measured.tolist() == [1.0, 2.0, 3.0]
    # iSAM2 takes a prior far tighter (and worse conditioned) than a between factor may be: the
    # manager's root prior sigmas go down to 1e-9 (ROOT_PRIOR_SIGMA_RANGE)
    PoseFactor("prior", "a", None, np.zeros(3), np.diag([1e-18, 100.0, 100.0]))
    with pytest.raises(ValueError, match="ill-conditioned"):
        PoseFactor("loop", "a", "b", np.zeros(3), np.diag([1e-18, 100.0, 100.0]))


@st.composite
def cov3(draw):
    """3x3 matrices around the bounds: eigenvalues over 40 orders of magnitude, 0 to 12 apart (some
    0 or negative), a rotation, an asymmetric perturbation near the 1e-9 tolerance, sometimes a
    non-finite entry."""
    e0 = draw(st.floats(-18, 16))
    lam = [10.0 ** (e0 + draw(st.floats(0, 12))) for _ in range(3)]
    if draw(st.integers(0, 5)) == 0:
        lam[draw(st.integers(0, 2))] *= draw(st.sampled_from([0.0, -1.0]))
    q, _ = np.linalg.qr(np.array(draw(st.lists(st.floats(-1, 1), min_size=9, max_size=9))).reshape(3, 3) + np.eye(3) * 2)
    c = q @ np.diag(lam) @ q.T
    c = 0.5 * (c + c.T)
    i, j = draw(st.sampled_from([(0, 1), (0, 2), (1, 2)]))
    c[i, j] += draw(st.sampled_from([0.0, 0.4e-9, 0.6e-9, 1.0e-9, 1.1e-9, 1e-6])) * abs(c[j, i]) * draw(st.sampled_from([1, -1]))
    if draw(st.integers(0, 20)) == 0:
        c[draw(st.integers(0, 2)), draw(st.integers(0, 2))] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    return c


def _accepts(check, c, *args):
    try:
        check(c, *args)
        return True
    except ValueError:
        return False


_EDGE3 = [np.diag([factors.MIN_VARIANCE, 1e-3, factors.MIN_VARIANCE * factors.MAX_CONDITION]),
          np.diag([factors.MIN_VARIANCE * 0.999, 1.0, 1.0]), np.eye(3) * factors.MAX_VARIANCE,
          np.eye(3) * factors.MAX_VARIANCE * 1.001, np.diag([1.0, 1.0, 1.0 / factors.MAX_CONDITION]),
          np.array([[1, 1 - 1e-9, 0], [1, 1, 0], [0, 0, 1.0]]), np.array([[1, 1, 0], [1, 1, 0], [0, 0, 1.0]]),
          np.eye(3) * 1e-300, np.eye(3) * 1e300, np.eye(3) * 5e-324, np.full((3, 3), 1e308), np.eye(3)]


@settings(max_examples=400, deadline=None)
@given(cov3())
def test_a_pose_factor_accepts_exactly_what_check_conditioning_accepts(c):
    # PoseFactor judges its covariance as check_conditioning does (check_covariance and
    # MIN_PRIOR_VARIANCE, for a prior): it must accept exactly what they accept
    def prior_ok(m):
        return _accepts(check_covariance, m) and np.linalg.eigvalsh(0.5 * m + 0.5 * m.T)[0] >= factors.MIN_PRIOR_VARIANCE

    for m in [c, *_EDGE3, np.eye(3) * factors.MIN_PRIOR_VARIANCE, np.eye(3) * factors.MIN_PRIOR_VARIANCE * 0.999]:
        assert _accepts(lambda m: PoseFactor("loop", 1, 2, np.zeros(3), m), m) == _accepts(factors.check_conditioning, m)
        assert _accepts(lambda m: PoseFactor("prior", 1, None, np.zeros(3), m), m) == prior_ok(m)


def test_a_pose_factor_stays_read_only_through_pickle_and_copies():
    # review: pickle.loads(pickle.dumps(f)).measured.flags.writeable was True
    import copy
    import dataclasses
    import pickle

    f = PoseFactor("loop", "a", "b", np.array([1.0, 2.0, 3.0]), _COV)
    for twin in (pickle.loads(pickle.dumps(f)), copy.deepcopy(f), copy.copy(f)):
        assert (twin.kind, twin.a, twin.b) == ("loop", "a", "b")
        for name in ("measured", "covariance"):
            assert np.array_equal(getattr(twin, name), getattr(f, name))
            assert not getattr(twin, name).flags.writeable, name
            with pytest.raises(ValueError):
                getattr(twin, name)[0] = 0.0
    assert not dataclasses.replace(f, measured=[0, 0, 0]).measured.flags.writeable



def test_a_prior_tighter_than_qr_solves_is_refused():
    """helper-73's report: a prior of covariance 1e-100 times the identity passed check_covariance, and with
    QR ("auto" turns to it after any Cholesky failure) the estimates came out metres off
    with no error; QR is exact down to about 1e-48."""
    from mrslam.backend.factors import MIN_PRIOR_VARIANCE

    for tight in (1e-100, 1e-41):
        with pytest.raises(ValueError, match=r"covariance of a prior has smallest eigenvalue .* < 1e-40"):
            PoseFactor("prior", "a", None, np.array([1.0, 2.0, 0.5]), np.eye(3) * tight)
    prior = PoseFactor("prior", "a", None, np.array([1.0, 2.0, 0.5]), np.eye(3) * MIN_PRIOR_VARIANCE)
    step = PoseFactor("branch", "a", "b", np.array([1.0, 0.0, 0.0]), np.eye(3) * 0.01)
    s = IncrementalSolver(factorization="qr")
    s.update({0: prior, 1: step}, {"a": gtsam.Pose2(), "b": gtsam.Pose2(0.9, 0.0, 0.0)}, iterate=True)
    exact = gtsam.Pose2(1.0, 2.0, 0.5).compose(gtsam.Pose2(1.0, 0.0, 0.0))
    assert np.abs(gtsam.Pose2.Logmap(exact.between(s.estimate("b")))).max() < 1e-9


def test_batch_solve_retries_with_qr_where_cholesky_does_not_converge():
    """helper-73's report: with these (accepted) covariances Cholesky's steps fail, LM ran its
    100 iterations and returned a chain 6 cm and 0.05 rad off, with no error; iSAM2 under
    "auto" solves it. The factors agree exactly: the optimum is the composed chain."""
    prior = PoseFactor("prior", 0, None, np.zeros(3), np.diag([1e-6, 1e-6, 1e-8]))
    cov = np.diag([1e-10, 1e-10, 1e-2])
    factors = [prior] + [PoseFactor("branch", i - 1, i, np.array([1.0, 0.0, 0.3]), cov) for i in (1, 2, 3)]
    initial = {0: gtsam.Pose2(), **{i: gtsam.Pose2(0.9 * i, 0.3 * i, 0.3 * i + 0.1) for i in (1, 2, 3)}}
    poses, _ = batch_solve(factors, initial)
    chain = gtsam.Pose2()
    for i in (1, 2, 3):
        chain = chain.compose(gtsam.Pose2(1.0, 0.0, 0.3))
        assert np.abs(gtsam.Pose2.Logmap(chain.between(poses[i]))).max() < 1e-6, (i, poses[i])

@pytest.mark.parametrize(
    "fs,initial,error,match",
    [(lambda: [_step("a", "b")], {"a": gtsam.Pose2()}, KeyError, "batch_solve: factors\\[1\\] \\(branch\\) uses keys without an initial value: \\['b'\\]"),
     (lambda: [_step("a", "b")], {"a": gtsam.Pose2(), "b": gtsam.Pose2(), "z": gtsam.Pose2()}, ValueError, "keys no factor uses: \\['z'\\]"),
     (lambda: [_step("a", "b"), _step("c", "d")], {k: gtsam.Pose2() for k in "abcd"}, ValueError, "key 'c' has no chain of factors to a prior"),
     (lambda: [_step("a", "b")], {"a": gtsam.Pose2(), "b": (1.0, 0, 0)}, TypeError, "initial value of key 'b' must be a gtsam.Pose2"),
     (lambda: [_step("a", "b")], {"a": gtsam.Pose2(), "b": gtsam.Pose2(0, np.nan, 0)}, ValueError, "initial value of key 'b' is not finite"),
     (lambda: [_step("a", "b"), "prior"], {"a": gtsam.Pose2(), "b": gtsam.Pose2()}, TypeError, "factors\\[2\\] must be a PoseFactor"),
     (lambda: [_step("a", "b", z=(np.nan, 0, 0))], {"a": gtsam.Pose2(), "b": gtsam.Pose2()}, ValueError, "measured is not finite")],
)
def test_batch_solve_refuses_bad_input(fs, initial, error, match):
    # review: a NaN measurement returned the initial guess; a missing initial value was a bare KeyError: 'b'
    prior = PoseFactor("prior", "a", None, np.zeros(3), np.eye(3) * 1e-6)
    with pytest.raises(error, match=match):
        batch_solve([prior, *fs()], initial)


def test_well_conditioned_takes_stacks_and_one_matrix():
    # review: one (2, 2) matrix gave two verdicts (its rows as a stack); an empty stack raised a reshape error
    one = factors.well_conditioned(np.eye(2))
    assert one.shape == () and bool(one) is True
    assert factors.well_conditioned(-np.eye(3)).shape == () and not factors.well_conditioned(-np.eye(3))
    assert factors.well_conditioned(np.zeros((0, 2, 2))).shape == (0,)
    assert factors.well_conditioned([np.eye(2), np.eye(2)]).tolist() == [True, True]
    for shape in [(2, 3), (3,), (4, 2, 3), (1, 1, 2, 2), (0, 0), ()]:
        with pytest.raises(ValueError, match="well_conditioned: expected a stack \\(k, n, n\\)"):
            factors.well_conditioned(np.ones(shape))


def test_well_conditioned_agrees_with_check_conditioning_on_nearly_symmetric_matrices():
    # review: c passed the symmetry tolerance; Cholesky of its lower triangle (singular) refused it
    # while the eigenvalues of its symmetric part accepted it
    c = np.array([[1.0, 1.0 - 1e-9], [1.0, 1.0]])  # symmetric part: eigenvalues 5e-10 and 2
    assert factors.well_conditioned(c[None]).tolist() == [True]
    assert _accepts(factors.check_conditioning, c, (2, 2)) and _accepts(check_covariance, c, (2, 2))
    factors.check_conditioning(np.kron(np.eye(2), c)[:3, :3])  # the same in a factor's 3x3
    PoseFactor("loop", 1, 2, np.zeros(3), np.kron(np.eye(2), c)[:3, :3])


@settings(max_examples=300, deadline=None)
@given(st.lists(cov3(), min_size=1, max_size=5))
def test_well_conditioned_agrees_with_check_conditioning_on_any_matrix(mats):
    for stack in (np.array(mats), np.array(_EDGE3), np.array(mats)[:, :2, :2], np.array(_EDGE3)[:, 1:, 1:]):
        n = stack.shape[-1]
        expected = [_accepts(factors.check_conditioning, m, (n, n)) for m in stack]
        assert factors.well_conditioned(stack).tolist() == expected
        assert [bool(factors.well_conditioned(m)) for m in stack] == expected
        # accepted by check_conditioning: accepted by check_covariance too (Cholesky of the same matrix)
        assert all(_accepts(check_covariance, m, (n, n)) for m, ok in zip(stack, expected) if ok)


def test_select_region_refuses_a_cycle_that_is_not_in_the_graph():
    # regression: an empty cycle was an IndexError, and a cycle over non-adjacent nodes was used as it came
    g = nx.cycle_graph(4)
    nx.set_edge_attributes(g, "branch", "kind")
    g[3][0]["kind"] = "chord"
    for bad, why in [((), "has 0 node"), ((0, 1), "has 2 node"), ((0, 1, 3, 2), "no edge 1–3")]:
        with pytest.raises(ValueError, match=f"^select_region: cycle .* {why}"):
            select_region(g, [(0, 1, 2, 3), bad], 0, {0, 1, 2, 3})
    # a cycle outside the region nodes is not read at all
    assert select_region(g, [(0, 1, 2, 3), (7, 8)], 0, {0, 1, 2, 3}).cycles == ((0, 1, 2, 3),)


def test_fundamental_cycles_refuses_branches_that_span_no_tree():
    # regression: a chord between two trees of branches was networkx's NetworkXNoPath
    g = nx.Graph()
    g.add_edge(0, 1, kind="branch")
    g.add_edge(2, 3, kind="branch")
    g.add_edge(1, 2, kind="chord")
    with pytest.raises(ValueError, match="^fundamental_cycles: chord 1–2 joins two trees of branches"):
        fundamental_cycles(g)
    g[1][2]["kind"] = "edge"
    with pytest.raises(ValueError, match="^fundamental_cycles: edge 1–2 has kind 'edge'; expected 'branch' or 'chord'"):
        fundamental_cycles(g)


def test_export_g2o_is_read_back_by_gtsam_and_solves_to_the_same_map(tmp_path):
    # the pose graph in g2o's format: gtsam.readG2o reads it, every number as it was, and a batch
    # solve of the file (one prior on the root) gives the manager's map back
    import mrslam
    from mrslam.backend.g2o import vertex_id

    manager = mrslam.replay(mrslam.default_config("synthetic"), max_steps=4).manager
    path = tmp_path / "map.g2o"
    vertices, edges = manager.export_g2o(path)
    between = [f for f in manager.factors.values() if f.kind != "prior"]
    assert (vertices, edges) == (len(manager.maps), len(between))
    graph, values = gtsam.readG2o(str(path))
    assert (values.size(), graph.size()) == (vertices, edges)
    for key in manager.maps:
        est, read = manager.estimate(key), values.atPose2(vertex_id(key))
        # no digits lost (a Pose2 keeps cos and sin of theta: its theta() can differ in the last bit)
        assert (read.x(), read.y()) == (est.x(), est.y()) and abs(read.theta() - est.theta()) < 1e-15
    for i, f in enumerate(between):
        g = graph.at(i)
        assert (g.keys()[0], g.keys()[1]) == (vertex_id(f.a), vertex_id(f.b))
        z = g.measured()
        assert np.allclose([z.x(), z.y(), z.theta()], f.measured, rtol=1e-15, atol=0)
        assert np.allclose(g.noiseModel().covariance(), f.covariance, rtol=1e-9, atol=0)
    assert len(manager.graphs()) == 2  # two graphs, each in its own frame, with no edge between them
    lines = path.read_text().splitlines()  # each graph's gauge: a FIX line after the edges
    assert lines[-1] == "FIX " + " ".join(str(vertex_id(r)) for r in manager.graphs())
    assert sum(line.startswith("FIX") for line in lines) == 1
    for root in map(vertex_id, manager.graphs()):
        graph.add(gtsam.PriorFactorPose2(root, values.atPose2(root), gtsam.noiseModel.Isotropic.Sigma(3, 1e-6)))
    solved = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize()
    # the manager's own factors (its priors too) solved in batch: the same optimum as the file's
    from mrslam.backend.solver import batch_solve

    batch, _ = batch_solve(manager.factors.values(), {k: manager.estimate(k) for k in manager.maps})
    worst = max(np.abs(gtsam.Pose2.Logmap(batch[k].between(solved.atPose2(vertex_id(k))))).max() for k in manager.maps)
    assert worst < 1e-6, worst
    near = max(np.abs(gtsam.Pose2.Logmap(values.atPose2(vertex_id(k)).between(solved.atPose2(vertex_id(k))))).max()
               for k in manager.maps)
    assert near < 0.01, near  # and iSAM2's estimate (the file's vertices) is close to it


def test_gtsam_reads_the_edges_before_a_fix_line_only(tmp_path):
    # why write_g2o puts FIX last (README, --g2o): gtsam.readG2o drops the edges after a FIX line
    head = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\n"
    edge = "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n"
    for text, edges in ((head + "FIX 0\n" + edge, 0), (head + edge + "FIX 0\n", 1)):
        (tmp_path / "g.g2o").write_text(text)
        graph, values = gtsam.readG2o(str(tmp_path / "g.g2o"))
        assert (graph.size(), values.size()) == (edges, 2)


def test_write_g2o_refuses_what_it_cannot_write_and_writes_nothing(tmp_path):
    from mrslam.backend.g2o import write_g2o
    from mrslam.keys import MapKey

    a, b = MapKey(1, 0), MapKey(1, 1)
    poses, cov = {a: (0, 0, 0), b: (1, 0, 0)}, np.eye(3)
    path = tmp_path / "x.g2o"
    for edges, poses_, message in [
        ([(a, MapKey(2, 0), (1, 0, 0), cov)], poses, "r2:0 is no vertex"),
        ([(a, b, (1, 0, np.nan), cov)], poses, "three finite numbers"),
        ([(a, b, (1, 0, 0), -cov)], poses, "not positive definite"),
        ([(a, b, (1, 0, 0), np.triu(np.ones((3, 3))))], poses, "symmetric"),
        ([], {MapKey(1, 10**6): (0, 0, 0)}, "has no vertex id"),
    ]:
        with pytest.raises(ValueError, match=message):
            write_g2o(path, poses_, edges)
        assert not path.exists()
    with pytest.raises(ValueError, match="g2o: fixed r2:0 is no vertex"):
        write_g2o(path, poses, [], fixed=[a, MapKey(2, 0)])
    assert not path.exists()
    # a user's report: export_g2o(1) wrote to standard output and closed it (open() takes a descriptor)
    for not_a_name in (1, 2.0, None, True):
        with pytest.raises(TypeError, match=r"g2o: path must be a file name \(str or path-like\), got "):
            write_g2o(not_a_name, poses, [])



def test_a_g2o_export_that_fails_part_way_leaves_the_earlier_file_whole(tmp_path):
    # a user's report: export_g2o wrote in place, so a full disk (here RLIMIT_FSIZE, in a child
    # process) left a 200-byte stub of the earlier export, and the OSError did not name the file
    import subprocess
    import sys

    script = f"""
import os, resource, signal
from mrslam.runner import demo_run
manager, _ = demo_run()
path = {str(tmp_path / "map.g2o")!r}
manager.export_g2o(path)
before = open(path).read()
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (200, resource.RLIM_INFINITY))
try:
    manager.export_g2o(path)
    print("no error")
except OSError as e:
    print(type(e).__name__, e)
resource.setrlimit(resource.RLIMIT_FSIZE, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
print(open(path).read() == before, len(before) > 200, sorted(os.listdir(os.path.dirname(path))))
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    error, kept = out.stdout.strip().splitlines()
    assert error.startswith("OSError [Errno 27] File too large: ") and error.endswith("map.g2o'"), error
    assert kept == "True True ['map.g2o']"  # the earlier export, whole; no hidden file left
    from mrslam.backend.g2o import write_g2o
    from mrslam.keys import MapKey

    with pytest.raises(FileNotFoundError, match=r"No such file or directory: '.*no/such/map\.g2o'"):
        write_g2o(tmp_path / "no" / "such" / "map.g2o", {MapKey(1, 0): (0, 0, 0)}, [])


# --- behaviour the mutation run found unguarded (each test kills a surviving mutant) ---

_PRIOR = PoseFactor("prior", "a", None, np.zeros(3), np.eye(3) * 1e-6)


def _chain():
    cov_ab = np.array([[0.04, 0.01, 0.002], [0.01, 0.09, -0.003], [0.002, -0.003, 0.01]])
    cov_bc = np.array([[0.02, -0.004, 0.001], [-0.004, 0.05, 0.002], [0.001, 0.002, 0.004]])
    z_ab, z_bc = np.array([2.0, 1.0, 0.7]), np.array([3.0, -1.0, -0.4])
    wb = pose2(z_ab)
    wc = wb.compose(pose2(z_bc))
    s = IncrementalSolver()
    s.update(
        {0: _PRIOR, 1: PoseFactor("branch", "a", "b", z_ab, cov_ab), 2: PoseFactor("branch", "b", "c", z_bc, cov_bc)},
        {"a": gtsam.Pose2(), "b": wb, "c": wc},
    )
    return s, cov_ab, cov_bc


def test_relative_covariance_of_chain_neighbours_is_their_branch_covariance():
    # kills S2 (sign of -Ad(bTa) in relative_covariance) and S1 (bTa vs aTb)
    s, cov_ab, cov_bc = _chain()
    _, c_bc = s.relative("b", "c")
    np.testing.assert_allclose(c_bc, cov_bc, rtol=1e-6, atol=1e-10)
    _, c_ab = s.relative("a", "b")  # a carries the tight prior: nearly the branch covariance too
    np.testing.assert_allclose(c_ab, cov_ab, rtol=1e-3, atol=1e-6)


def test_joint_covariance_refuses_a_repeated_key():
    # kills S8
    s, _, _ = _chain()
    with pytest.raises(ValueError, match="repeated key"):
        s.joint_covariance(["b", "c", "b"])


def test_solver_reads_name_the_method_and_the_unknown_key():
    """helper-73's report: a bare KeyError 'zz' named no method, relative('a', 'a') blamed
    joint_covariance, and update(remove=5) said "'int' object is not iterable"."""
    from mrslam.errors import UnknownKeyError

    s, _, _ = _chain()
    before = (dict(s._factors), dict(s._estimate))
    for method, call in (("estimate", lambda: s.estimate("zz")), ("marginal_covariance", lambda: s.marginal_covariance("zz")),
                         ("joint_covariance", lambda: s.joint_covariance(["b", "zz"])),
                         ("relative", lambda: s.relative("b", "zz"))):
        with pytest.raises(UnknownKeyError, match=rf"^IncrementalSolver\.{method}: unknown key 'zz'$"):
            call()
    with pytest.raises(ValueError, match=r"^IncrementalSolver\.relative: a and b are the same key 'b'$"):
        s.relative("b", "b")
    with pytest.raises(ValueError, match=r"^IncrementalSolver\.joint_covariance: repeated key in \['b', 'c', 'b'\]$"):
        s.joint_covariance(["b", "c", "b"])
    for remove in (5, "12"):
        with pytest.raises(TypeError, match=r"^IncrementalSolver\.update: remove must be an iterable of factor ids"):
            s.update(remove=remove)
    assert (dict(s._factors), dict(s._estimate)) == before


def _biased_loop(n=8):
    cov = np.diag([0.01, 0.01, 0.001])
    step = np.array([5.0, 0.0, 2 * np.pi / n])
    fs = {0: PoseFactor("prior", 0, None, np.zeros(3), np.eye(3) * 1e-6)}
    init, p = {0: gtsam.Pose2()}, gtsam.Pose2()
    for i in range(1, n):
        fs[i] = PoseFactor("branch", i - 1, i, step, cov)
        p = p.compose(gtsam.Pose2(5.0, 0.0, 2 * np.pi / n + 0.08))  # biased initial guess
        init[i] = p
    loop = PoseFactor("loop", n - 1, 0, step + [0.0, 1.5, 0.5], cov)  # strongly disagrees with the chain
    return fs, init, loop


def test_a_loop_closing_update_converges_to_the_batch_solution():
    # kills S3 (closes_loop never set: no extra iterations after a loop closure)
    fs, init, loop = _biased_loop()
    s = IncrementalSolver()
    s.update(fs, init)
    s.update({100: loop})
    ref, _ = batch_solve([*fs.values(), loop], init)
    err = max(np.abs(as_xyt(s.estimate(k)) - as_xyt(ref[k])).max() for k in ref)
    assert err < 5e-3  # 3 extra iterations: 3e-4 (relinearize_threshold 0.01); none: 8e-2


def test_a_pose_factor_leaves_the_callers_arrays_alone():
    # kills F5 (np.asarray instead of np.array in _frozen: the caller's array frozen and shared)
    z, cov = np.array([1.0, 2.0, 0.3]), np.eye(3) * 0.01
    f = PoseFactor("loop", "a", "b", z, cov)
    assert z.flags.writeable and cov.flags.writeable
    z[0], cov[0, 0] = 99.0, 5.0
    assert f.measured[0] == 1.0 and f.covariance[0, 0] == 0.01


def test_alignment_chi2_is_the_weighted_squared_residual_at_its_pose():
    # kills A4 (chi2 scaled)
    rng = np.random.default_rng(1)
    k = 6
    pb = rng.uniform(-10, 10, (k, 2))
    ca = np.tile(np.diag([0.02, 0.05]), (k, 1, 1))
    cb = np.tile(np.array([[0.03, 0.01], [0.01, 0.04]]), (k, 1, 1))
    pa = pb @ rot(0.4).T + [3.0, -2.0] + rng.normal(0, 0.2, (k, 2))
    a = align_trees(pa, ca, pb, cb)
    R = rot(a.pose[2])
    r = pa - (pb @ R.T + a.pose[:2])
    W = np.linalg.inv(ca + R @ cb @ R.T)
    assert a.chi2 == pytest.approx(float(np.einsum("ki,kij,kj->", r, W, r)), rel=1e-9)


def test_alignment_is_calibrated_chi2_mean_and_covariance():
    # kills A4, and A1-like covariance errors, with a Monte Carlo check
    rng = np.random.default_rng(7)
    k, n = 5, 1500
    pb0 = np.array([[1.0, 0.0], [0.0, 4.0], [5.0, 1.0], [3.0, -3.0], [-2.0, 2.0]])
    ca = np.tile(np.diag([0.04, 0.01]), (k, 1, 1))
    cb = np.tile(np.diag([0.01, 0.09]), (k, 1, 1))  # anisotropic: R cb R^T != cb
    truth = np.array([2.0, -1.0, 0.9])
    La, Lb = np.linalg.cholesky(ca[0]), np.linalg.cholesky(cb[0])
    chi2s, errs, covs = [], [], []
    for _ in range(n):
        pb = pb0 + rng.normal(size=(k, 2)) @ Lb.T
        pa = pb0 @ rot(truth[2]).T + truth[:2] + rng.normal(size=(k, 2)) @ La.T
        a = align_trees(pa, ca, pb, cb)
        chi2s.append(a.chi2)
        d = gtsam.Pose2.Logmap(pose2(truth).between(pose2(a.pose)))  # right tangent error
        errs.append(d)
        covs.append(a.covariance)
    assert np.mean(chi2s) == pytest.approx(2 * k - 3, rel=0.08)
    emp = np.cov(np.array(errs).T)
    pred = np.mean(covs, axis=0)
    np.testing.assert_allclose(np.sqrt(np.diag(emp)), np.sqrt(np.diag(pred)), rtol=0.1)


def test_a_region_lists_only_the_cycles_connected_to_its_centre():
    # kills R8 (kept_cycles not restricted to the centre's component)
    g = nx.Graph()
    g.add_edges_from([(0, 1), (1, 5), (5, 2), (2, 3), (3, 4)], kind="branch")
    g.add_edge(4, 2, kind="chord")
    r = select_region(g, [(2, 3, 4)], 0, {0, 1, 2, 3, 4})  # 5 left out (e.g. beyond a radius)
    assert r.nodes == (0, 1)
    assert r.cycles == ()
    assert all(set(c) <= set(r.nodes) for c in r.cycles)


# --- from a mutation run on this session's commits: each test kills a mutant the suite let live
def _bent_chain(**settings):
    """a..e, each step 1 m ahead and turning 0.5 rad, on a prior at a: a tree, so the estimate is exact."""
    s = IncrementalSolver(**settings)
    s.update({0: PoseFactor("prior", "a", None, np.zeros(3), np.eye(3) * 1e-6)}, {"a": gtsam.Pose2()})
    prev = "a"
    for i, k in enumerate("bcde"):
        s.update({i + 1: _step(prev, k, z=(1.0, 0, 0.5))}, {k: s.estimate(prev).compose(gtsam.Pose2(1, 0, 0.5))})
        prev = k
    return s


#: a loop closure far from the chain's own guess: one Gauss-Newton step is well off the optimum
_BENDING_LOOP = {9: _step("a", "e", z=(0.5, 2.5, -0.5), kind="loop")}


# kills solver.py:458 passing iterate=False to the rebuild (the loop's extra iterations skipped: off by 0.7 m)
# and solver.py:504 rebuilding with the default settings (IncrementalSolver(factorization="qr"), or
# the first two settings only: extra_iterations 3 instead of the solver's 0, relinearize_skip 1 instead of 3)
@pytest.mark.parametrize("settings", [{}, {"extra_iterations": 0, "relinearize_skip": 3},
                                      {"extra_iterations": 1, "relinearize_threshold": 0.5}])
def test_a_rebuild_on_a_loop_closure_solves_as_qr_would_with_the_solvers_settings(settings):
    # the class docstring: "rebuilds itself with QR from its factors ... applies the update there"; the
    # rebuild's update is the failed one, extra iterations included, under the solver's own settings
    s = _bent_chain(**settings)
    s._isam = _FailingISAM2(s._isam)  # Cholesky takes the loop closure, then throws
    s.update(_BENDING_LOOP)
    assert s.factorization == "qr" and sorted(s.factors) == [0, 1, 2, 3, 4, 9]
    reference = _bent_chain(**settings, factorization="qr")
    reference.update(_BENDING_LOOP)
    for k in "abcde":
        assert np.allclose(as_xyt(s.estimate(k)), as_xyt(reference.estimate(k)), atol=1e-9), k
    params = s._isam.params()
    assert params.getFactorization() == "QR"
    assert params.relinearizeSkip == settings.get("relinearize_skip", 1)
    assert s.settings == reference.settings._replace(factorization="auto")


# kills solver.py:457 keeping the removed factors in the rebuild ({... for fid in self._factors} without
# "if fid not in removed"): the rebuilt solver had factor 2 back, and the chain b-c it pulled
def test_a_rebuild_after_an_update_that_removes_factors_leaves_them_out():
    s = _two_pose_solver()
    s.update({2: _step("b", "c")}, {"c": gtsam.Pose2(2, 0, 0)})
    s._isam = _FailingISAM2(s._isam)
    s.update({3: _step("a", "c", z=(3.0, 0, 0), kind="loop")}, remove=[2])
    assert s.factorization == "qr" and sorted(s.factors) == [0, 1, 3] and sorted(s._slot) == [0, 1, 3]
    assert s.estimate("c").x() == pytest.approx(3.0, abs=1e-6)  # factor 2 (c 1 m after b) is gone
    reference = _two_pose_solver("qr")
    reference.update({2: _step("b", "c")}, {"c": gtsam.Pose2(2, 0, 0)})
    reference.update({3: _step("a", "c", z=(3.0, 0, 0), kind="loop")}, remove=[2])
    for k in "abc":
        assert np.allclose(as_xyt(s.estimate(k)), as_xyt(reference.estimate(k)), atol=1e-9), k
    s.update({4: _step("c", "d")}, {"d": gtsam.Pose2(4, 0, 0)})  # and it goes on
    assert s.estimate("d").x() == pytest.approx(4.0, abs=1e-6)


class _Interrupted:
    """An iSAM2 that takes the update, then raises ``exc`` (not gtsam's plain RuntimeError)."""

    def __init__(self, isam, exc):
        self.isam, self.exc = isam, exc

    def update(self, *args):
        self.isam.update(*args)
        raise self.exc


# kills solver.py:502 without "type(e) is not RuntimeError" (a Ctrl-C inside iSAM2 was swallowed: the solver
# rebuilt itself with QR and the update returned normally) and with isinstance(e, RuntimeError) instead
# (a RuntimeError subclass, not gtsam's failure, rebuilt too). Documented: "gtsam's failure (any plain
# RuntimeError ...) rebuilds"; "anything else is raised as it is".
@pytest.mark.parametrize("exc", [KeyboardInterrupt(), NotImplementedError("not gtsam")])
def test_only_gtsams_plain_runtime_error_makes_auto_rebuild_with_qr(exc):
    s = _two_pose_solver()
    s._isam = _Interrupted(s._isam, exc)
    with pytest.raises(type(exc)) as info:
        s.update({2: _step("b", "c")}, {"c": gtsam.Pose2(2, 0, 0)})
    assert info.value is exc
    assert s.factorization == "cholesky" and s.keys() == ["a", "b"] and sorted(s.factors) == [0, 1]
    with pytest.raises(RuntimeError, match="unusable since an update failed"):
        s.copy()


# kills solver.py:502 without "self._qr or": a solver "auto" had already switched to QR rebuilt itself with QR
# again on the next failure (and would have said "with Cholesky, then with QR" had that failed too).
# Documented: a RuntimeError under "auto" "means QR failed too"; the solver "keeps QR from then on".
def test_under_auto_a_failure_once_on_qr_is_not_rebuilt_again():
    s = _two_pose_solver()
    s._isam = _FailingISAM2(s._isam)
    s.update({2: _step("b", "c")}, {"c": gtsam.Pose2(2, 0, 0)})  # Cholesky failed: rebuilt with QR
    assert s.factorization == "qr"
    s._isam = _FailingISAM2(s._isam)  # now QR fails
    with pytest.raises(RuntimeError) as info:
        s.update({3: _step("c", "d")}, {"d": gtsam.Pose2(3, 0, 0)})
    msg = str(info.value)
    assert msg.startswith("IncrementalSolver.update: iSAM2 failed: Indeterminate linear system"), msg
    assert "Cholesky" not in msg and "unusable" in msg
    assert s.keys() == ["a", "b", "c"] and sorted(s.factors) == [0, 1, 2]
    with pytest.raises(RuntimeError, match="unusable since an update failed"):
        s.update({3: _step("c", "d")}, {"d": gtsam.Pose2(3, 0, 0)})


# kills solver.py:484 naming gtsam's "variable n" from the tables from before the update (before) instead of
# the update's own numbering (index): the message lost "key 'd'"
def test_a_failure_at_an_extra_iteration_names_the_new_key_gtsam_meant():
    s = _two_pose_solver("cholesky")
    s.update({2: _step("b", "c")}, {"c": gtsam.Pose2(2, 0, 0)})
    s._isam = _FailingIteration(s._isam, variable=3)  # the key the failed update adds
    with pytest.raises(RuntimeError, match=r"near variable 3 \(Symbol: 3\), key 'd'; it took part of the update"):
        s.update({3: _step("a", "d", z=(2.0, 0, 0), kind="loop"), 4: _step("c", "d", z=(0.0, 0, 0))},
                 {"d": gtsam.Pose2(2, 0, 0)}, iterate=True)
    assert s.keys() == ["a", "b", "c"]


# kills factors.py:128/130/132 printing the value with .3g again (check.apart unused): "smallest eigenvalue
# 1e-12 < 1e-12", "largest eigenvalue 1e+12 > 1e+12", "condition number 1e+10 > 1e+10" (commit 3ca83c1)
@pytest.mark.parametrize("cov,message", [
    (np.diag([1.0, 1.0, 9.99999e-13]), "c is ill-conditioned: smallest eigenvalue 9.99999e-13 < 1e-12"),
    (np.diag([1.0, 1.0, 1.000001e12]), "c is implausibly large: largest eigenvalue 1.000001e+12 > 1e+12"),
    (np.diag([1e-2, 1e-2, 1.000001e8]), "c is ill-conditioned: condition number 1.000001e+10 > 1e+10"),
    (np.diag([1.0, 1.0, 1e-16]), "c is ill-conditioned: smallest eigenvalue 1e-16 < 1e-12"),  # 3 digits when they do
])
def test_check_conditioning_prints_a_value_beside_its_bound_with_the_digits_that_differ(cov, message):
    with pytest.raises(ValueError) as info:
        factors.check_conditioning(cov, what="c")
    assert str(info.value) == message


def _ring(cycle):
    """A cycle given as a node sequence, whatever its start and direction."""
    return sorted(tuple(sorted(p)) for p in zip(cycle, cycle[1:] + cycle[:1]))


@pytest.mark.parametrize("seed", range(8))
def test_fundamental_cycles_within_are_the_fundamental_cycles_inside_the_nodes(seed):
    """fundamental_cycles_within(local graph, nodes, parent) gives exactly the cycles of
    fundamental_cycles(whole graph) whose nodes all lie in nodes (each once, as a path
    between the chord's ends), from a graph that holds only the edges among those nodes."""
    import random

    from mrslam.backend.regions import fundamental_cycles_within

    rng = random.Random(seed)
    n = rng.randint(2, 60)
    parent = {0: None}
    g = nx.Graph()
    g.add_node(0)
    for x in range(1, n):
        parent[x] = rng.randrange(x)
        g.add_edge(parent[x], x, kind="branch")
    for _ in range(rng.randint(0, 2 * n)):
        u, v = rng.sample(range(n), 2)
        if not g.has_edge(u, v):
            g.add_edge(u, v, kind="chord")
    whole = fundamental_cycles(g)
    for _ in range(10):
        center = rng.randrange(n)
        nodes = set(nx.single_source_shortest_path_length(g, center, cutoff=rng.randint(0, 4)))
        if rng.random() < 0.3:
            nodes -= set(rng.sample(sorted(nodes), len(nodes) // 3))
        local = g.subgraph(nodes)
        got = fundamental_cycles_within(local, nodes, parent.get)
        expected = [c for c in whole if set(c) <= nodes]
        assert sorted(map(_ring, got)) == sorted(map(_ring, expected))
        assert all(g.edges[c[0], c[-1]]["kind"] == "chord" for c in got)  # the chord closes the path


def test_world_covariance_turns_gtsams_pose_frame_into_the_maps_axes():
    # a prior 10 m loose along the pose's own x, at a heading of +y: gtsam's marginal says
    # sd x = 10 (its x is the pose's), the map's y is the loose axis
    graph = gtsam.NonlinearFactorGraph()
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([10.0, 1.0, 0.1]))
    graph.add(gtsam.PriorFactorPose2(0, gtsam.Pose2(3.0, 4.0, np.pi / 2), noise))
    values = gtsam.Values()
    values.insert(0, gtsam.Pose2(3.0, 4.0, np.pi / 2))
    cov = gtsam.Marginals(graph, values).marginalCovariance(0)
    assert np.sqrt(np.diag(cov)) == pytest.approx([10.0, 1.0, 0.1])
    assert np.sqrt(np.diag(se2.world_covariance(np.pi / 2, cov))) == pytest.approx([1.0, 10.0, 0.1])
    # and a sample: the spread of T * Exp(xi) along the map's axes is what it says
    rng = np.random.default_rng(0)
    T = np.array([1.0, -2.0, 0.7])
    C = np.array([[4.0, 1.0, 0.05], [1.0, 0.5, 0.01], [0.05, 0.01, 0.01]]) * 1e-4
    xs = np.array([se2.compose(T, se2.expmap(xi)) for xi in rng.multivariate_normal(np.zeros(3), C, 20000)])
    assert np.cov(xs[:, :2].T) == pytest.approx(se2.world_covariance(T[2], C)[:2, :2], rel=0.05, abs=1e-8)
