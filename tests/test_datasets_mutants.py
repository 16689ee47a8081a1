"""Tests from a mutation run of the data sets (synthetic, victoria, dataset, se2) and mcb.random_graphs:
each kills a mutant the suite let live.

Every test names the mutant it kills; each fails on that mutant and passes on the code as it is
(three pin defects the run found, fixed with them: they fail on the code before the fix).
"""

from __future__ import annotations

import math

import gtsam
import networkx as nx
import numpy as np
import pytest

from mrslam.datasets import Dataset, make_observations, read_dataset, se2, synthetic_park
from mrslam.datasets.dataset import MAX_ID
from mrslam.datasets.synthetic import poses_problem
from mrslam.errors import DataError
from test_datasets import _toy  # the arguments of a small valid Dataset


# --- synthetic park ---------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs, name", [
    ({"size": (160.0, 120.0, 5.0)}, "size"),
    ({"odometry_sigmas": (0.02, 0.01, 0.004, 0.1)}, "odometry_sigmas"),
])
def test_one_number_too_many_is_refused_naming_the_argument(kwargs, name):
    # kills datasets/synthetic.py:109 `len(items) != n` -> `len(items) < n` (a third size or a fourth
    # sigma gave a bare "too many values to unpack" or numpy's broadcast error, naming nothing)
    with pytest.raises(ValueError, match=rf"^synthetic_park: {name} must be \d finite numbers > 0"):
        synthetic_park(robots=1, distance=20.0, **kwargs)


def test_a_size_given_as_bytes_is_refused():
    # kills datasets/synthetic.py:106 `isinstance(v, (str, bytes))` -> `isinstance(v, str)` (bytes are
    # iterable ints: b"\xa0x" was a park of 160 x 120 m)
    with pytest.raises(ValueError, match=r"^synthetic_park: size must be 2 finite numbers > 0"):
        synthetic_park(robots=1, distance=20.0, size=bytes([160, 120]))


def test_the_integer_messages_state_the_bound_that_holds():
    # kills datasets/synthetic.py:119 `if low == 1` -> `if low == 0` (seed, which may be 0, was said to
    # need "a positive integer"; observe_every's message lost its "positive")
    with pytest.raises(ValueError, match=r"^synthetic_park: seed must be an integer >= 0, got -1$"):
        synthetic_park(seed=-1)
    with pytest.raises(ValueError, match=r"^synthetic_park: observe_every must be a positive integer, got -2$"):
        synthetic_park(observe_every=-2)


def test_observe_every_of_zero_is_refused_naming_it():
    # kills datasets/synthetic.py:258 `_integer("observe_every", observe_every, 1)` -> `..., 0)` (0 passed
    # the check and failed in numpy's arange: "ZeroDivisionError: division by zero", naming nothing)
    with pytest.raises(ValueError, match=r"^synthetic_park: observe_every must be a positive integer, got 0$"):
        synthetic_park(robots=1, distance=20.0, observe_every=0)


def test_a_distance_under_half_a_step_still_gives_one_step():
    # kills datasets/synthetic.py:282 `max(1, int(round(...)))` -> `max(0, ...)` (a run of one pose:
    # a DataError "needs at least 2 poses", where the docstring promises max(1, round(d / s)) + 1 poses)
    park = synthetic_park(robots=1, distance=0.4)
    assert park.runs[0].num_poses == 2 and park.true_poses[0].shape == (2, 3)


def test_the_number_of_steps_is_rounded_as_poses_problem_counts_it():
    # kills datasets/synthetic.py:282 `int(round(distance / step_length))` -> `int(distance / step_length)`
    # (truncated: 10.6 m gave 11 poses, not the max(1, round(10.6)) + 1 = 12 the docs and the limit check count)
    assert synthetic_park(robots=1, distance=10.6).runs[0].num_poses == 12
    assert synthetic_park(robots=1, distance=21.4, step_length=2.0).runs[0].num_poses == 12


def test_a_detection_probability_of_one_is_taken_by_synthetic_park():
    # kills datasets/synthetic.py:269 `detection_probability > 1` -> `>= 1` (the documented bound (0, 1] itself
    # was refused by the generator; the config test only reads the setting)
    assert synthetic_park(robots=1, distance=20.0, detection_probability=1.0).robots == 1


def test_more_trees_than_a_chunk_of_pairs_still_build():
    # kills datasets/synthetic.py:302 `max(1, _PAIRS_PER_CHUNK // ...)` -> `_PAIRS_PER_CHUNK // ...` (with more
    # than 2**18 trees, within MAX_TREES, a chunk of 0 poses: "range() arg 3 must not be zero")
    park = synthetic_park(robots=1, trees=300_000, distance=3.0, observe_every=1)
    assert park.runs[0].num_poses == 4 and len(park.runs[0].observations) > 0


