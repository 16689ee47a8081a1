"""Property tests (hypothesis) of the manager's promise for bad input (README, "Refused input changes nothing"):
"Bad input gets a clear error and leaves every piece of state exactly as it was. Nothing is lost."

Each property takes a manager after a few real submissions (synthetic park and Victoria Park, at several
points of the run), draws one corruption of the next local map of the stream (or of a propose_fusion
argument), and checks that

- the call raises the documented error type exactly, with a message naming the map and the field;
- ``snapshot(mgr)`` (tests/test_manager.py), the stored maps and the manager's pickle (every piece of its
  state, bit for bit) are as before;
- the good input afterwards gives the same report and state as a twin manager that never saw the bad one.

Examples are derandomized (the same ones every run). The base managers are built once per module and
copied with ``copy.deepcopy`` (exact) for each example. ``--hypothesis-show-statistics`` lists, per test,
the scenarios and sub-kinds of corruption the examples drew.

Two defects these tests found are kept at the end as regression tests (a to_next whose rotation is not one;
propose_fusion keeping a key of bool or float fields).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import pickle
import re
from decimal import Decimal
from fractions import Fraction
from types import SimpleNamespace

import gtsam
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from mrslam.backend.solver import as_xyt
from mrslam.config import default_config
from mrslam.errors import SubmitError, UnknownKeyError
from mrslam.keys import MapKey
from mrslam.localmap import LocalMap
from mrslam.manager import MAX_COORDINATE, MapManager
from mrslam.protocol import load_stream

from test_manager import _PoseLike, _manager_after, _tiny_map, snapshot

# (config, submissions made before the corrupted one): an empty manager, a young one (graphs not yet fused,
# cross-graph pairs waiting) and one 40 maps in (graph fusions, fused nodes, loop-closure chords, cycles)
SCENARIOS = [
    ("synthetic", 0), ("synthetic", 1), ("synthetic", 5), ("synthetic", 12), ("synthetic", 40),
    ("victoria_park", 0), ("victoria_park", 7), ("victoria_park", 40),
]
_ARRAY_FIELDS = ("to_next_covariance", "trees", "tree_covariances", "tree_ids", "trajectory")

# derandomize: the same examples on every run; no example database (nothing written next to the tests)
_SETTINGS = dict(derandomize=True, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])


@functools.lru_cache(maxsize=None)
def _stream(name):
    return load_stream(default_config(name))


@functools.lru_cache(maxsize=None)
def _base(name, n):
    """The manager after the stream's first ``n`` maps (never changed: examples work on deep copies)."""
    stream = _stream(name)
    if name == "victoria_park":
        return _manager_after(stream, n)
    mgr = MapManager(default_config(name), robots=stream.maps_by_robot.keys())
    for _, m in stream.order[:n]:
        mgr.submit(m)
    return mgr


def _report(report):
    """A StepReport's fields but its timings (wall-clock seconds differ from run to run)."""
    return {f.name: getattr(report, f.name) for f in dataclasses.fields(report) if f.name != "timings"}


@functools.lru_cache(maxsize=None)
def _twin(name, n):
    """What the next map of the stream does to a manager that never saw a bad one: (report, snapshot, maps)."""
    mgr = copy.deepcopy(_base(name, n))
    step, m = _stream(name).order[n]
    return _report(mgr.submit(m, step=step)), snapshot(mgr), _stored_maps(mgr)


def _stored_maps(mgr):
    """The manager's stored copies of the accepted maps, bit for bit (``snapshot`` sees only their keys and
    the trees they pool into landmarks)."""
    out = {}
    for k, m in mgr.maps.items():
        arrays = tuple((a.dtype.str, a.tobytes()) for a in (np.asarray(getattr(m, f)) for f in _ARRAY_FIELDS))
        out[str(k)] = (m.robot, m.index, m.key, tuple(as_xyt(m.to_next)), arrays, m.distance, m.pose_ids)
    return out


def _state(mgr):
    """Every piece of the manager's state, as bytes: its pickle (MapManager pickles its whole __dict__: tables,
    basis, counters, waiting pairs, each iSAM2's factors, estimates and linearization point, the region cache).
    The same manager pickles to the same bytes, so a refusal must leave them as they were; ``snapshot`` and
    ``_stored_maps`` come first only because their differences are readable."""
    return pickle.dumps(mgr)


# ------------------------------------------------------------------------------------------- drawing values
def _nonfinite():
    return st.sampled_from([np.nan, np.inf, -np.inf])


def _kind(draw, kinds, what):
    """One of ``kinds``, recorded as a hypothesis event (``--hypothesis-show-statistics`` shows the mix)."""
    kind = draw(st.sampled_from(kinds))
    event(f"{what}: {kind}")
    return kind


def _other_int(draw, lo, hi, avoid):
    """An integer of [lo, hi] other than ``avoid`` (no filter: nothing is rejected)."""
    if not lo <= avoid <= hi:
        return draw(st.integers(lo, hi))
    d = draw(st.integers(lo, hi - 1))
    return d + 1 if d >= avoid else d


def _two_rows(draw, k):
    """Two different rows of k >= 2."""
    i = draw(st.integers(0, k - 1))
    return i, _other_int(draw, 0, k - 1, i)


