"""Gaps a mutation run of regions, alignment, chi2 and evaluation found (82 hand-made mutants).

Each test names the mutant it kills: the code it guards was changed and no other test noticed.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

from mrslam.backend.regions import check_region_arguments, region_nodes, select_region

# ---------------------------------------------------------------------------------------------
# regions (tests/test_backend.py)


def test_region_of_zero_hops_is_the_centre_alone():
    # kills regions.py:66 `hops < 0` -> `hops <= 0`: "non-negative" takes 0 (the manager passes 0 through)
    check_region_arguments(hops=0)
    check_region_arguments(hops=0, radius=0.0)
    assert region_nodes(nx.path_graph(5), 2, hops=0) == {2}


def test_region_radius_without_a_distance_is_refused_not_ignored():
    # kills regions.py:91 guard removed: the radius was silently dropped (whole component / hops only)
    g = nx.path_graph(6)
    for kwargs in ({"radius": 1.0}, {"hops": 3, "radius": 1.0}):
        with pytest.raises(ValueError, match="^radius needs a distance function$"):
            region_nodes(g, 2, **kwargs)


def test_region_of_an_unknown_centre_is_a_key_error_with_or_without_hops():
    # kills regions.py:93 guard removed: with hops networkx raised its NodeNotFound, no KeyError
    g = nx.path_graph(4)
    for kwargs in ({}, {"hops": 1}, {"hops": 0}):
        with pytest.raises(KeyError):
            region_nodes(g, 9, **kwargs)


def _square_with_tail():
    """0-1-2-3 a ring closed by the chord 3-0, 4 hung on 0 by a branch, 5 on 2 by a chord only."""
    g = nx.Graph()
    g.add_edges_from([(0, 1), (1, 2), (2, 3), (0, 4)], kind="branch")
    g.add_edge(3, 0, kind="chord")
    g.add_edge(2, 5, kind="chord")
    return g


def test_select_region_refuses_a_centre_outside_its_nodes():
    # kills regions.py:151 guard removed: a region of the lone centre came back as if valid
    g = _square_with_tail()
    with pytest.raises(ValueError, match=r"^select_region: centre 4 is not among the region nodes$"):
        select_region(g, [(0, 1, 2, 3)], 4, {0, 1, 2, 3})


def test_select_region_takes_an_extra_edge_only_with_both_ends_inside():
    # kills regions.py:170 `and` -> `or`: an extra edge to a node outside the region pulled that node in
    g = _square_with_tail()
    nodes = {0, 1, 2, 3}
    plain = select_region(g, [(0, 1, 2, 3)], 0, nodes)
    r = select_region(g, [(0, 1, 2, 3)], 0, nodes, edges=[(2, 5), (5, 2), (0, 4)])
    assert r == plain
    assert set(r.nodes) == nodes and all(set(e) <= nodes for e in r.edges)
    # an extra edge with both ends inside is taken (here the chord 2-5 once 5 is a region node)
    wider = select_region(g, [(0, 1, 2, 3)], 0, nodes | {5}, edges=[(5, 2)])
    assert (2, 5) in wider.edges and 5 in wider.nodes


def test_select_region_refuses_a_closed_walk_given_as_a_cycle():
    # the mutation run: (0, 1, 2, 1) on the path 0-1-2 came back in Region.cycles
    g = nx.path_graph(3)
    nx.set_edge_attributes(g, "branch", "kind")
    with pytest.raises(ValueError, match=r"^select_region: cycle \(0, 1, 2, 1\) visits a node twice; a cycle is simple$"):
        select_region(g, [(0, 1, 2, 1)], 0, {0, 1, 2})


def test_select_region_refuses_an_extra_edge_the_graph_lacks():
    # kills regions.py:171 check removed: an edge between region nodes that is no edge of the graph was taken
    g = _square_with_tail()
    with pytest.raises(ValueError, match=r"^select_region: edge 1–3 is not in the graph$"):
        select_region(g, [(0, 1, 2, 3)], 0, {0, 1, 2, 3}, edges=[(1, 3)])


# ---------------------------------------------------------------------------------------------
# alignment (tests/test_backend.py, next to the other align_trees tests; or test_backend_inputs.py for the refusals)

from mrslam.backend.alignment import align_trees  # noqa: E402
from mrslam.backend.se2 import rot  # noqa: E402


def _noisy_anisotropic(seed=3, k=5):
    """k trees seen with full (anisotropic, correlated) covariances, 0.3 m of noise on A's side."""
    rng = np.random.default_rng(seed)
    pb = rng.uniform(-10, 10, (k, 2))
    a = rng.normal(size=(k, 2, 2))
    b = rng.normal(size=(k, 2, 2))
    ca = a @ a.transpose(0, 2, 1) * 0.02 + 0.01 * np.eye(2)
    cb = b @ b.transpose(0, 2, 1) * 0.02 + 0.01 * np.eye(2)
    pa = pb @ rot(0.7).T + [3.0, -1.0] + rng.normal(0, 0.3, (k, 2))
    return pa, ca, pb, cb