def _sightings_from_truth(park, run_index, sensor_range, field_of_view):
    """The (pose, tree) pairs the truth says are visible: 0.5 m < range < sensor_range, |bearing| <= fov / 2."""
    true = park.true_poses[run_index]
    trees = np.c_[park.true_trees, np.zeros(len(park.true_trees))]
    local = se2.between(true[:, None, :], trees[None])
    rng = np.hypot(local[..., 0], local[..., 1])
    bearing = np.arctan2(local[..., 1], local[..., 0])
    p, t = np.nonzero((rng < sensor_range) & (rng > 0.5) & (np.abs(bearing) <= field_of_view / 2.0))
    return set(zip(p.tolist(), park.tree_ids[t].tolist()))


def test_with_certain_detection_the_sightings_are_exactly_the_visible_trees():
    # kills datasets/synthetic.py:309 ` & (rng_c > 0.5)` dropped (trees within half a metre, whose bearing a
    # real sensor cannot give, were reported); and checks the whole visibility rule against the ground truth
    kwargs = dict(robots=2, seed=4, trees=3000, distance=150.0, observe_every=1, detection_probability=1.0,
                  sensor_range=12.0, field_of_view=2.0)
    park = synthetic_park(**kwargs)
    for r, run in enumerate(park.runs):
        seen = set(zip(run.observations["pose"].tolist(), run.observations["tree"].tolist()))
        assert seen == _sightings_from_truth(park, r, 12.0, 2.0)


def test_bearings_are_wrapped_with_a_full_circle_field_of_view():
    # kills datasets/synthetic.py:315 `se2.wrap_angle(bearing_seen + noise)` -> `bearing_seen + noise` (with
    # field_of_view = 2 pi, trees behind the robot got bearings beyond +-pi, unlike the reader's atan2)
    park = synthetic_park(robots=2, seed=1, distance=200.0, field_of_view=2 * np.pi, bearing_sigma=0.2)
    bearing = np.concatenate([run.observations["bearing"] for run in park.runs])
    assert np.abs(bearing).max() > 3.0  # some trees are behind the robot
    assert np.all((bearing > -np.pi) & (bearing <= np.pi))


def _normal_cdf(z):
    return 0.5 * (1.0 + np.vectorize(math.erf)(np.asarray(z) / math.sqrt(2.0)))


def test_ranges_that_would_be_negative_are_redrawn_from_the_true_range():
    # kills datasets/synthetic.py:319 `range_seen[bad] + noise` -> `ranges[bad] + noise` (the redraw walked on
    # from the refused draw: close trees' ranges were biased low, not the truncated Gaussian of the model).
    # Each range, through the CDF of N(true range, sigma) truncated to (0, inf), must be uniform on (0, 1).
    sigma = 3.0
    park = synthetic_park(robots=2, seed=2, trees=8000, distance=200.0, observe_every=1, sensor_range=4.0,
                          range_sigma=sigma)
    trees = park.tree_positions()
    u = []
    for run, true in zip(park.runs, park.true_poses):
        obs = run.observations
        where = np.array([trees[int(t)] for t in obs["tree"]])
        r = np.hypot(*se2.between(true[obs["pose"]], np.c_[where, np.zeros(len(where))])[:, :2].T)
        below = _normal_cdf(-r / sigma)
        u.append((_normal_cdf((obs["range"] - r) / sigma) - below) / (1.0 - below))
    u = np.sort(np.concatenate(u))
    assert len(u) > 2000
    ks = np.max(np.abs(u - (np.arange(1, len(u) + 1) - 0.5) / len(u)))
    assert ks < 1.63 / math.sqrt(len(u)), ks  # the 1 % Kolmogorov-Smirnov bound


def test_the_ground_truth_is_read_only():
    # kills datasets/synthetic.py:334, 337 and 338 (the `setflags(write=False)` of the true poses, the true
    # trees and the tree ids dropped: a caller could edit the truth every later evaluation scores against)
    park = synthetic_park(robots=2, seed=1, distance=20.0)
    for a in (*park.true_poses, park.true_trees, park.tree_ids):
        assert not a.flags.writeable
        with pytest.raises(ValueError):
            a[0] = a[-1]


def test_each_runs_source_names_its_robot():
    # kills datasets/synthetic.py:327 `robot {r}` -> `robot {r - 1}` (a data error about robot 2's run
    # would have named robot 1)
    park = synthetic_park(robots=2, seed=5, distance=20.0)
    assert [run.source for run in park.runs] == [
        "synthetic_park(robots=2, seed=5), robot 1", "synthetic_park(robots=2, seed=5), robot 2"]
    assert [run.name for run in park.runs] == ["synthetic-r1", "synthetic-r2"]


def _true_turns(park):
    return [np.abs(se2.wrap_angle(np.diff(truth[:, 2]))) for truth in park.true_poses]


def test_the_drive_turns_at_most_0_3_rad_a_step():
    # kills datasets/synthetic.py:173 `float(np.clip(omega, -0.3, 0.3))` -> `float(omega)` (after a turn back
    # from the edge the random turn rate could exceed its bound; here up to 0.31 rad a step)
    park = synthetic_park(robots=4, seed=0, trees=1, distance=1500.0, size=(60.0, 50.0))
    assert max(turn.max() for turn in _true_turns(park)) <= 0.3 + 1e-12


