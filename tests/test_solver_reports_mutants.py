"""Gaps a mutation run of backend/solver.py and reports.py found (151 hand-made mutants).

Each test names the mutant it kills: the code it guards was changed and no other test noticed.
Real gtsam throughout, no stand-ins.
"""

from __future__ import annotations

import copy
import pickle

import gtsam
import numpy as np
import pytest

from mrslam.backend.factors import PoseFactor
from mrslam.backend.solver import IncrementalSolver, as_xyt, batch_solve, gtsam_factor, relative_covariance
from mrslam.keys import MapKey
from mrslam.reports import FusionCandidate, GlobalMap, RegionalMap, ReplayResult, StepReport, to_jsonable
# _bent_chain: a..e on a prior at a, each step 1 m ahead and turning 0.5 rad; _BENDING_LOOP: a loop
# closure far from the chain's own guess (one Gauss-Newton step is well off the optimum)
from test_backend import _BENDING_LOOP, _bent_chain

# ---------------------------------------------------------------------------------------------
# backend/solver.py (tests/test_backend.py)


def _step(a, b, z=(1.0, 0.0, 0.0), kind="branch", cov=None):
    return PoseFactor(kind, a, b, np.array(z, float), np.eye(3) * 0.01 if cov is None else cov)


def _prior(key="a"):
    return PoseFactor("prior", key, None, np.zeros(3), np.eye(3) * 1e-6)




def _off_batch(s):
    ref, _ = batch_solve(s.factors.values(), s.estimates())
    return max(np.abs(as_xyt(s.estimate(k)) - as_xyt(ref[k])).max() for k in ref)


def test_relative_covariance_is_exactly_symmetric():
    # kills solver.py:97 `0.5 * (c + c.T)` -> `c`: J Σ Jᵀ in floating point is not symmetric to the last bit
    # (in 180 of 200 random cases); the covariance goes on into χ² tests and PoseFactor checks
    rng = np.random.default_rng(0)
    for _ in range(5):
        A = rng.normal(size=(6, 6))
        joint = A @ A.T
        joint = 0.5 * (joint + joint.T)
        wTa, wTb = gtsam.Pose2(*rng.normal(size=3)), gtsam.Pose2(*rng.normal(size=3))
        c = relative_covariance(wTa, wTb, joint)
        assert np.array_equal(c, c.T)
        bTa = wTb.between(wTa)
        J = np.hstack([-bTa.AdjointMap(), np.eye(3)])
        np.testing.assert_allclose(c, J @ joint @ J.T, rtol=1e-12, atol=1e-12)


def test_gtsam_gets_the_symmetric_part_of_a_nearly_symmetric_covariance():
    # kills solver.py:113 `_symmetric_part(...)` -> the covariance as given: gtsam reads one triangle, so a
    # covariance the checks accept (asymmetric by a relative 5e-10) reached iSAM2 as a different matrix
    c = np.array([[0.02, 0.005, 0.001], [0.005 * (1 + 5e-10), 0.03, 0.002], [0.001, 0.002, 0.004]])
    f = PoseFactor("branch", "a", "b", np.array([1.0, 0, 0]), c)
    noise = gtsam_factor(f, {"a": 0, "b": 1}).noiseModel().covariance()
    np.testing.assert_allclose(noise, 0.5 * (c + c.T), rtol=1e-13, atol=0)


def test_the_relinearize_threshold_reaches_isam2():
    # kills solver.py:122 setRelinearizeThreshold dropped (gtsam's default 0.1 for every solver): a loop closure
    # relinearizes under threshold 0 and converges near the batch solution; under a threshold of 100
    # iSAM2 never relinearizes and stays 0.8 m off
    tight, loose = _bent_chain(relinearize_threshold=0.0), _bent_chain(relinearize_threshold=100.0)
    tight.update(_BENDING_LOOP)
    loose.update(_BENDING_LOOP)
    assert _off_batch(tight) < 0.05
    assert _off_batch(loose) > 0.3


@pytest.mark.parametrize("value", [True, np.bool_(False)])
def test_a_bool_threshold_is_a_type_error(value):
    # kills solver.py:134 without `not isinstance(value, (bool, np.bool_))`: True is a numbers.Real, so a bool
    # threshold was a ValueError; the class documents a bool as a TypeError (the wrong type, not a bad value)
    with pytest.raises(TypeError, match=r"^IncrementalSolver: relinearize_threshold must be a finite real number, got "):
        IncrementalSolver(relinearize_threshold=value)