def _log_uniform(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False).map(lambda e: 10.0**e)


def _with_eigenvalues(draw, eigenvalues):
    """A symmetric matrix with these eigenvalues, in a random orthonormal basis."""
    n = len(eigenvalues)
    q, _ = np.linalg.qr(np.random.default_rng(draw(st.integers(0, 2**32 - 1))).normal(size=(n, n)))
    c = q @ np.diag(eigenvalues) @ q.T
    return 0.5 * (c + c.T)


def _bad_eigenvalues(draw, n, kind):
    """Eigenvalues of a symmetric covariance that check_conditioning must refuse, well away from its bounds."""
    if kind == "not positive definite":  # a clearly negative one (relative to the largest)
        rest = [draw(_log_uniform(-4, 1)) for _ in range(n - 1)]
        return [-max(rest) * draw(_log_uniform(-5, 0)), *rest]
    if kind == "tiny":  # smallest below MIN_VARIANCE 1e-12
        return [draw(_log_uniform(-40, -13)), *(draw(_log_uniform(-4, 0)) for _ in range(n - 1))]
    if kind == "huge":  # largest above MAX_VARIANCE 1e12
        return [draw(_log_uniform(13, 200)), *(draw(_log_uniform(-2, 2)) for _ in range(n - 1))]
    # condition number above MAX_CONDITION 1e10, eigenvalues within [1e-12, 1e12]
    hi, ratio = draw(_log_uniform(0, 11.5)), draw(_log_uniform(10.5, 12))
    return [hi / ratio, *(hi for _ in range(n - 1))]


MATRIX_KINDS = ("non-finite", "asymmetric", "not positive definite", "tiny", "huge", "condition")


def _bad_matrix(draw, good, what, kind=None):
    """``good`` (a symmetric n×n covariance) made invalid in the way ``kind`` (of MATRIX_KINDS; None: drawn) says:
    (matrix, regex of the check's message about ``what``)."""
    good = np.array(good, float)
    n = len(good)
    if kind is None:
        kind = _kind(draw, MATRIX_KINDS, "matrix")
    if kind == "non-finite":
        c = good.copy()
        i, j = draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1))
        c[i, j] = draw(_nonfinite())
        if draw(st.booleans()):
            c[j, i] = c[i, j]  # symmetric, still non-finite
        return c, rf"{what} has non-finite entries"
    if kind == "asymmetric":  # beyond the relative 1e-9 the symmetry test allows
        c = good.copy()
        i, j = draw(st.sampled_from([(i, j) for i in range(n) for j in range(n) if i != j]))
        c[i, j] += np.abs(good).max() * draw(_log_uniform(-7, 0)) * draw(st.sampled_from([-1.0, 1.0]))
        return c, rf"{what} is not symmetric"
    c = _with_eigenvalues(draw, _bad_eigenvalues(draw, n, kind))
    # rounding in the rotated basis may turn a tiny eigenvalue negative ("not positive definite" is right then),
    # and beside an eigenvalue of 1e200 it leaves the small ones anything; a condition number at its largest
    # (1e12) with a largest eigenvalue of 1 puts the smallest at MIN_VARIANCE, either side of it
    return c, rf"{what} is " + {
        "not positive definite": "not positive definite",
        "tiny": "(ill-conditioned: smallest eigenvalue|not positive definite)",
        "huge": "(implausibly large: largest eigenvalue|not positive definite|ill-conditioned)",
        "condition": "ill-conditioned: (condition number|smallest eigenvalue)",
    }[kind]


DTYPE_KINDS = ("complex", "bool", "text", "object", "ragged", "none")


def _bad_dtype(draw, good, kind=None):
    """``good`` as an array that is not of real numbers (complex, bool, text, objects) or not an array at all,
    the way ``kind`` (of DTYPE_KINDS; None: drawn) says."""
    good = np.asarray(good, float)
    if kind is None:
        kind = _kind(draw, DTYPE_KINDS, "dtype")
    return {
        "complex": lambda: good + 1j * draw(st.floats(-1, 1)),
        "bool": lambda: good > 0,
        "text": lambda: good.astype(str),
        "object": lambda: good.astype(object),
        "ragged": lambda: [list(row) for row in good.reshape(len(good), -1)] + [[1.0]],
        "none": lambda: None,
    }[kind]()


def _other_shape(draw, shape):
    """A shape other than ``shape`` (a dimension more, one less, one of them changed)."""
    kind = _kind(draw, ["extra axis", "one axis less", "changed"], "shape")
    if kind == "extra axis":
        return (*shape, draw(st.integers(1, 3))) if draw(st.booleans()) else (draw(st.integers(1, 3)), *shape)
    if kind == "one axis less":
        return shape[1:] if draw(st.booleans()) else shape[:-1]
    i = draw(st.integers(0, len(shape) - 1))
    new = _other_int(draw, 0, 5, shape[i])
    return (*shape[:i], new, *shape[i + 1 :])