def test_poses_problem_counts_exactly_below_1e18_poses():
    # kills datasets/synthetic.py:144 `poses < 10**18` -> `poses < 10**15` (a count that float still holds
    # exactly, 10**17 + 1, was printed as "about 1e+17")
    assert "gives 100,000,000,000,000,001 poses per robot" in poses_problem(1e17, 1.0)
    assert "gives about 1e+18 poses per robot" in poses_problem(1e18, 1.0)


# --- Victoria Park reader ---------------------------------------------------------------------

_ODO = "ODOMETRY 0 1 1.0 0.0 0.0 1e-4 0 0 1e-4 0 1e-4"
_LM = "LANDMARK 1 2 3.0 4.0 0.4 0 0.4"


def _write(tmp_path, lines, name="run.txt"):
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return p


def _refused(path) -> str:
    with pytest.raises(DataError) as info:
        read_dataset(path)
    return str(info.value)


def test_ids_up_to_max_id_are_read(tmp_path):
    # kills datasets/victoria.py:133 `0 <= v <= MAX_ID` -> `0 <= v < MAX_ID` (2**56 - 1, the largest
    # index gtsam's Symbol holds and the bound Dataset itself accepts, was refused)
    path = _write(tmp_path, [f"ODOMETRY 0 {MAX_ID} 1.0 0.0 0.0 1e-4 0 0 1e-4 0 1e-4",
                             f"LANDMARK {MAX_ID} {MAX_ID - 1} 3.0 4.0 0.4 0 0.4"])
    d = read_dataset(path)
    assert d.pose_ids.tolist() == [0, MAX_ID] and d.observations["tree"].tolist() == [MAX_ID - 1]


@pytest.mark.parametrize("covariance, words", [
    ("1e-4 0 0 1e-4 0 0", "ODOMETRY covariance is not positive definite"),  # a zero eigenvalue
    # condition 1e11, smallest eigenvalue exactly at the accepted bound: "ill-conditioned", not "outside"
    ("1e-12 0 0 0.1 0 0.1", "ODOMETRY covariance is too ill-conditioned to solve with (condition number 1e+11 > 1e+10)"),
])
def test_an_odometry_covariance_is_refused_for_the_reason_that_holds(tmp_path, covariance, words):
    # kills datasets/victoria.py:143 `eigenvalues[0] <= 0.0` -> `< 0.0` (a singular matrix was said to have
    # "eigenvalues 0..0.0001, outside [1e-12, 1e+12]") and victoria.py:145 `eigenvalues[0] < lo` -> `<= lo`
    # (an eigenvalue on the bound was called outside it, hiding the real problem, the condition number)
    path = _write(tmp_path, [f"ODOMETRY 0 1 1.0 0.0 0.0 {covariance}"])
    assert _refused(path) == f"{path}:1: {words}"


@pytest.mark.parametrize("covariance", [
    "1e-12 0 0 1e-12 0 1e-12",  # every eigenvalue on the lower bound
    "1e12 0 0 1e12 0 1e12",  # on the upper bound
    "1e-2 0 0 1e-2 0 1e8",  # condition number exactly MAX_CONDITION
])
def test_odometry_covariances_on_the_bounds_are_read(tmp_path, covariance):
    # kills datasets/victoria.py:335 `eig[:, 0] < lo` -> `<= lo`, `eig[:, -1] > hi` -> `>= hi` and
    # `eig[:, -1] > MAX_CONDITION * eig[:, 0]` -> `>=` (the closed range [1e-12, 1e12] and "at most" 1e10
    # of the docs: a file on a bound was refused, as "ODOMETRY covariance None")
    d = read_dataset(_write(tmp_path, [f"ODOMETRY 0 1 1.0 0.0 0.0 {covariance}"]))
    assert d.num_poses == 2


def test_a_landmark_variance_on_the_lower_bound_is_read(tmp_path):
    # kills datasets/victoria.py:309 `not lo <= vxx <= hi` -> `not lo < vxx <= hi` (vxx = 1e-12, inside the
    # closed range the message itself prints, was refused)
    d = read_dataset(_write(tmp_path, [_ODO, "LANDMARK 1 2 3.0 4.0 1e-12 0 1e-12"]))
    assert d.observations["range_sigma"].tolist() == [1e-6]


def test_a_comment_needs_no_space_after_the_hash(tmp_path):
    # kills datasets/victoria.py:264 `tokens[0].startswith("#")` -> `tokens[0] == "#"` (a line "#comment"
    # was an unknown line type; the docs say lines starting with # are skipped)
    d = read_dataset(_write(tmp_path, ["#comment", "#", "   # indented", _ODO, "#LANDMARK 1 2 3 4 0.4 0 0.4"]))
    assert d.num_poses == 2 and len(d.observations) == 0