def test_initial_values_not_in_a_mapping_are_a_type_error():
    # kills solver.py:143 guard dropped: a list of (key, pose) pairs got as far as .items() (AttributeError, or in
    # update `for k in initial` over the tuples); the docstrings say TypeError ("initial not a mapping")
    pairs = [("a", gtsam.Pose2())]
    with pytest.raises(TypeError, match=r"^IncrementalSolver.update: initial must be a mapping of keys to gtsam.Pose2"):
        IncrementalSolver().update({0: _prior()}, pairs)
    with pytest.raises(TypeError, match=r"^batch_solve: initial must be a mapping of keys to gtsam.Pose2"):
        batch_solve([_prior()], pairs)


def test_an_initial_heading_that_is_not_finite_is_refused():
    # kills solver.py:148 without the theta check: Pose2(0, 0, nan) went into iSAM2 (and LM), and every
    # estimate of its graph came back NaN; the check names the key, as for a non-finite x
    s = IncrementalSolver()
    s.update({0: _prior()}, {"a": gtsam.Pose2()})
    with pytest.raises(ValueError, match=r"initial value of key 'b' is not finite"):
        s.update({1: _step("a", "b")}, {"b": gtsam.Pose2(1.0, 0.0, float("nan"))})
    assert s.keys() == ["a"]
    with pytest.raises(ValueError, match=r"^batch_solve: the initial value of key 'a' is not finite"):
        batch_solve([_prior()], {"a": gtsam.Pose2(0.0, 0.0, float("inf"))})


def test_factors_and_estimates_hand_out_copies():
    # kills solver.py:296 and :304 (the solver's own dicts handed out): a caller clearing s.factors or writing
    # into s.estimates() changed the solver's tables (estimates(): "a new dict"); the manager reads both
    s = _bent_chain()
    factors, estimates = s.factors, s.estimates()
    factors.clear()
    estimates["b"] = gtsam.Pose2(99.0, 0.0, 0.0)
    del estimates["c"]
    assert sorted(s.factors) == [0, 1, 2, 3, 4]
    assert s.estimate("b").x() == pytest.approx(1.0) and "c" in s.estimates()
    s.update({9: _step("a", "c", z=(1.3, 1.0, 1.0), kind="loop")})  # and it goes on from its own tables
    assert sorted(s.factors) == [0, 1, 2, 3, 4, 9]


def _unusable():
    """A real iSAM2 failure (the test_backend case): Cholesky, a to-next covariance of 1e11, then one more key."""
    s = IncrementalSolver(factorization="cholesky")
    s.update({0: _prior()}, {"a": gtsam.Pose2()})
    s.update({1: _step("a", "b", cov=np.eye(3) * 1e11)}, {"b": gtsam.Pose2(1, 0, 0)})
    with pytest.raises(RuntimeError, match="Indeterminate"):
        s.update({2: _step("b", "c")}, {"c": gtsam.Pose2(2, 0, 0)})
    return s


def test_an_unusable_solver_refuses_joint_covariances_and_relatives():
    # kills solver.py:313 _check_usable dropped from joint_covariance: after the failure it read the half-updated
    # iSAM2 (the docstring: "this solver refuses every later update, copy and covariance"); relative() reads it too
    s = _unusable()
    for call in (lambda: s.joint_covariance(["a", "b"]), lambda: s.relative("a", "b"), lambda: s.marginal_covariance("b")):
        with pytest.raises(RuntimeError, match=r"unusable since an update failed inside iSAM2 \(Indeterminate"):
            call()


def _estimates(s):
    return {k: as_xyt(p).tolist() for k, p in s.estimates().items()}