def test_alignment_closed_form_start_is_exact_on_noise_free_trees():
    # kills alignment.py:72 (weighted centroid of A not divided by the weights' sum) and :76 (sign of the
    # Kabsch sine): Gauss-Newton hid both; max_iterations=0 is the closed-form start itself
    _, ca, pb, cb = _noisy_anisotropic()
    truth = np.array([3.0, -1.0, 0.7])
    pa = pb @ rot(truth[2]).T + truth[:2]
    start = align_trees(pa, ca, pb, cb, max_iterations=0)
    assert start.iterations == 0
    np.testing.assert_allclose(start.pose, truth, atol=1e-9)


def test_alignment_counts_the_gauss_newton_iterations_it_runs():
    # kills alignment.py:185 (range one short), :191-192 (the convergence break removed) and :206 (it - 1)
    pa, ca, pb, cb = _noisy_anisotropic()
    for m in (0, 1, 2, 3):
        assert align_trees(pa, ca, pb, cb, max_iterations=m, tolerance=0.0).iterations == m
    exact = align_trees(pb @ rot(0.7).T + [3.0, -1.0], ca, pb, cb)
    assert exact.iterations == 1  # the closed-form start is the answer: the first step is (nearly) zero, it stops


def test_alignment_with_default_settings_reaches_the_fixed_point():
    # kills alignment.py:107 (tolerance 1e-10 -> 1e-4: it stopped 1e-4 off) and :95 (a half Gauss-Newton step:
    # 1e-5 off when the steps fell under the tolerance); the defaults are within 2e-7 of the limit here
    pa, ca, pb, cb = _noisy_anisotropic()
    default = align_trees(pa, ca, pb, cb)
    limit = align_trees(pa, ca, pb, cb, max_iterations=200, tolerance=0.0)
    np.testing.assert_allclose(default.pose, limit.pose, rtol=0, atol=1e-6)


def test_alignment_covariance_is_the_inverse_information_at_the_returned_pose():
    # kills alignment.py:193 (the covariance of the information before the last step) and :200 (not
    # symmetrised: inv() of a symmetric matrix is not symmetric to the last bit, and a factor needs it)
    pa, ca, pb, cb = _noisy_anisotropic()
    a = align_trees(pa, ca, pb, cb)
    R = rot(a.pose[2])
    H = np.zeros((3, 3))
    for i in range(len(pa)):
        J = np.column_stack([-R, -R @ np.array([-pb[i, 1], pb[i, 0]])])  # d r_i / d delta for aTb * Exp(delta)
        H += J.T @ np.linalg.inv(ca[i] + R @ cb[i] @ R.T) @ J
    np.testing.assert_allclose(a.covariance, np.linalg.inv(H), rtol=1e-10, atol=0)
    assert np.array_equal(a.covariance, a.covariance.T)


def test_alignment_takes_trees_on_a_line_along_an_axis():
    # kills alignment.py:176 `.any()` -> `.all()`: trees with one equal coordinate were called "all at one point"
    line = np.column_stack([np.zeros(4), np.arange(4.0)])  # x = 0 for all of them in B's frame
    cov = np.tile(np.eye(2) * 0.01, (4, 1, 1))
    truth = np.array([1.0, 2.0, 0.3])
    res = align_trees(line @ rot(truth[2]).T + truth[:2], cov, line, cov)
    np.testing.assert_allclose(res.pose, truth, atol=1e-9)
    # and in A's frame too (B turned by -pi/2 puts A's trees on y = 2)
    res = align_trees(line @ rot(np.pi / 2).T + [0.0, 2.0], cov, line, cov)
    np.testing.assert_allclose(res.pose, [0.0, 2.0, np.pi / 2], atol=1e-9)