def _resized(a, shape):
    """An array of ``shape`` holding the values of ``a`` (repeated or cut), so only the shape is wrong."""
    flat = np.asarray(a, float).ravel()
    size = int(np.prod(shape))
    values = np.resize(flat, size) if flat.size else np.ones(size)
    return values.reshape(shape)


# ------------------------------------------------------------------------------------------- corruptions
# Each builder takes (draw, next map, manager, stream) and gives (bad map or object, regex the message must
# match after "local map rR:I: "). The regex names the field (or the rule) at fault.
def _tree_row(draw, m):
    k = len(m.tree_ids)
    assume(k > 0)
    return draw(st.integers(0, k - 1))


def _to_next_nonfinite(draw, m, mgr, stream):
    xyt = list(as_xyt(m.to_next))
    xyt[draw(st.integers(0, 2))] = draw(_nonfinite())
    return dataclasses.replace(m, to_next=gtsam.Pose2(*xyt)), r"to_next has non-finite values"


def _to_next_far(draw, m, mgr, stream):
    r, a = MAX_COORDINATE * draw(_log_uniform(0.01, 300)), draw(st.floats(-np.pi, np.pi))
    pose = gtsam.Pose2(r * np.cos(a), r * np.sin(a), m.to_next.theta())
    return dataclasses.replace(m, to_next=pose), r"to_next translation .* m exceeds 1e\+06 m"


def _to_next_not_a_pose(draw, m, mgr, stream):
    value = draw(st.sampled_from([None, "pose", (1.0, 2.0, 0.0), [1.0, 2.0, 0.0], np.zeros(3), 3.0,
                                  gtsam.Point2(1, 2), _PoseLike()]))
    return dataclasses.replace(m, to_next=value), r"to_next must be a gtsam\.Pose2, got"


def _to_next_covariance_values(kind):
    def build(draw, m, mgr, stream):
        c, needle = _bad_matrix(draw, m.to_next_covariance, "to_next_covariance", kind)
        return dataclasses.replace(m, to_next_covariance=c), needle
    return build


def _to_next_covariance_shape(draw, m, mgr, stream):
    shape = _other_shape(draw, (3, 3))
    return dataclasses.replace(m, to_next_covariance=_resized(m.to_next_covariance, shape)), \
        rf"to_next_covariance has shape {re.escape(str(shape))}, expected \(3, 3\)"


def _dtype_of(field, needle, kind, needs_trees=False):
    """The map with array ``field`` not of real numbers (``kind`` of DTYPE_KINDS), and ``needle``; a field
    sized by the trees needs some (an empty bool or text array has no entry to refuse)."""
    def build(draw, m, mgr, stream):
        if needs_trees:
            assume(len(m.tree_ids) > 0)
        return dataclasses.replace(m, **{field: _bad_dtype(draw, getattr(m, field), kind)}), needle
    return build


def _trees_nonfinite(draw, m, mgr, stream):
    trees = np.array(m.trees, float)
    i = _tree_row(draw, m)
    trees[i, draw(st.integers(0, 1))] = draw(_nonfinite())
    return dataclasses.replace(m, trees=trees), rf"trees are not finite \(1 row, first row {i}:"


def _trees_far(draw, m, mgr, stream):
    trees = np.array(m.trees, float)
    r, a = MAX_COORDINATE * draw(_log_uniform(0.01, 300)), draw(st.floats(-np.pi, np.pi))
    trees[_tree_row(draw, m)] = (r * np.cos(a), r * np.sin(a))
    return dataclasses.replace(m, trees=trees), r"a tree lies more than 1e\+06 m from the map's reference"


def _trees_shape(draw, m, mgr, stream):
    k = len(m.tree_ids)
    shape = draw(st.sampled_from([(k, 3), (k, 1), (k,), (k, 2, 1), (1, k, 2)]))
    return dataclasses.replace(m, trees=_resized(m.trees, shape)), \
        rf"trees must be a \(k, 2\) array of numbers, got shape {re.escape(str(shape))}"


def _trees_count(draw, m, mgr, stream):  # (k', 2) trees for k tree ids: the ids no longer fit
    k = len(m.tree_ids)
    kk = _other_int(draw, 0, k + 3, k)
    return dataclasses.replace(m, trees=_resized(m.trees, (kk, 2))), rf"tree_ids must be k={kk} integers"


def _tree_covariance_values(kind):
    def build(draw, m, mgr, stream):
        i = _tree_row(draw, m)
        covs = np.array(m.tree_covariances, float)
        covs[i], needle = _bad_matrix(draw, covs[i], rf"tree_covariances\[{i}\] \(tree {int(m.tree_ids[i])}\)", kind)
        return dataclasses.replace(m, tree_covariances=covs), needle
    return build


def _tree_covariances_shape(draw, m, mgr, stream):
    k = len(m.tree_ids)
    shape = draw(st.sampled_from([(k, 2), (k, 3, 3), (k + 1, 2, 2), (k, 2, 2, 1), (k * 4,)]))
    return dataclasses.replace(m, tree_covariances=_resized(m.tree_covariances, shape)), \
        rf"tree_covariances must be \(k, 2, 2\) with k={k}, got {re.escape(str(shape))}"