def test_iterate_none_runs_the_extra_iterations_only_when_a_factor_joins_two_keys_already_there():
    # kills solver.py:452 `and` -> `or` (any factor touching an existing key counted as closing a loop),
    # solver.py:484 without `iterate is None and` (iterate=False iterated anyway on a loop closure) and
    # without `iterate or` (iterate=True skipped on an update that closes no loop). update's docstring:
    # "iterate forces (True) or skips (False) the extra iterations; by default they run when a new factor
    # joins two keys already in the graph, or when factors are removed"
    new_key = {10: _step("e", "f", z=(1.0, 0, 0.5)), 11: _step("a", "f", z=(0.0, 2.0, 2.5))}  # f is new: no closure
    runs = {}
    for iterate in (None, False, True):
        s = _bent_chain()
        s.update(new_key, {"f": gtsam.Pose2()}, iterate=iterate)
        runs[iterate] = s
    assert _estimates(runs[None]) == _estimates(runs[False])
    assert _off_batch(runs[False]) > 1.0 and _off_batch(runs[True]) < 0.05  # one step from a poor guess; four

    skipped, plain = _bent_chain(), _bent_chain(extra_iterations=0)
    skipped.update(_BENDING_LOOP, iterate=False)  # a loop closure, extra iterations refused
    plain.update(_BENDING_LOOP)
    assert _estimates(skipped) == _estimates(plain) and _off_batch(skipped) > 0.3


def test_a_new_part_without_a_prior_is_refused_with_or_without_a_removal():
    # kills solver.py:464 checking only the solver's own keys for a chain to a prior when factors are removed
    # (the new pair x-y, joined to nothing, went on to iSAM2), and solver.py:457 `if remove:` -> `if True:`
    # (the whole-graph check on every update: the message said "(removing factors [])" when nothing was removed)
    s = _bent_chain()
    s.update(_BENDING_LOOP)
    before = (_estimates(s), sorted(s.factors))
    pair, guesses = {20: _step("x", "y")}, {"x": gtsam.Pose2(), "y": gtsam.Pose2(1, 0, 0)}
    with pytest.raises(ValueError, match=r"^IncrementalSolver.update: key 'x' would have no chain of factors to a prior"
                                         r": iSAM2 cannot fix its pose$"):
        s.update(pair, guesses)
    with pytest.raises(ValueError, match=r"^IncrementalSolver.update: key 'x' would have no chain of factors to a prior"
                                         r" \(removing factors \[9\]\): iSAM2 cannot fix its pose$"):
        s.update(pair, guesses, remove=[9])
    assert (_estimates(s), sorted(s.factors)) == before and s.factorization == "cholesky"