def test_alignment_refuses_points_of_the_wrong_shape_in_either_map():
    # kills alignment.py:160 without the check of points_b: numpy's own matmul error came out instead
    pb = np.array([[1.0, 0.0], [0.0, 2.0], [3.0, 1.0]])
    cov = np.tile(np.eye(2) * 0.01, (3, 1, 1))
    for bad in (np.zeros((3, 3)), np.zeros((3, 1)), np.zeros(6)):
        with pytest.raises(ValueError, match=r"^align_trees: expected points \(k, 2\) and covariances"):
            align_trees(pb, cov, bad, cov)
        with pytest.raises(ValueError, match=r"^align_trees: expected points \(k, 2\) and covariances"):
            align_trees(bad, cov, pb, cov)


def test_alignment_whose_arithmetic_overflows_is_refused_not_returned():
    # kills alignment.py:201 (the final finiteness check): trees 1e160 m out overflow the normal equations
    # to inf/nan without a LinAlgError, and a NaN pose came back
    pa, ca, pb, cb = _noisy_anisotropic()
    with np.errstate(all="ignore"):
        with pytest.raises(ValueError, match="^align_trees: degenerate geometry: the solution of the 5 trees is not finite"):
            align_trees(pa * 1e160, ca, pb * 1e160, cb)


# ---------------------------------------------------------------------------------------------
# chi2 (tests/test_backend.py, next to test_chi2_quantile_known_values; or test_backend_inputs.py)

from mrslam.backend.chi2 import chi2_cdf, chi2_quantile  # noqa: E402


def _chi2_cdf_closed_form(x, dof):
    """The χ² CDF for small dof in closed form (erf and exp only): an independent reference."""
    h = x / 2.0
    return {
        1: math.erf(math.sqrt(h)),
        2: -math.expm1(-h),
        3: math.erf(math.sqrt(h)) - math.sqrt(4 * h / math.pi) * math.exp(-h),
        4: -math.expm1(-h) - h * math.exp(-h),
        6: -math.expm1(-h) - (h + h * h / 2) * math.exp(-h),
    }[dof]


@pytest.mark.parametrize("dof", [1, 2, 3, 4, 6])
def test_chi2_cdf_agrees_with_the_closed_forms_to_rounding(dof):
    # kills chi2.py:21 (_EPS 1e-15 -> 1e-7: the series and the continued fraction stopped early, off by ~1e-8
    # while every test compared quantiles to 1e-5 or the CDF with its own inverse); both branches are
    # crossed (series below dof/2 + 1, the continued fraction above)
    for x in (0.01, 0.1, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 7.0, 10.0, 15.0, 20.0, 30.0):
        assert chi2_cdf(x, dof) == pytest.approx(_chi2_cdf_closed_form(x, dof), rel=0, abs=1e-13), x


@pytest.mark.parametrize("confidence", [0.5, 0.9, 0.99, 0.999])
def test_chi2_quantile_is_the_closed_forms_bound_to_its_tolerance(confidence):
    # the quantile to 1e-10 relative (its bisection stops at 1e-12), not the 1e-5 absolute of the known values
    for dof in (2, 4):
        x = chi2_quantile(confidence, dof)
        exact = -2.0 * math.log1p(-confidence) if dof == 2 else None
        if exact is not None:
            assert x == pytest.approx(exact, rel=1e-10)
        assert _chi2_cdf_closed_form(x, dof) == pytest.approx(confidence, rel=0, abs=1e-12)


@pytest.mark.parametrize("confidence", [0.0, -0.0, 1.0, -0.5, 1.5, math.inf, -math.inf])
def test_chi2_quantile_refuses_a_confidence_on_or_outside_the_open_interval(confidence):
    # kills chi2.py:159 `0.0 < confidence` -> `0.0 <=`: a confidence of 0 returned a bound of ~1e-60, not an error
    with pytest.raises(ValueError, match=r"^chi2_quantile: confidence must be in \(0, 1\)"):
        chi2_quantile(confidence, 3)


def test_chi2_cdf_is_accurate_below_the_mean_at_the_largest_dof():
    # kills chi2.py:22 (_MAX_TERMS 10_000 -> 1_000): the existing MAX_DOF test reads only the 0.99 quantile,
    # above the mean, where the continued fraction serves; below it the series needs ~6,000 terms
    # (cut at 1,000 it was off by 0.08 at the median). The module documents agreement with Wilson-Hilferty to 1e-8.
    from mrslam.backend.chi2 import MAX_DOF

    k = MAX_DOF
    for z in (-2.3263478740408408, -1.0, 0.0, 1.0, 2.3263478740408408):
        x = k * (1 - 2 / (9 * k) + z * math.sqrt(2 / (9 * k))) ** 3
        assert chi2_cdf(x, k) == pytest.approx(0.5 * math.erfc(-z / math.sqrt(2)), rel=0, abs=2e-8), z