@pytest.mark.parametrize("line, words", [
    (_ODO + " 7", "ODOMETRY needs 11 fields (id1 id2 dx dy dtheta and 6 covariance entries), got 12"),
    ("ODOMETRY 0 1 1.0 0.0 0.0 1e-4 0 0 1e-4 0", "ODOMETRY needs 11 fields (id1 id2 dx dy dtheta and 6 covariance entries), got 10"),
])
def test_an_odometry_line_with_a_wrong_number_of_fields_says_how_many_it_has(tmp_path, line, words):
    # kills datasets/victoria.py:269 `len(tokens) != _ODOMETRY_FIELDS` -> `<` (an extra field was a bare
    # "too many values to unpack", naming no file or line) and victoria.py:272 `got {len(tokens) - 1}` ->
    # `got {len(tokens)}` (the count included the tag: "got 11" for 10 fields)
    path = _write(tmp_path, [line])
    assert _refused(path) == f"{path}:1: {words}"


def test_a_landmark_line_with_an_extra_field_is_refused_naming_its_line(tmp_path):
    # kills datasets/victoria.py:292 `len(tokens) != _LANDMARK_FIELDS` -> `<` (a bare "too many values to unpack")
    path = _write(tmp_path, [_ODO, _LM + " 0.1"])
    assert _refused(path) == f"{path}:2: LANDMARK needs 7 fields (pose tree x y and 3 covariance entries), got 8"


def test_a_landmark_seen_from_the_first_pose_is_its_sighting(tmp_path):
    # kills datasets/victoria.py:278 `index_of[id1] = 0` -> `= 1` (a sighting from the first pose was put
    # on the second; Victoria Park has none there, so the gtsam comparison missed it)
    d = read_dataset(_write(tmp_path, [_ODO, "LANDMARK 0 2 3.0 4.0 0.4 0 0.4", _LM.replace(" 2 ", " 3 ")]))
    assert d.observations["pose"].tolist() == [0, 1]


def test_an_odometry_line_back_to_an_earlier_pose_names_its_line(tmp_path):
    # kills datasets/victoria.py:284 `id2 in index_of or ` dropped (a chain back to pose 0 was caught only by
    # the Dataset, "pose ids are not unique", naming no line)
    path = _write(tmp_path, [_ODO, "ODOMETRY 1 0 1.0 0.0 0.0 1e-4 0 0 1e-4 0 1e-4"])
    assert _refused(path) == f"{path}:2: ODOMETRY ends at id 0, which is already used"


def test_a_landmark_covariance_that_is_not_positive_definite_is_refused_when_vxx_differs_from_vyy(tmp_path):
    # kills datasets/victoria.py:305 `math.hypot(vxx / 2.0 - vyy / 2.0, vxy)` -> `abs(vxy)` (the eigenvalue
    # formula without its diagonal term: [[4, 2.1], [2.1, 1]], determinant -0.41, was taken)
    path = _write(tmp_path, [_ODO, "LANDMARK 1 2 3.0 4.0 4 2.1 1"])
    assert _refused(path) == f"{path}:2: LANDMARK covariance is not positive definite"


def _gtsam_sigmas(path):
    graph, _ = gtsam.load2D(str(path))
    return [graph.at(i).noiseModel().sigmas().tolist() for i in range(graph.size())
            if isinstance(graph.at(i), gtsam.BearingRangeFactor2D)]


@pytest.mark.parametrize("variances, sigmas", [
    ("0.5 0 0.4", [1.0, 1.0]),  # |vxx - vyy| >= 1e-4: unit sigmas
    ("0.0002 0 0.0001", [1.0, 1.0]),  # |vxx - vyy| exactly 1e-4: still unit sigmas (gtsam's `< 1e-4`)
    # vxx below the range, but |vxx - vyy| is exactly 1e-4: the matrix is unused, the line is read
    (f"5e-13 0 {1e-4 + 5e-13!r}", [1.0, 1.0]),
    ("0.4 0 0.40009", [math.sqrt(0.04), math.sqrt(0.4)]),  # within 1e-4: sigmas from vxx
])
def test_landmark_sigmas_are_the_ones_gtsam_load2d_gives(tmp_path, variances, sigmas):
    # kills datasets/victoria.py:321 `1.0, 1.0` -> `1.0, 0.5` (the unit sigmas gtsam falls back to),
    # victoria.py:318 `abs(vxx - vyy) < 1e-4` -> `<= 1e-4` and victoria.py:309 the same in the range check
    # (a line gtsam reads with unit sigmas was read with vxx's, or refused)
    path = _write(tmp_path, [_ODO, f"LANDMARK 1 2 3.0 4.0 {variances}"])
    obs = read_dataset(path).observations
    assert [float(obs["bearing_sigma"][0]), float(obs["range_sigma"][0])] == pytest.approx(sigmas, rel=1e-12)
    assert _gtsam_sigmas(path) == [pytest.approx(sigmas, rel=1e-12)]