def _tree_ids_negative(draw, m, mgr, stream):
    ids = np.array(m.tree_ids, np.int64)
    ids[_tree_row(draw, m)] = draw(st.integers(-(2**63), -1))
    return dataclasses.replace(m, tree_ids=ids), r"tree ids must be non-negative 64-bit integers"


def _tree_ids_repeated(draw, m, mgr, stream):
    assume(len(m.tree_ids) > 1)
    ids = np.array(m.tree_ids)
    i, j = _two_rows(draw, len(ids))
    ids[j] = ids[i]
    return dataclasses.replace(m, tree_ids=ids), r"repeated tree ids"


TREE_ID_KINDS = ("float", "bool", "text", "object", "2-d", "longer", "uint64 beyond int64")


def _tree_ids_type(kind):
    return lambda draw, m, mgr, stream: _bad_tree_ids(m, kind)


def _bad_tree_ids(m, kind):
    ids = np.asarray(m.tree_ids)
    k = len(ids)
    assume(k > 0)
    bad = {
        "float": lambda: ids.astype(float),  # integral values, but floats
        "bool": lambda: ids > ids.min(),
        "text": lambda: ids.astype(str),
        "object": lambda: ids.astype(object),
        "2-d": lambda: ids.reshape(k, 1),
        "longer": lambda: np.append(ids, ids.max() + 1),
        "uint64 beyond int64": lambda: ids.astype(np.uint64) + np.uint64(2**63),
    }[kind]()
    return dataclasses.replace(m, tree_ids=bad), \
        rf"(tree_ids must be k={k} integers, got shape|tree ids must be non-negative 64-bit integers)"


def _trajectory(draw, m, mgr, stream):
    traj = np.array(m.trajectory, float)
    p = len(traj)
    kind = _kind(draw, ["non-finite", "far", "shape", "empty", "dtype"], "trajectory")
    if kind == "non-finite":
        i = draw(st.integers(0, p - 1))
        traj[i, draw(st.integers(0, 2))] = draw(_nonfinite())
        return dataclasses.replace(m, trajectory=traj), rf"trajectory is not finite \(first row {i}:"
    if kind == "far":
        traj[draw(st.integers(0, p - 1)), draw(st.integers(0, 1))] = MAX_COORDINATE * draw(_log_uniform(0.01, 300))
        return dataclasses.replace(m, trajectory=traj), r"a trajectory pose lies more than 1e\+06 m"
    bad = {
        "shape": lambda: _resized(traj, draw(st.sampled_from([(p, 2), (p, 4), (p,), (p, 3, 1), (3 * p,)]))),
        "empty": lambda: np.zeros((0, 3)),
        "dtype": lambda: _bad_dtype(draw, traj),
    }[kind]()
    return dataclasses.replace(m, trajectory=bad), r"trajectory (must be a \(p, 3\) array of poses|is not an array)"


def _pose_ids(draw, m, mgr, stream):
    value = draw(st.sampled_from([(1,), (1, 2, 3), ("1", "2"), (1.5, 2), None, (True, 2), np.array([[0, 1], [2, 3]]),
                                  "12", (1, None)]))
    return dataclasses.replace(m, pose_ids=value), r"pose_ids must be two integers \(first, last pose id\), got"


def _distance(draw, m, mgr, stream):
    value = draw(st.one_of(
        st.sampled_from([np.nan, np.inf, -np.inf, np.float64(np.nan), "far", None, True, np.True_, 10**400,
                         complex(40.0, 0.0), [40.0], Decimal("40"), Fraction(80, 2)]),
        st.floats(max_value=-1e-300, allow_nan=False),  # negative (finite or -inf)
    ))
    return dataclasses.replace(m, distance=value), r"distance must be a finite number of metres >= 0, got"


def _robot_not_allowed(draw, m, mgr, stream):
    robots = sorted(stream.maps_by_robot)
    robot = draw(st.one_of(st.integers(max_value=0), st.integers(min_value=max(robots) + 1)))
    bad = dataclasses.replace(m, robot=robot, index=0, key=MapKey(robot, 0))
    known = re.escape(str(robots))
    return bad, (rf"(unknown robot {robot} \(known: {known}\)|robots are numbered from 1, got robot {robot}"
                 r"|robot and index numbers have at most 18 digits)")


def _robot_or_index_type(draw, m, mgr, stream):
    field = draw(st.sampled_from(["robot", "index"]))
    good = getattr(m, field)
    value = draw(st.sampled_from([float(good), str(good), None, bool(good), np.bool_(good), np.float64(good), [good]]))
    return dataclasses.replace(m, **{field: value}), r"robot and index must be integers"


def _key(draw, m, mgr, stream):
    kind = _kind(draw, ["other index", "other robot", "tuple", "string", "none", "float fields"], "key")
    if kind == "float fields":  # equal to the right key, but not of integers
        key = MapKey(float(m.robot), m.index) if draw(st.booleans()) else MapKey(m.robot, float(m.index))
        return dataclasses.replace(m, key=key), r"key fields must be integers"
    key = {
        "other index": lambda: MapKey(m.robot, _other_int(draw, m.index - 5, m.index + 5, m.index)),
        "other robot": lambda: MapKey(_other_int(draw, m.robot - 3, m.robot + 3, m.robot), m.index),
        "tuple": lambda: (m.robot, m.index),
        "string": lambda: str(m.key),
        "none": lambda: None,
    }[kind]()
    return dataclasses.replace(m, key=key), rf"key {re.escape(repr(key))} does not match robot/index"