# ---------------------------------------------------------------------------------------------
# evaluation (tests/test_evaluation.py)

from mrslam.evaluation import MapAccuracy, align_se2, map_accuracy  # noqa: E402


@pytest.mark.parametrize("p, q", [
    (np.zeros((0, 2)), np.zeros((0, 2))),  # no points: the mean was NaN and (0, [nan, nan]) came back
    (np.zeros((3, 3)), np.zeros((3, 3))),  # (n, 3) twice: the third column was read into the dot product
    (np.zeros((3, 1)), np.zeros((3, 1))),
])
def test_align_se2_refuses_no_points_and_points_that_are_not_2d(p, q):
    # kills evaluation.py:89 without `len(p) == 0`, and without `p.shape[1:] != (2,)`
    with pytest.raises(ValueError, match=r"^align_se2: expected two \(n, 2\) arrays with n >= 1"):
        align_se2(p, q)


def test_align_se2_refuses_a_non_finite_true_position():
    # kills evaluation.py:91 checking only the estimate: a NaN truth gave a NaN motion
    p = np.array([[0.0, 0.0], [1.0, 0.0]])
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match="^align_se2: the positions must be finite$"):
            align_se2(p, [[0.0, 0.0], [bad, 0.0]])


def test_map_accuracy_reads_and_checks_the_true_poses_as_it_does_the_estimates():
    # kills evaluation.py:149 taking truth[k] as it came: a gtsam Pose2 truth, a NaN or a short truth
    gtsam = pytest.importorskip("gtsam")
    seen = {0: (1.0, 2.0, 0.5), 1: (3.0, 2.0, 0.5)}
    acc = map_accuracy(seen, {0: gtsam.Pose2(0.0, 0.0, 0.0), 1: gtsam.Pose2(2.0, 0.0, 0.0)})
    assert acc.rmse < 1e-12 and acc.heading_rmse == pytest.approx(0.5, abs=1e-12)
    for bad in ((math.nan, 0.0, 0.0), (0.0, 0.0), (0.0, 0.0, math.inf)):
        with pytest.raises(ValueError, match="^map_accuracy: the pose of 1 must be three finite numbers"):
            map_accuracy(seen, {0: (0.0, 0.0, 0.0), 1: bad})


def test_map_accuracy_pools_the_worst_error_and_the_headings_over_every_graph():
    # kills evaluation.py:163 (`max` over graphs -> the last graph's) and :164 (`heading +=` -> `=`):
    # only the first graph is off, the second (aligned last) is exact
    truth = {k: (float(k), 2.0 * k * k, 0.0) for k in range(6)}
    seen = dict(truth)
    seen[0] = (0.0, 0.6, 0.2)  # graph A: a position and a heading off
    graph = {k: ("A" if k < 3 else "B") for k in truth}
    acc = map_accuracy(seen, truth, graph)
    alone = map_accuracy({k: seen[k] for k in range(3)}, {k: truth[k] for k in range(3)})
    assert acc.graphs == 2 and acc.maps == 6
    assert acc.max == pytest.approx(alone.max, rel=1e-12) and acc.max > 0.1
    assert acc.heading_rmse == pytest.approx(alone.heading_rmse * math.sqrt(3 / 6), rel=1e-12)
    assert acc.heading_rmse > 0.01
    assert acc.rmse == pytest.approx(alone.rmse * math.sqrt(3 / 6), rel=1e-12)
    # and in the other order (graph B aligned first), the same numbers
    flipped = map_accuracy(seen, truth, {k: ("B" if k < 3 else "A") for k in truth})
    assert flipped == MapAccuracy(maps=6, graphs=2, rmse=pytest.approx(acc.rmse), max=pytest.approx(acc.max),
                                  heading_rmse=pytest.approx(acc.heading_rmse))


# ---------------------------------------------------------------------------------------------
# a defect the run found, fixed: chi2._quantile bisected from 0 and ran out of its 200 halvings


@pytest.mark.parametrize("confidence, dof", [(1e-31, 1), (1e-40, 1), (1e-70, 2), (1e-100, 3)])
def test_chi2_quantile_of_a_tiny_confidence_is_its_bound(confidence, dof):
    # was 6.2e-61 for 1e-31 at dof 1, whose CDF is 6.3e-31 (and the same 6.2e-61 for 1e-40)
    x = chi2_quantile(confidence, dof)
    assert chi2_cdf(x, dof) == pytest.approx(confidence, rel=1e-9, abs=0)