def test_odometry_covariance_entries_are_read_in_gtsams_cov_order(tmp_path):
    # kills datasets/victoria.py:289 the covariance's cxt and cyt swapped (Victoria Park's off-diagonal
    # entries are all 0, so the gtsam comparison could not tell): the upper triangle row by row, as
    # gtsam.load2D reads it with NoiseFormatCOV
    path = _write(tmp_path, ["ODOMETRY 0 1 1.0 0.0 0.1 4e-4 1e-5 2e-5 9e-4 3e-5 1e-4"])
    cov = read_dataset(path).odometry_covariances[0]
    graph, _ = gtsam.load2D(str(path), None, 0, False, False, gtsam.NoiseFormat.NoiseFormatCOV)
    np.testing.assert_allclose(cov, graph.at(0).noiseModel().covariance(), rtol=1e-9)
    assert cov.tolist() == [[4e-4, 1e-5, 2e-5], [1e-5, 9e-4, 3e-5], [2e-5, 3e-5, 1e-4]]


def test_read_dataset_keeps_the_name_it_is_given_and_the_path_as_source(tmp_path):
    # kills datasets/victoria.py:341 `name or path.stem` -> `path.stem` (the name argument was ignored) and
    # victoria.py:342 `source=str(path)` -> `source=path.name` (errors named the file without its folder)
    path = _write(tmp_path, [_ODO], name="drive.txt")
    d = read_dataset(path, name="mine")
    assert (d.name, d.source) == ("mine", str(path))
    assert read_dataset(path).name == "drive"


def test_a_number_with_an_underscore_is_refused_in_values_too(tmp_path):
    # pins the defect the mutant of victoria.py:128 (the "_" check of _ints) pointed at: _floats has no such
    # check, so "1_0" is read as dx = 10.0 (gtsam.load2D: "parseEdge encountered malformed line")
    path = _write(tmp_path, ["ODOMETRY 0 1 1_0 0.0 0.0 1e-4 0 0 1e-4 0 1e-4"])
    assert _refused(path) == f"{path}:1: ODOMETRY values must be numbers, got '1_0 0.0 0.0 1e-4 0 0 1e-4 0 1e-4'"


def test_non_ascii_digits_are_refused(tmp_path):
    # pins a defect found on the way (victoria.py:130 `int(t)`, :118 `float(t)`): Python reads any Unicode
    # decimal digit, so ARABIC-INDIC DIGIT ONE is pose 1 (gtsam.load2D: "parseEdge encountered malformed line")
    path = tmp_path / "run.txt"
    path.write_text("ODOMETRY 0 \u0661 1.0 0.0 0.0 1e-4 0 0 1e-4 0 1e-4\n", encoding="utf-8")
    with pytest.raises(DataError, match=":1: a non-ASCII character '\u0661' at column 12 \\(the format is ASCII\\)$"):
        read_dataset(path)
    # and a no-break space between fields (str.split() splits there; gtsam.load2D does not)
    path.write_text("ODOMETRY\u00a00 1 1.0 0.0 0.0 1e-4 0 0 1e-4 0 1e-4\n", encoding="utf-8")
    with pytest.raises(DataError, match=r":1: a non-ASCII character '\\xa0' at column 9 \(the format is ASCII\)$"):
        read_dataset(path)


# --- Dataset and make_observations -----------------------------------------------------------


def _obs(pose, tree=None, **values):
    n = len(pose)
    cols = dict(bearing=[0.0] * n, range_=[5.0] * n, bearing_sigma=[0.01] * n, range_sigma=[0.1] * n)
    cols.update(values)
    return make_observations(pose, [9] * n if tree is None else tree, **cols)


def test_the_dataset_copies_the_observations_it_is_given():
    # kills datasets/dataset.py:44 `np.array(a, dtype=dtype, copy=True)` -> `copy=False` (the caller's
    # record array became the data set's: frozen under the caller, and an edit of it would reach the run)
    obs = _obs([1, 2])
    d = Dataset(**_toy(observations=obs))
    assert obs.flags.writeable
    obs["range"][0] = 99.0
    assert d.observations["range"].tolist() == [5.0, 5.0]


@pytest.mark.parametrize("column", [np.array([], dtype=bool), np.array([], dtype=str)])
def test_an_empty_id_column_of_a_non_numeric_dtype_is_a_data_error(column):
    # pins the defect dataset.py:78 shows (mutant dataset.py:67 `a.size == 0 and a.dtype.kind in "iuf"` ->
    # `a.size == 0` differs from the code only where the code crashes): a DataError naming the column is due
    with pytest.raises(DataError, match=r"^make_observations: pose must be integers"):
        make_observations(column, [], [], [], [], [])