def _resubmitted(draw, m, mgr, stream):
    n = len(mgr.maps)
    assume(n > 0)
    old = stream.order[draw(st.integers(0, n - 1))][1]
    if draw(st.booleans()):  # the map itself, or an equal copy
        old = copy.deepcopy(old)
    return old, rf"repeated index {old.index}, expected index \d+ of robot {old.robot}"


def _skips_ahead(draw, m, mgr, stream):
    robot = draw(st.sampled_from(sorted(stream.maps_by_robot)))
    expected = sum(1 for k in mgr.maps if k.robot == robot)
    index = expected + draw(st.integers(1, 10**6))
    bad = dataclasses.replace(m, robot=robot, index=index, key=MapKey(robot, index))
    return bad, rf"out-of-order index {index}, expected index {expected} of robot {robot}"


def _negative_index(draw, m, mgr, stream):
    index = draw(st.integers(max_value=-1))
    bad = dataclasses.replace(m, index=index, key=MapKey(m.robot, index))
    return bad, rf"map indices are numbered from 0, got index {index}"


def _bool_among_numbers(draw, m, mgr, stream):
    """One entry of a numeric field, given as nested lists, is a bool: numpy read the lists
    as numbers (True as 1), and the map was accepted."""
    fields = ["to_next_covariance", "trajectory"] + (["trees", "tree_covariances", "tree_ids"] if len(m.tree_ids) else [])
    name = draw(st.sampled_from(fields))
    lists = np.asarray(getattr(m, name)).tolist()
    flat = lists
    while isinstance(flat[0], list):
        flat = flat[draw(st.integers(0, len(flat) - 1))]
    flat[draw(st.integers(0, len(flat) - 1))] = draw(st.sampled_from([True, False, np.True_]))
    return dataclasses.replace(m, **{name: lists}), rf"{name} holds a bool among its numbers \(True is not 1 here\)"


def _robot_or_index_too_large(draw, m, mgr, stream):
    big = draw(st.one_of(st.integers(10**18, 10**30), st.just(10**5000)))  # 10**5000: str() of it fails
    field = draw(st.sampled_from(["robot", "index"]))
    values = {"robot": m.robot, "index": m.index, field: big}
    bad = dataclasses.replace(m, **values, key=MapKey(values["robot"], values["index"]))
    return bad, r"robot and index numbers have at most 18 digits \(at most 999,999,999,999,999,999\)"


def _not_a_local_map(draw, m, mgr, stream):
    value = draw(st.sampled_from([
        None, str(m.key), m.key, (m.robot, m.index), dict(vars(m)), SimpleNamespace(**vars(m)), [m],
    ]))
    return value, rf"submit expects a LocalMap, got {type(value).__name__}"


CORRUPTIONS = {
    "to_next non-finite": _to_next_nonfinite,
    "to_next beyond MAX_COORDINATE": _to_next_far,
    "to_next not a Pose2": _to_next_not_a_pose,
    "pose_ids": _pose_ids,
    **{f"to_next_covariance {kind}": _to_next_covariance_values(kind) for kind in MATRIX_KINDS},
    "to_next_covariance shape": _to_next_covariance_shape,
    **{f"to_next_covariance dtype {kind}": _dtype_of(
        "to_next_covariance", r"to_next_covariance (must be a \(3, 3\) array of real numbers|is not an array)", kind)
       for kind in DTYPE_KINDS},
    "trees non-finite": _trees_nonfinite,
    "tree beyond MAX_COORDINATE": _trees_far,
    "trees shape": _trees_shape,
    "trees count": _trees_count,
    **{f"trees dtype {kind}": _dtype_of("trees", r"trees (must be a \(k, 2\) array of numbers|is not an array)", kind,
                                        needs_trees=True) for kind in DTYPE_KINDS},
    **{f"tree covariance {kind}": _tree_covariance_values(kind) for kind in MATRIX_KINDS},
    "tree_covariances shape": _tree_covariances_shape,
    **{f"tree_covariances dtype {kind}": _dtype_of(
        "tree_covariances", r"tree_covariances (must be a \(k, 2, 2\) array of real numbers|is not an array)", kind,
        needs_trees=True) for kind in DTYPE_KINDS},
    "negative tree id": _tree_ids_negative,
    "repeated tree id": _tree_ids_repeated,
    **{f"tree_ids {kind}": _tree_ids_type(kind) for kind in TREE_ID_KINDS},
    "trajectory": _trajectory,
    "distance": _distance,
    "robot not allowed": _robot_not_allowed,
    "robot or index not an integer": _robot_or_index_type,
    "key": _key,
    "resubmitted map": _resubmitted,
    "index skips ahead": _skips_ahead,
    "negative index": _negative_index,
    "not a LocalMap": _not_a_local_map,
    "bool among numbers": _bool_among_numbers,
    "robot or index beyond 18 digits": _robot_or_index_too_large,
}