@pytest.mark.parametrize("settings", [{"relinearize_threshold": 100.0}, {"extra_iterations": 1}])
def test_a_pickled_solver_is_linearized_where_the_original_was(settings):
    # kills solver.py:589 iterate=True in _rebuilt_solver (the rebuild's extra iterations relinearized the copy),
    # and solver.py:359 linearizing the pickle at the estimates instead of iSAM2's linearization point (which
    # tests/test_manager.py's pickle tests catch too, but no test of the solver alone did): __reduce__'s
    # docstring, "gives the same covariances (to about 1e-12: the same linearization)". Under a threshold of 100
    # iSAM2 never relinearized after the loop closure (its linearization point is 1.5 away from the estimates);
    # after one extra iteration it is 0.6 away, and more iterations at the rebuild would move it
    s = _bent_chain(**settings)
    s.update(_BENDING_LOOP)
    twin = pickle.loads(pickle.dumps(s))
    assert _estimates(twin) == _estimates(s)
    for k in "bcde":
        np.testing.assert_allclose(twin.marginal_covariance(k), s.marginal_covariance(k), rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(twin.joint_covariance(["b", "e"]), s.joint_covariance(["b", "e"]), rtol=1e-9, atol=1e-15)


def test_a_deep_copy_goes_on_exactly_as_the_original():
    # kills solver.py:363 __deepcopy__ through pickle's rebuild (a batch factorization): the class says deepcopy
    # "uses copy, which is exact", and the manager's undo relies on equal later updates. With relinearize_skip 3
    # a rebuilt iSAM2 counts its updates afresh and relinearizes at other calls: 0.02 off after three updates
    s = _bent_chain(relinearize_skip=3)
    s.update(_BENDING_LOOP)
    twin = copy.deepcopy(s)
    for solver in (s, twin):
        solver.update({10: _step("e", "f")}, {"f": gtsam.Pose2(0.0, 0.0, 0.0)})
        solver.update({11: _step("f", "b", z=(-1.0, -1.0, -1.5), kind="loop")})
        solver.update(remove=[9])
    assert _estimates(twin) == _estimates(s)
    assert np.array_equal(twin.marginal_covariance("f"), s.marginal_covariance("f"))


@pytest.mark.parametrize("fid", ["1", 1.0, True, None])
def test_a_factor_id_that_is_no_integer_is_refused(fid):
    # kills solver.py:426 guard dropped: a text or float id went into the tables, where remove= (which takes
    # integers only) could never name it again
    s = IncrementalSolver()
    s.update({0: _prior()}, {"a": gtsam.Pose2()})
    with pytest.raises(TypeError, match=r"^IncrementalSolver.update: factor ids must be integers, got "):
        s.update({fid: _step("a", "b")}, {"b": gtsam.Pose2(1, 0, 0)})
    assert sorted(s.factors) == [0] and s.keys() == ["a"]


def test_each_extra_iteration_is_run():
    # kills solver.py:502 range(1) for range(extra_iterations): one extra update() whatever the setting. Off the
    # batch solution after the bending loop: 0 extra 0.80, 1 0.13, 3 0.014, 6 0.0012 (one Gauss-Newton step each)
    off = {}
    for n in (1, 3, 6):
        s = _bent_chain(extra_iterations=n)
        s.update(_BENDING_LOOP)
        off[n] = _off_batch(s)
    assert off[1] > 0.1 and off[3] < 0.02 and off[6] < 0.002


# ---------------------------------------------------------------------------------------------
# reports.py (tests/test_replay.py, tests/test_backend_inputs.py)


def _report(**kw):
    args = dict(submission=0, step=0, robot=1, index=0, key=MapKey(1, 0), node=MapKey(1, 0), candidates=(),
                fusions=(), graph_fusions=(), cycles_before=0, cycles_after=0, basis_weight=0.0)
    return StepReport(**{**args, **kw})


def test_a_report_mapping_refuses_every_change():
    # kills reports.py:59 without __delitem__ or __ior__, and reports.py:60 without popitem, setdefault or
    # update (clear and pop have tests): `del`, `|=` and those methods changed a frozen report's dict in place
    report = _report(timings={"match": 1.0, "total": 2.0})
    m = report.timings
    changes = [
        lambda: m.__setitem__("x", 0.0),
        lambda: m.__delitem__("match"),
        lambda: m.__ior__({"x": 0.0}),
        lambda: m.clear(),
        lambda: m.pop("match"),
        lambda: m.popitem(),
        lambda: m.setdefault("x", 0.0),
        lambda: m.update(x=0.0),
        lambda: m.update({"x": 0.0}),
    ]
    for change in changes:
        with pytest.raises(TypeError, match="read-only"):
            change()
    with pytest.raises(TypeError, match="read-only"):
        m |= {"x": 0.0}
    assert report.timings == {"match": 1.0, "total": 2.0} and list(report.timings) == ["match", "total"]


def test_equal_reports_hash_alike_whatever_order_their_mappings_came_in():
    # kills reports.py:63 hash(tuple(items)) for hash(frozenset(items)): the two mappings are equal (dict
    # equality ignores order), so the reports are, and equal reports must hash alike (StepReport's Notes)
    one = _report(timings={"match": 1.0, "total": 2.0}, basis_stats={"a": 1, "b": 2})
    two = _report(timings={"total": 2.0, "match": 1.0}, basis_stats={"b": 2, "a": 1})
    assert one == two and hash(one) == hash(two)
    assert len({one, two}) == 1


def test_a_report_mapping_copied_with_copy_copy_stays_read_only():
    # kills reports.py:82 __copy__ returning dict(self): copy.copy of a frozen report's mapping was a plain,
    # writable dict (pickle and deepcopy keep the type: the class docstring)
    world = GlobalMap(poses={"a": 1}, landmarks={7: np.array([1.0, 2.0])}, graph_of={"a": "a"})
    for m in (world.poses, world.landmarks, world.graph_of):
        twin = copy.copy(m)
        assert twin == m
        with pytest.raises(TypeError, match="read-only"):
            twin["b"] = 2


def test_a_report_mapping_prints_as_a_dict():
    # kills reports.py:90 __repr__ dropped for object's: a StepReport printed its timings as
    # <mrslam.reports._ReadOnlyMapping object at 0x...>; a dict's repr is the documented face ("equal to the same dict")
    report = _report(timings={"total": 1.5})
    assert repr(report.timings) == "{'total': 1.5}"
    assert "timings={'total': 1.5}" in repr(report)


def test_landmarks_and_covariances_are_float_arrays_whatever_they_were_given_as():
    # kills reports.py:98 np.asarray(v) without dtype=float: integer positions or lists stayed integer arrays
    # (the docstring: "float copies"; a viewer or JSON reader then saw ints where the map has metres)
    world = GlobalMap(poses={}, landmarks={1: [1, 2], 2: np.array([3, 4])}, graph_of={})
    region = RegionalMap("x", ("x",), {}, {5: (0, 1)}, (), {"x": np.eye(3, dtype=int)}, 0.0)
    for a in (world.landmarks[1], world.landmarks[2], region.landmarks[5], region.covariances["x"]):
        assert a.dtype == np.float64 and not a.flags.writeable
    assert to_jsonable(world)["landmarks"] == {"1": [1.0, 2.0], "2": [3.0, 4.0]}
    assert type(to_jsonable(world)["landmarks"]["1"][0]) is float


def test_accepted_and_rejected_count_only_their_own_decisions():
    # kills reports.py:265 `== "rejected"` -> `!= "accepted"` (and reports.py:260 `== "accepted"` -> `!= "rejected"`,
    # which only tests/test_manager.py's Victoria Park replay caught):
    # a pending or redundant candidate was counted as accepted (or rejected)
    def cand(decision):
        return FusionCandidate("a", "b", "same-graph", 3, 0.5, 1.0, 7.8, decision)

    report = _report(candidates=tuple(cand(d) for d in ("accepted", "rejected", "pending", "redundant", "pending")))
    assert report.accepted == 1 and report.rejected == 1


def test_a_global_maps_graph_tables_are_read_only_copies():
    # kills reports.py:306 and :307 (graph_of / landmark_graph kept as the caller's dicts): writing into
    # a map read earlier changed it, and the caller's later edits showed through
    graph_of, landmark_graph = {"a": "a", "b": "a"}, {7: "a"}
    world = GlobalMap(poses={}, landmarks={}, graph_of=graph_of, landmark_graph=landmark_graph)
    graph_of["c"], landmark_graph[8] = "a", "a"
    assert world.graph_of == {"a": "a", "b": "a"} and world.landmark_graph == {7: "a"}
    for m in (world.graph_of, world.landmark_graph):
        with pytest.raises(TypeError, match="read-only"):
            m["z"] = "a"
    assert hash(world.graph_of) == hash(GlobalMap({}, {}, {"b": "a", "a": "a"}).graph_of)


def test_a_regional_map_freezes_nodes_cycles_and_poses():
    # kills reports.py:357 (nodes left a list), :358 tuple(self.cycles) (each cycle left a list) and :359
    # (poses left the caller's dict): the docstring types are tuples and mappings of a value type
    nodes, cycle, poses = ["x", "y", "z"], ["x", "y", "z"], {"x": gtsam.Pose2(), "y": gtsam.Pose2(1, 0, 0)}
    region = RegionalMap("x", nodes, poses, {}, [cycle], {}, 0.0)
    nodes.append("w")
    cycle.append("w")
    poses["w"] = gtsam.Pose2()
    assert region.nodes == ("x", "y", "z") and region.cycles == (("x", "y", "z"),)
    assert sorted(region.poses) == ["x", "y"]
    with pytest.raises(TypeError, match="read-only"):
        region.poses["w"] = gtsam.Pose2()
    assert hash(region.cycles) == hash((("x", "y", "z"),))


def test_a_replay_result_keeps_its_steps_as_a_tuple():
    # kills reports.py:390 (steps left as given): a list of steps could be appended to after the fact
    steps = [_report()]
    result = ReplayResult({"maps": 1}, steps, manager=None)
    steps.append(_report(submission=1))
    assert isinstance(result.steps, tuple) and len(result.steps) == 1


def test_to_jsonable_takes_sets_and_leaves_a_dataclass_type_a_string():
    # kills reports.py:448 without set/frozenset (a set became its str, "{1, 2}") and reports.py:434 without
    # `not isinstance(obj, type)` (the StepReport class itself raised AttributeError reading its fields)
    assert sorted(to_jsonable({3, 1, 2})) == [1, 2, 3] and to_jsonable(frozenset({1.5})) == [1.5]
    assert to_jsonable({"s": {float("inf")}}) == {"s": ["inf"]}
    assert to_jsonable(StepReport) == str(StepReport)


def test_a_long_complex_becomes_the_string_a_python_complex_gives():
    # kills reports.py:428 complex branch dropped: a clongdouble's item() is a clongdouble again, so it fell to
    # str(obj), numpy's longdouble digits "(0.33333333333333333334+0j)"; the docstring: "a complex its string"
    # as a Python complex gives (the same text whatever the numpy type)
    third = np.clongdouble(1) / 3
    assert to_jsonable(third) == str(complex(third)) == to_jsonable(np.complex128(1 / 3)) == "(0.3333333333333333+0j)"


@pytest.mark.parametrize("skip", [2, 3, 5])
@pytest.mark.parametrize("before", [0, 1, 2])
def test_a_pickled_solver_relinearizes_at_the_same_updates_as_the_original(skip, before):
    """Defect found by the mutation run: a pickle's rebuilt iSAM2 counted its updates afresh,
    so with relinearize_skip > 1 it relinearized at other updates than the original and the
    two drifted apart (up to 2.6 in an estimate after one update at skip 5, 0.15 at skip 3).
    Now it is brought to the original's count modulo the skip: the same to about 1e-12."""
    s = _bent_chain(relinearize_skip=skip)
    s.update(_BENDING_LOOP)
    for i in range(before):  # the original's count at the pickle
        s.update({30 + i: _step("a", "c", z=(0.2 * i, 1.0, 1.0), kind="loop")})
    twin = pickle.loads(pickle.dumps(s))
    for solver in (s, twin):
        solver.update({10: _step("e", "f")}, {"f": gtsam.Pose2(0.0, 0.0, 0.0)})
        solver.update({11: _step("f", "b", z=(-1.0, -1.0, -1.5), kind="loop")})
        solver.update(remove=[9])
        solver.update({12: _step("f", "c", z=(0.5, 0.5, 0.5), kind="loop")})
    ours, theirs = _estimates(s), _estimates(twin)
    assert max(np.abs(np.subtract(ours[k], theirs[k])).max() for k in ours) < 1e-9
    np.testing.assert_allclose(twin.marginal_covariance("f"), s.marginal_covariance("f"), rtol=0, atol=1e-12)


def test_an_error_that_shows_a_pose_is_one_line():
    """Found by the mutation run: gtsam's Pose2 repr ends with a line break, so a message showing
    one (checks.shown) broke in two: "got [('a', (0, 0, 0)\\n)] (list)"."""
    with pytest.raises(TypeError) as info:
        IncrementalSolver().update({0: _prior()}, [("a", gtsam.Pose2())])
    assert str(info.value).endswith("got [('a', (0, 0, 0))] (list)") and "\n" not in str(info.value)



class _CholeskyFailsOnce:
    """A Cholesky iSAM2 whose first update with factors throws as an indeterminate system does."""

    def __init__(self, isam):
        self.isam = isam

    def update(self, *args):
        self.isam.update(*args)
        if args and args[0].size():
            raise RuntimeError("Indeterminate linear system detected while working near variable 2 (Symbol: 2).")

    def __getattr__(self, name):
        return getattr(self.isam, name)


@pytest.mark.parametrize("skip", [3, 5])
def test_a_pickle_whose_rebuild_falls_back_to_qr_still_relinearizes_in_step(skip, monkeypatch):
    """Found by a review: when the rebuild's Cholesky factorization failed, the update rebuilt
    the copy with QR, unpadded, while its count said otherwise: it drifted again (2.6 after one
    update at skip 5). The rebuild starts over with QR, padded."""
    from mrslam.backend import solver as S

    s = _bent_chain(relinearize_skip=skip)
    s.update(_BENDING_LOOP)
    data = pickle.dumps(s)
    real = S._new_isam
    monkeypatch.setattr(S, "_new_isam", lambda t, k, qr: real(t, k, qr) if qr else _CholeskyFailsOnce(real(t, k, qr)))
    twin = pickle.loads(data)
    monkeypatch.setattr(S, "_new_isam", real)
    assert twin.factorization == "qr" and s.factorization == "cholesky"
    for solver in (s, twin):
        solver.update({10: _step("e", "f")}, {"f": gtsam.Pose2(0.0, 0.0, 0.0)})
        solver.update({11: _step("f", "b", z=(-1.0, -1.0, -1.5), kind="loop")})
    ours, theirs = _estimates(s), _estimates(twin)
    assert max(np.abs(np.subtract(ours[k], theirs[k])).max() for k in ours) < 1e-6  # QR and Cholesky round apart