def test_python_int_ids_at_both_ends_of_int64_are_taken():
    # kills datasets/dataset.py:73 `-_INT64_MAX - 1 <= v` -> `-_INT64_MAX <= v` and `v <= _INT64_MAX` ->
    # `v < _INT64_MAX` (an object column of Python ints that fit int64 exactly was refused at its bounds)
    ids = np.array([-2**63, 0, 2**63 - 1], dtype=object)
    assert Dataset(**_toy(pose_ids=ids)).pose_ids.tolist() == [-2**63, 0, 2**63 - 1]


def test_uint64_ids_up_to_the_int64_maximum_are_taken():
    # kills datasets/dataset.py:82 `int(a.max()) > _INT64_MAX` -> `>=` (2**63 - 1 fits int64)
    ids = np.array([0, 1, 2**63 - 1], dtype=np.uint64)
    assert Dataset(**_toy(pose_ids=ids)).pose_ids.tolist() == [0, 1, 2**63 - 1]


def test_complex_odometry_is_not_real_numbers():
    # kills datasets/dataset.py:96 `not in "iuf"` -> `not in "iufc"` (complex odometry was cast to float,
    # its imaginary part dropped with a ComplexWarning only)
    with pytest.raises(DataError, match=r"^data set 'toy' \(test\): odometry must be real numbers, got dtype complex128"):
        Dataset(**_toy(odometry=np.array([[1 + 1j, 0, 0], [1, 0, 0]])))


def test_observation_columns_of_different_lengths_are_refused_not_broadcast():
    # kills datasets/dataset.py:143 (the length check dropped): a bearing column of one value was
    # silently broadcast to every sighting; one of two values for three sightings was numpy's ValueError
    with pytest.raises(DataError, match=r"^make_observations: observation columns differ in length: .*'bearing': 1"):
        make_observations([0, 1], [9, 9], [0.0], [5.0, 5.0], [0.01, 0.01], [0.1, 0.1])


@pytest.mark.parametrize("observations, words", [
    (np.zeros(3), "observations must have dtype OBSERVATION_DTYPE, got float64"),
    (np.stack([_obs([1, 2])] * 2), r"observations must be a 1-D record array, got shape \(2, 2\)"),
])
def test_observations_not_a_1d_observation_record_array_are_refused(observations, words):
    # kills datasets/dataset.py:219 (the dtype check dropped: a float array failed later with a bare numpy
    # IndexError, naming no data set) and dataset.py:221 (the 1-D check dropped: a 2-D record array was taken)
    with pytest.raises(DataError, match=r"^data set 'toy' \(test\): " + words):
        Dataset(**_toy(observations=observations))


def test_repeated_pose_ids_are_refused():
    # kills datasets/dataset.py:223 (the uniqueness check dropped: two poses with one id were taken,
    # and their graph keys would clash)
    with pytest.raises(DataError, match=r"^data set 'toy' \(test\): pose ids are not unique$"):
        Dataset(**_toy(pose_ids=[0, 1, 0]))


@pytest.mark.parametrize("pose", [-1, 3])
def test_an_observation_just_outside_the_run_is_refused(pose):
    # kills datasets/dataset.py:225 `obs["pose"].min() < 0 or ` dropped (index -1, numpy's last pose, was
    # taken) and `obs["pose"].max() >= n` -> `> n` (index n, one past the last pose, was taken)
    with pytest.raises(DataError, match=r"an observation refers to a pose index outside 0\.\.2$"):
        Dataset(**_toy(observations=_obs([pose])))
    assert Dataset(**_toy(observations=_obs([0, 2]))).observations["pose"].tolist() == [0, 2]


def test_tree_ids_are_checked_at_both_ends_of_the_symbol_range():
    # kills datasets/dataset.py:227 `obs["tree"].min() < 0 or ` dropped (a negative tree id, no gtsam
    # Symbol index, was taken) and `obs["tree"].max() > MAX_ID` -> `>= MAX_ID` (MAX_ID itself was refused)
    with pytest.raises(DataError, match=r"tree ids must be in \[0, 2\*\*56\) \(gtsam Symbol indices\), got -4$"):
        Dataset(**_toy(observations=_obs([1], tree=[-4])))
    assert Dataset(**_toy(observations=_obs([1], tree=[MAX_ID]))).tree_ids.tolist() == [MAX_ID]


def test_a_nan_odometry_covariance_is_called_not_finite():
    # kills datasets/dataset.py:230 ` or not np.all(np.isfinite(covs))` dropped (a NaN covariance was said
    # to be "not symmetric", printing the matrix)
    covs = np.tile(np.eye(3) * 1e-4, (2, 1, 1))
    covs[1, 2, 2] = np.nan
    with pytest.raises(DataError, match=r"^data set 'toy' \(test\): odometry and its covariances must be finite$"):
        Dataset(**_toy(odometry_covariances=covs))