def _where(bad):
    """The start of a refused map's message: ``local map rR:I: `` (robot and index as the map gives them)."""
    if not isinstance(bad, LocalMap):
        return ""
    return re.escape(f"local map {MapKey(bad.robot, bad.index)}: ")  # r1:5, or a repr where the fields are no ints


def _check_refused_and_unchanged(name, n, mgr, call, pattern):
    """``call()`` raises SubmitError matching ``pattern``; the manager is as before; the next map then gives
    what it gives a twin that never saw the bad input."""
    before, maps_before, state_before = snapshot(mgr), _stored_maps(mgr), _state(mgr)
    with pytest.raises(SubmitError) as info:
        call()
    assert type(info.value) is SubmitError, type(info.value)
    assert re.search(pattern, str(info.value)), f"{str(info.value)!r} does not match {pattern!r}"
    assert "\n" not in str(info.value)
    assert snapshot(mgr) == before
    assert _stored_maps(mgr) == maps_before
    assert _state(mgr) == state_before
    step, good = _stream(name).order[n]
    report = mgr.submit(good, step=step)
    twin_report, twin_snapshot, twin_maps = _twin(name, n)
    assert _report(report) == twin_report
    assert snapshot(mgr) == twin_snapshot
    assert _stored_maps(mgr) == twin_maps


# --------------------------------------------------------------------------------------------- properties
# Protects: every kind of corrupted local map is refused up front with a SubmitError that names the map and
# the field; the refusal changes nothing (snapshot, stored maps, pickle), and the good map afterwards does exactly
# what it does to a manager that never saw the bad one (same report, same state).
@pytest.mark.parametrize("corruption", sorted(CORRUPTIONS))
@settings(max_examples=8, **_SETTINGS)
@given(data=st.data())
def test_a_corrupted_local_map_is_refused_and_changes_nothing(corruption, data):
    name, n = data.draw(st.sampled_from(SCENARIOS), label="scenario")
    event(f"scenario: {name} after {n}")
    mgr = copy.deepcopy(_base(name, n))
    stream = _stream(name)
    nxt = stream.order[n][1]
    # LocalMap itself checks nothing (a plain frozen dataclass): dataclasses.replace builds any corruption,
    # and submit is where it must be caught
    bad, needle = CORRUPTIONS[corruption](data.draw, nxt, mgr, stream)
    step = data.draw(st.sampled_from([-1, stream.order[n][0], np.int64(7)]), label="step")
    _check_refused_and_unchanged(name, n, mgr, lambda: mgr.submit(bad, step=step), "^" + _where(bad) + needle)


# Protects: a step that is not an integer >= -1 is refused before the map is looked at (even a good map),
# named with its value, and changes nothing.
@settings(max_examples=40, **_SETTINGS)
@given(
    scenario=st.sampled_from(SCENARIOS),
    step=st.one_of(
        st.integers(max_value=-2),
        st.floats(),  # 2.0 too: a float is not a step
        st.sampled_from([True, False, np.True_, np.bool_(False), None, "3", b"3", 2 + 0j, Fraction(4, 1), Decimal(5),
                         np.float64(3.0), np.int64(-2), [1], (1,)]),
    ),
)
def test_a_bad_step_is_refused_and_changes_nothing(scenario, step):
    name, n = scenario
    mgr = copy.deepcopy(_base(name, n))
    nxt = _stream(name).order[n][1]
    pattern = (
        rf"^submit: step must be an integer >= -1 \(the protocol step; -1 outside one\), got {re.escape(repr(step))}$"
    )
    _check_refused_and_unchanged(name, n, mgr, lambda: mgr.submit(nxt, step=step), pattern)


# ---------------------------------------------------------------------------------------- propose_fusion
_PROPOSAL_SCENARIOS = [s for s in SCENARIOS if s[1] >= 5]
_GOOD_COVARIANCE = np.diag([0.1, 0.1, 0.01]) ** 2


def _good_proposal(mgr, a, b):
    """A well-formed proposal a–b: the current estimate of aTb within one graph, any pose across graphs."""
    if mgr.root_of(a) == mgr.root_of(b):
        measured = mgr.estimate(a).between(mgr.estimate(b))
    else:
        measured = gtsam.Pose2(3.0, -4.0, 0.5)
    return measured, _GOOD_COVARIANCE


PROPOSAL_KINDS = (
    "unknown key", "not a key", "malformed key string", "same map", "measured non-finite", "measured far",
    "measured shape", "measured dtype", *(f"covariance {kind}" for kind in MATRIX_KINDS), "covariance shape",
    "covariance dtype",
)


