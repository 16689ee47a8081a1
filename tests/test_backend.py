"""Back end: tree alignment, χ² quantiles, factor records, the iSAM2 adapter, region selection."""

from __future__ import annotations

import doctest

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
from mrslam.backend.solver import IncrementalSolver, as_xyt, batch_solve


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


def test_region_radius_includes_the_nodes_exactly_at_it():
    # mutant (a mutation run): `<=` became `<`; only a CLI test of radius 0 noticed
    g = nx.path_graph(6)
    dist = lambda u, v: float(abs(u - v))  # noqa: E731
    assert region_nodes(g, 2, radius=1.0, distance=dist) == {1, 2, 3}
    assert region_nodes(g, 2, radius=0.999, distance=dist) == {2}
    assert region_nodes(g, 2, hops=2, radius=1.0, distance=dist) == {1, 2, 3}