def test_the_first_covariance_that_is_not_positive_definite_is_named_with_its_step():
    # kills datasets/dataset.py:244 `np.flatnonzero(...)[0]` -> `[-1]` (the last bad step was named, not
    # the first) and dataset.py:247 `pose_ids[bad + 1]` -> `pose_ids[bad]` ("the step from pose id 11 to 11")
    covs = np.tile(np.eye(3) * 1e-4, (3, 1, 1))
    covs[1, 2, 2] = covs[2, 2, 2] = -1e-4
    with pytest.raises(DataError, match=r"odometry covariance 1 \(the step from pose id 11 to 12\) is not positive definite$"):
        Dataset(**_toy(pose_ids=[10, 11, 12, 13], odometry=[[1.0, 0, 0]] * 3, odometry_covariances=covs))


@pytest.mark.parametrize("column", ["bearing", "range", "bearing_sigma", "range_sigma"])
def test_every_observation_value_must_be_finite(column):
    # kills datasets/dataset.py:250 the finiteness loop cut to ("bearing", "range_sigma") (a NaN range or
    # bearing sigma passed: NaN <= 0 is False) and dataset.py:253 ("range", "range_sigma") (a zero bearing
    # sigma, a singular noise model, passed)
    values = {"range_" if column == "range" else column: [np.nan]}
    with pytest.raises(DataError, match=rf"^data set 'toy' \(test\): observation {column} must be finite$"):
        Dataset(**_toy(observations=_obs([1], **values)))
    if column != "bearing":
        zero = {"range_" if column == "range" else column: [0.0]}
        with pytest.raises(DataError, match=rf"^data set 'toy' \(test\): observation {column} must be positive$"):
            Dataset(**_toy(observations=_obs([1], **zero)))


def test_unsorted_observations_are_sorted_by_pose_keeping_the_order_of_each_poses_sightings():
    # kills datasets/dataset.py:256 `np.diff(...) < 0` -> `> 0` (unsorted sightings were kept unsorted, though
    # the docs and build_local_maps rely on the order) and dataset.py:257 `kind="stable"` -> `"quicksort"`
    # (sightings of one pose were shuffled)
    pose = np.random.default_rng(1).integers(0, 3, 200)
    d = Dataset(**_toy(observations=_obs(pose, tree=np.arange(200))))
    obs = d.observations
    assert np.all(np.diff(obs["pose"]) >= 0)
    for p in range(3):
        assert obs["tree"][obs["pose"] == p].tolist() == np.flatnonzero(pose == p).tolist()
    backwards = Dataset(**_toy(observations=_obs([2, 2, 1, 0], tree=[1, 2, 3, 4]))).observations
    assert backwards["pose"].tolist() == [0, 1, 2, 2] and backwards["tree"].tolist() == [4, 3, 1, 2]


def test_distance_counts_sideways_odometry_too():
    # kills datasets/dataset.py:287 `np.hypot(odometry[:, 0], odometry[:, 1])` -> `np.abs(odometry[:, 0])`
    # (Victoria Park's odometry has dy ~ 0, so its distance could not tell)
    d = Dataset(**_toy(odometry=[[3.0, 4.0, 0.0], [0.0, -2.0, 0.0]]))
    assert d.distance == 7.0 and d.cumulative_distance().tolist() == [0.0, 5.0, 7.0]


def test_dead_reckoning_starts_where_it_is_told():
    # kills datasets/dataset.py:292 `se2.dead_reckon(self.odometry, start)` -> `(self.odometry)` (start ignored)
    d = Dataset(**_toy())
    np.testing.assert_allclose(d.dead_reckoning((1.0, 2.0, np.pi / 2)), [[1, 2, np.pi / 2], [1, 3, np.pi / 2],
                                                                         [1, 4, np.pi / 2]], atol=1e-12)


# --- SE(2) helpers ----------------------------------------------------------------------------