def _bad_proposal(draw, mgr, a, b, kind):
    """propose_fusion(a, b, measured, covariance) with one bad argument, the way ``kind`` (of PROPOSAL_KINDS)
    says: (args, error type, regex of the message)."""
    measured, cov = _good_proposal(mgr, a, b)
    where = re.escape(f"propose_fusion {a}–{b}: ")
    swap = draw(st.booleans())  # the bad key first or second

    def keys(bad_key):
        return (bad_key, b) if swap else (a, bad_key)

    if kind == "unknown key":
        robots = {k.robot for k in mgr.maps}
        robot = draw(st.sampled_from(sorted(robots)))
        key = MapKey(robot, sum(1 for k in mgr.maps if k.robot == robot) + draw(st.integers(0, 100)))
        if draw(st.booleans()):
            key = str(key)
        return (*keys(key), measured, cov), UnknownKeyError, rf"^map {re.escape(str(key))} has not been submitted$"
    if kind == "not a key":
        key = draw(st.sampled_from([None, 5, 1.5, (a.robot, a.index), [a.robot, a.index], b"r1:0"]))
        needle = r"is not a map key \(a MapKey, or a string such as 'r1:5'\)$"
        return (*keys(key), measured, cov), UnknownKeyError, needle
    if kind == "malformed key string":
        text = draw(st.sampled_from(["r1-5", "", "r", "r1:", "x1:0", "r1:0:0", "r1:" + "9" * 19, "r١:٠"]))
        return (*keys(text), measured, cov), ValueError, r"^not a map key: "
    if kind == "same map":
        twice = draw(st.sampled_from([a, str(a), f" r{a.robot} : {a.index} "]))
        return (a, twice, measured, cov), ValueError, rf"^propose_fusion: a map cannot fuse with itself \({a}\)$"
    if kind.startswith("measured"):
        z = np.array(as_xyt(measured))
        if kind == "measured non-finite":
            z[draw(st.integers(0, 2))] = draw(_nonfinite())
            bad = z if draw(st.booleans()) else z.tolist()
        elif kind == "measured far":
            r, t = MAX_COORDINATE * draw(_log_uniform(0.01, 300)), draw(st.floats(-np.pi, np.pi))
            bad = np.array([r * np.cos(t), r * np.sin(t), z[2]])
            return (a, b, bad, cov), ValueError, "^" + where + r"measured translation exceeds 1e\+06 m$"
        elif kind == "measured shape":
            bad = _resized(z, _other_shape(draw, (3,)))
        else:
            bad = _bad_dtype(draw, z)
        needle = r"measured must be a gtsam\.Pose2 or a finite \(x, y, theta\), got"
        return (a, b, bad, cov), ValueError, "^" + where + needle
    if kind.removeprefix("covariance ") in MATRIX_KINDS:
        bad, needle = _bad_matrix(draw, cov, "covariance", kind.removeprefix("covariance "))
        return (a, b, measured, bad), ValueError, "^" + where + needle
    if kind == "covariance shape":
        shape = _other_shape(draw, (3, 3))
        return (a, b, measured, _resized(cov, shape)), ValueError, \
            "^" + where + rf"covariance has shape {re.escape(str(shape))}, expected \(3, 3\)$"
    bad = _bad_dtype(draw, cov)
    return (a, b, measured, bad), ValueError, "^" + where + r"covariance must be a \(3, 3\) array of real numbers, got"


def _candidate(c):
    """A FusionCandidate as comparable values (its chi2 a float computed the same way in both managers)."""
    return dataclasses.asdict(c)


# Protects: a malformed proposal (unknown or malformed key, the same map twice, bad measurement or covariance)
# raises the documented error type (UnknownKeyError / ValueError, not a GraphError from inside the
# transaction) naming the argument, changes nothing, and the good proposal afterwards gives the same
# candidate and state as on a twin that never saw the bad one.
@pytest.mark.parametrize("kind", PROPOSAL_KINDS)
@settings(max_examples=8, **_SETTINGS)
@given(data=st.data())
def test_a_malformed_proposal_is_refused_and_changes_nothing(kind, data):
    name, n = data.draw(st.sampled_from(_PROPOSAL_SCENARIOS), label="scenario")
    event(f"scenario: {name} after {n}")
    base = _base(name, n)
    keys = list(base.maps)
    i, j = _two_rows(data.draw, len(keys))
    a, b = keys[i], keys[j]
    mgr = copy.deepcopy(base)
    args, error, pattern = _bad_proposal(data.draw, mgr, a, b, kind)
    before, maps_before, state_before = snapshot(mgr), _stored_maps(mgr), _state(mgr)
    with pytest.raises(error) as info:
        mgr.propose_fusion(*args)
    assert type(info.value) is error, type(info.value)
    assert re.search(pattern, str(info.value)), f"{str(info.value)!r} does not match {pattern!r}"
    assert snapshot(mgr) == before and _stored_maps(mgr) == maps_before
    assert _state(mgr) == state_before
    twin = copy.deepcopy(base)
    good = _good_proposal(mgr, a, b)
    assert _candidate(mgr.propose_fusion(a, b, *good)) == _candidate(twin.propose_fusion(a, b, *good))
    assert snapshot(mgr) == snapshot(twin)


# ------------------------------------------------------------------------------ defects these tests found
def _pose_with_rotation(x, y, c, s):
    """A Pose2 whose rotation matrix is [[c, -s], [s, c]] as given (not normalised): what Pose2.deserialize,
    and so pickle, makes of a corrupted archive. Its theta() (atan2(s, c)) is finite whatever c and s are."""
    p = gtsam.Pose2()
    archive = f"22 serialization::archive 20 1 0\n0 0 0 {float(x)!r} {float(y)!r} 1 0\n1 {float(c)!r} {float(s)!r}\n"
    p.deserialize(archive)
    return p