def test_expmap_keeps_the_first_order_term_below_its_small_angle_cut():
    # kills datasets/se2.py:101 `np.where(small, w / 2.0, ...)` -> `np.where(small, 0.0, ...)` ((1 - cos w) / w
    # ~ w / 2 was dropped below |w| = 1e-9: a rotation of 5e-10 with a 2 m sideways motion lost its x of
    # -5e-10 m, which the atol 1e-9 of the gtsam comparison could not see)
    xi = [0.0, 2.0, 5e-10]
    assert se2.expmap(xi)[0] == pytest.approx(-5e-10, rel=1e-9)
    np.testing.assert_allclose(se2.logmap(se2.expmap(xi))[:2], xi[:2], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("theta", [4.0, -4.0, 3 * np.pi + 0.5])
def test_logmap_wraps_the_angle_it_is_given_like_gtsam(theta):
    # kills datasets/se2.py:116 `w = wrap_angle(p[..., 2])` -> `w = p[..., 2]` (an unwrapped heading gave
    # the logarithm of another pose, rotation beyond pi)
    p = [1.0, -2.0, theta]
    np.testing.assert_allclose(se2.logmap(p), gtsam.Pose2.Logmap(gtsam.Pose2(*p)), atol=1e-12)


@pytest.mark.parametrize("w", [1e-3, -4e-3])
def test_logmap_is_accurate_for_small_rotations(w):
    # kills datasets/se2.py:117 `np.abs(w) < 1e-9` -> `< 1e-2` (the series w / 2 for (1 - cos w) / w, off by
    # w**3 / 24: 4e-11 at w = 1e-3, under the round trip's atol 1e-8)
    p = [3.0, -2.0, w]
    np.testing.assert_allclose(se2.logmap(p), gtsam.Pose2.Logmap(gtsam.Pose2(*p)), rtol=1e-12, atol=1e-15)


# --- mcb.random_graphs ------------------------------------------------------------------------


def test_the_distance_of_two_places_is_never_below_its_floor():
    # kills mcb/random_graphs.py:79 `max(..., 0.05)` -> `max(..., 0.0)` (a map fused onto the same spot
    # gave a zero weight, which an edge may not have)
    from mrslam.mcb.random_graphs import SlamWorld

    w = SlamWorld(seed=0, robots=2)
    w.pos[(1, 0)] = w.pos[(0, 0)]
    assert w.dist((0, 0), (1, 0)) == 0.05


def test_a_world_of_at_most_three_maps_fuses_no_edge():
    # kills mcb/random_graphs.py:100 `len(b) > 3` -> `len(b) > 0` (with p_edge_fuse = 1 the world fused its
    # first edge back to one map, over and over, and never grew)
    from mrslam.mcb.random_graphs import SlamWorld

    w = SlamWorld(seed=0, robots=1, p_edge_fuse=1.0)
    kinds = [w.random_op()[0] for _ in range(3)]
    assert kinds[:2] == ["node", "node"] and len(w.basis) >= 3


def test_the_robots_stay_inside_the_park():
    # kills mcb/random_graphs.py:112 `0 <= nx_ <= park and 0 <= ny_ <= park` -> `0 <= nx_ <= park` (a robot
    # could drive out through the top or the bottom)
    from mrslam.mcb.random_graphs import SlamWorld

    w = SlamWorld(seed=3, robots=2, park=8.0)
    for _ in range(400):
        w.random_op()
    xy = np.array(list(w.pos.values()))
    assert np.all((xy >= 0.0) & (xy <= 8.0))


def test_a_revisit_never_picks_the_map_just_left():
    # kills mcb/random_graphs.py:124 `n != key and n != h and ` -> `n != key and ` (the previous map, one
    # step back, counted as a revisit and, drawn, turned the closure into a plain step): the seeded world's
    # run of operations is pinned
    from collections import Counter

    from mrslam.mcb.random_graphs import SlamWorld

    w = SlamWorld(seed=5, robots=2, park=15.0)
    counts = Counter(w.random_op()[0] for _ in range(300))
    assert counts == {"node": 22, "edge": 194, "fuse": 84}, counts


def test_slam_graph_closures_join_places_close_in_space_and_far_along_the_walk():
    # kills mcb/random_graphs.py:182 `j < i - 3` -> `j < i - 1` (closures two or three steps back) and
    # mcb/random_graphs.py:184 `dd < 3.0` -> `dd < 30.0` (closures to anything in the next 3 m grid cells)
    from mrslam.mcb.random_graphs import slam_graph

    G = slam_graph(300, seed=4)
    closures = [(i, j) for i, j in G.edges if abs(i - j) > 1]
    assert len(closures) == 60
    for i, j in closures:
        assert abs(i - j) > 3
        assert G[i][j]["weight"] == pytest.approx(math.dist(G.nodes[i]["pos"], G.nodes[j]["pos"]), abs=2e-6)
        assert G[i][j]["weight"] < 3.0 + 1e-6


def test_build_incrementally_stops_at_upto_and_gives_the_minimum_basis():
    # kills mcb/random_graphs.py:211 (`upto` ignored: the whole graph was replayed) and
    # mcb/random_graphs.py:217 `G[i][j]["weight"]` -> `G[i][i - 1]["weight"]` (closures got the branch's weight)
    from mrslam.mcb.random_graphs import build_incrementally, slam_graph

    G = slam_graph(120, seed=6)
    assert len(build_incrementally(G, upto=40)) == 40
    b = build_incrementally(G)
    best = sum(sum(G[u][v]["weight"] for u, v in zip(c, c[1:] + c[:1])) for c in nx.minimum_cycle_basis(G, "weight"))
    assert b.weight() == pytest.approx(best, rel=1e-9)


@pytest.mark.parametrize("n", [100, 101])
def test_corridor_rungs_close_ladder_cycles_never_triangles(n):
    # kills mcb/random_graphs.py:253 `j < half - 1` -> `j < half` (for an odd n, a rung next to the turn
    # closed a triangle with the turn's two steps)
    from mrslam.mcb.random_graphs import corridor_graph

    found = 0
    for seed in range(20):
        G = corridor_graph(n, seed=seed)
        rungs = [(i, j) for i, j in G.edges if abs(i - j) > 1]
        assert rungs and all(abs(i - j) >= 3 for i, j in rungs)
        found += len(rungs)
    assert found > 200