# Regression (found by these tests): _validate read to_next through x(), y(), theta() only, then stored the
# caller's Pose2 bit for bit. A to_next whose rotation is not a rotation (c = s = 0; also c = s = 1e200, or
# 1e-300) was accepted, and then every later map of that robot was refused: its branch's initial value was not
# finite ("the initial value of key r1:4 is not finite") or iSAM2 met an indeterminate system.
@pytest.mark.parametrize("c, s", [(0.0, 0.0), (1e200, 1e200), (1e-300, 0.0), (0.6, 0.8 + 1e-5)])
def test_a_to_next_that_is_not_a_rigid_motion_is_refused(c, s):
    name, n = "synthetic", 12
    mgr = copy.deepcopy(_base(name, n))
    order = _stream(name).order
    nxt = order[n][1]
    bad = dataclasses.replace(nxt, to_next=_pose_with_rotation(nxt.to_next.x(), nxt.to_next.y(), c, s))
    before = snapshot(mgr)
    with pytest.raises(SubmitError, match=r"^local map r1:3: to_next is not a rigid motion: its rotation has cos, sin"):
        mgr.submit(bad)
    assert snapshot(mgr) == before
    for _, m in order[n : n + 8]:  # the robot goes on
        mgr.submit(m)


# Regression (found by these tests): propose_fusion took any key equal to a submitted one and kept it as given.
# MapKey(True, 0.0) == MapKey(1, 0) (submit refuses such keys: "key fields must be integers"), so
# propose_fusion(MapKey(True, 0.0), ...) was accepted; the candidate reported a=MapKey(robot=True, index=0.0),
# the loop-closure factor stored in the manager had that key, and export_g2o then failed for the whole manager
# ("key MapKey(robot=True, index=0.0) has no vertex id"). Now such a key is refused, and numpy integers become ints.
def test_propose_fusion_refuses_keys_of_bool_or_float_fields_and_keeps_ints(tmp_path):
    mgr = copy.deepcopy(_base("synthetic", 12))
    a, b = MapKey(1, 0), MapKey(1, 2)
    measured = mgr.estimate(a).between(mgr.estimate(b))
    before = snapshot(mgr)
    for odd in (MapKey(True, 0), MapKey(1, 0.0), MapKey(1.0, 0)):
        assert odd == a
        with pytest.raises(UnknownKeyError, match=re.escape(f"{odd!r} is not a map key: its robot and index must be integers")):
            mgr.propose_fusion(odd, b, measured, _GOOD_COVARIANCE)
        assert snapshot(mgr) == before
    candidate = mgr.propose_fusion(MapKey(np.int64(1), np.int64(0)), b, measured, _GOOD_COVARIANCE)
    assert type(candidate.a.robot) is int and type(candidate.a.index) is int, candidate.a
    for f in mgr.factors.values():
        for k in (f.a, f.b):
            assert k is None or (type(k.robot) is int and type(k.index) is int), (f.kind, k)
    mgr.export_g2o(tmp_path / "map.g2o")


# --- from a mutation run on this session's commits: each test kills a mutant the suite let live
# kills manager.py:76 ROTATION_TOL tightened (1e-12 passed every test): a rotation stored in single precision
# (cos, sin each rounded to float32: unit length to ~1e-8, not 1e-15) is a rotation and is accepted;
# one off unit length by 4e-6 is not
def test_a_to_next_rotation_in_single_precision_is_accepted():
    theta = 0.3
    c, s = float(np.float32(np.cos(theta))), float(np.float32(np.sin(theta)))
    assert 1e-12 < abs(np.hypot(c, s) - 1.0) < 1e-7
    near = _pose_with_rotation(1.0, 0.0, c, s)
    far = _pose_with_rotation(1.0, 0.0, c * (1 + 4e-6), s * (1 + 4e-6))
    mgr = MapManager(SimpleNamespace(), robots=[1])
    with pytest.raises(SubmitError) as info:
        mgr.submit(dataclasses.replace(_tiny_map(1, 0, [[1.0, 2.0]], 0.01), to_next=far))
    norm = np.hypot(c * (1 + 4e-6), s * (1 + 4e-6))
    assert str(info.value) == (  # review: the norm printed as "1", "not 1"
        f"local map r1:0: to_next is not a rigid motion: its rotation has cos, sin = {c * (1 + 4e-6):.6g}, "
        f"{s * (1 + 4e-6):.6g} (norm {float(norm):.7g}, not within 1e-06 of 1)")
    assert snapshot(mgr)["maps"] == []
    mgr.submit(dataclasses.replace(_tiny_map(1, 0, [[1.0, 2.0]], 0.01), to_next=near))
    mgr.submit(_tiny_map(1, 1, [[1.0, 2.0]], 0.01))  # the next map goes on from it
    assert sorted(map(str, mgr.maps)) == ["r1:0", "r1:1"]
    assert abs(mgr.estimate(MapKey(1, 1)).theta() - theta) < 1e-6
