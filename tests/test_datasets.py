"""Data sets: the Victoria Park reader (against gtsam.load2D), the synthetic park, the SE(2) helpers."""

from __future__ import annotations

import math
import os
import re
import warnings

import gtsam
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from mrslam.datasets import (
    OBSERVATION_DTYPE,
    Dataset,
    make_observations,
    read_dataset,
    se2,
    synthetic_park,
    victoria_park,
    victoria_park_path,
)
from mrslam.errors import DataError


@pytest.fixture(scope="session")
def vp() -> Dataset:
    return victoria_park()


# --- Victoria Park ------------------------------------------------------------------------


def test_victoria_park_counts(vp):
    assert vp.num_poses == 6969
    assert len(vp.odometry) == 6968
    assert len(vp.observations) == 3640
    assert len(vp.tree_ids) == 151
    assert vp.distance == pytest.approx(4026.6, abs=0.5)
    assert vp.observations.dtype == OBSERVATION_DTYPE


def test_pose_and_tree_ids_share_one_counter_without_clashing(vp):
    assert not set(vp.pose_ids.tolist()) & set(vp.tree_ids.tolist())
    assert len(vp.pose_ids) + len(vp.tree_ids) == int(vp.pose_ids.max()) + 1


def test_reader_reproduces_gtsam_load2D(vp):
    graph, _ = gtsam.load2D(str(victoria_park_path()))
    index_of = {int(p): i for i, p in enumerate(vp.pose_ids)}
    between, bearing_range = [], []
    for i in range(graph.size()):
        f = graph.at(i)
        (between if isinstance(f, gtsam.BetweenFactorPose2) else bearing_range).append(f)
    assert len(between) == len(vp.odometry)
    assert len(bearing_range) == len(vp.observations)
    for k, f in enumerate(between):
        a, b = f.keys()
        assert (index_of[a], index_of[b]) == (k, k + 1)
        m = f.measured()
        np.testing.assert_allclose([m.x(), m.y(), m.theta()], vp.odometry[k], atol=1e-12)
        np.testing.assert_allclose(f.noiseModel().sigmas(), np.sqrt(np.diag(vp.odometry_covariances[k])))
    for o, f in zip(vp.observations, bearing_range):
        pose_key, tree_key = f.keys()
        assert index_of[pose_key] == o["pose"]
        assert gtsam.Symbol(tree_key).index() == o["tree"]
        z = f.measured()
        assert z.bearing().theta() == pytest.approx(o["bearing"], abs=1e-12)
        assert z.range() == pytest.approx(o["range"], abs=1e-12)
        np.testing.assert_allclose(f.noiseModel().sigmas(), [o["bearing_sigma"], o["range_sigma"]])


def test_arrays_are_read_only(vp):
    for a in (vp.pose_ids, vp.odometry, vp.odometry_covariances, vp.observations):
        with pytest.raises(ValueError):
            a[0] = a[1]


_GOOD = [
    "ODOMETRY 0 1 1.0 0.0 0.0 1e-4 0 0 1e-4 0 1e-4",
    "LANDMARK 1 2 3.0 4.0 0.4 0 0.4",
    "ODOMETRY 1 3 1.0 0.0 0.1 1e-4 0 0 1e-4 0 1e-4",
]


def _write(tmp_path, lines):
    p = tmp_path / "run.txt"
    p.write_text("\n".join(lines) + "\n")
    return p


def test_small_file_round_trip(tmp_path):
    d = read_dataset(_write(tmp_path, ["# comment", "", *_GOOD]))
    assert d.pose_ids.tolist() == [0, 1, 3]
    assert d.observations["pose"].tolist() == [1]
    assert d.observations["tree"].tolist() == [2]
    assert d.observations["range"][0] == pytest.approx(5.0)
    assert d.observations["bearing"][0] == pytest.approx(math.atan2(4.0, 3.0))
    assert d.observations["bearing_sigma"][0] == pytest.approx(0.2)
    assert d.observations["range_sigma"][0] == pytest.approx(math.sqrt(0.4))


@pytest.mark.parametrize(
    "bad_line, line_no, words",
    [
        ("ODOMETRY 1 3 1.0 0.0 0.1 1e-4 0 0 1e-4 0", 3, "11 fields"),
        ("ODOMETRY 1 3 1.0 zero 0.1 1e-4 0 0 1e-4 0 1e-4", 3, "numbers"),
        ("ODOMETRY 1 3 1.0 nan 0.1 1e-4 0 0 1e-4 0 1e-4", 3, "finite"),
        ("ODOMETRY 1 x 1.0 0.0 0.1 1e-4 0 0 1e-4 0 1e-4", 3, "integers"),
        ("ODOMETRY 0 3 1.0 0.0 0.1 1e-4 0 0 1e-4 0 1e-4", 3, "one chain"),
        ("ODOMETRY 1 2 1.0 0.0 0.1 1e-4 0 0 1e-4 0 1e-4", 3, "already used"),
        ("ODOMETRY 1 3 1.0 0.0 0.1 1e-4 0 0 -1e-4 0 1e-4", 3, "positive definite"),
        ("VERTEX2 3 0 0 0", 3, "unknown line type"),
        ("LANDMARK 7 2 3.0 4.0 0.4 0 0.4", 3, "pose 7"),
        ("LANDMARK 1 0 3.0 4.0 0.4 0 0.4", 3, "also a pose id"),
        ("LANDMARK 1 2 3.0 4.0 0.4 0", 3, "7 fields"),
        ("LANDMARK 1 2 0.0 0.0 0.4 0 0.4", 3, "range 0"),
        ("LANDMARK 1 2 3.0 4.0 -0.4 0 0.4", 3, "positive definite"),
        # ids gtsam's Symbol cannot hold, or int64 cannot (used to crash in the local-map solve)
        ("LANDMARK 1 -7 3.0 4.0 0.4 0 0.4", 3, "in [0, 2**56)"),
        (f"LANDMARK 1 {2**60} 3.0 4.0 0.4 0 0.4", 3, "in [0, 2**56)"),
        ("LANDMARK 1 99999999999999999999 3.0 4.0 0.4 0 0.4", 3, "in [0, 2**56)"),
        ("ODOMETRY 1 99999999999999999999 1.0 0.0 0.1 1e-4 0 0 1e-4 0 1e-4", 3, "in [0, 2**56)"),
        ("LANDMARK 1 9_999 3.0 4.0 0.4 0 0.4", 3, "integers"),
        # covariances a solver cannot use (used to fail later, naming no file or line)
        ("ODOMETRY 1 3 1.0 0.0 0.1 1e-300 0 0 1e-300 0 1e-300", 3, "outside [1e-12, 1e+12]"),
        ("ODOMETRY 1 3 1.0 0.0 0.1 1e300 0 0 1e300 0 1e300", 3, "outside [1e-12, 1e+12]"),
        ("ODOMETRY 1 3 1.0 0.0 0.1 1e308 0 0 1e308 0 1e308", 3, "outside [1e-12, 1e+12]"),
        ("ODOMETRY 1 3 1.0 0.0 0.1 1 0.9999999999 0 1 0 1", 3, "ill-conditioned"),
        ("LANDMARK 1 2 3.0 4.0 1e300 0 1e300", 3, "vxx = 1e+300 (the sightings' sigmas come from it) is outside"),
        ("LANDMARK 1 2 3.0 4.0 1e-300 0 1e-300", 3, "vxx = 1e-300"),
        ("LANDMARK 1 2 3.0 4.0 1e308 1e308 1e308", 3, "positive definite"),
        ("LANDMARK 1 2 3.0 4.0 1 2 1", 3, "positive definite"),
    ],
)
def test_malformed_line_names_file_and_line(tmp_path, bad_line, line_no, words):
    path = _write(tmp_path, [*_GOOD[:2], bad_line])
    with warnings.catch_warnings(), pytest.raises(DataError) as info:
        warnings.simplefilter("error")  # and no numpy overflow warning on the way
        read_dataset(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}:{line_no}:"), msg
    assert words in msg


@pytest.mark.parametrize("line", [
    "LANDMARK 1 2 3.0 4.0 1 0 1e-11",  # |vxx - vyy| >= 1e-4: gtsam (and we) use unit sigmas, the matrix is unused
    "LANDMARK 1 2 3.0 4.0 1 0.999999999999 1",  # nearly singular: only vxx = 1 is used (sigmas 0.32 rad, 1 m)
])
def test_landmark_covariances_gtsam_reads_are_read(tmp_path, line):
    # regression (review): the eigenvalue checks refused files whose LANDMARK matrix no solver ever sees
    d = read_dataset(_write(tmp_path, [*_GOOD[:2], line.replace("LANDMARK 1 2", "LANDMARK 1 5")]))
    assert len(d.observations) == 2


def test_lines_end_at_newlines_only_as_gtsam_reads_them(tmp_path):
    """str.splitlines() also broke lines at \\f, \\v, \\x1c-\\x1e, \\x85 and \\u2028: a form
    feed in a comment made its tail a line of its own, and the error named the next line,
    a good one; a \\x85 between two records made two lines of one (helper-72's report)."""
    odo = "ODOMETRY 0 1 1 0 0 1e-4 0 0 1e-4 0 1e-4"
    seen = "LANDMARK 1 2 3 4 0.4 0 0.4"
    cases = [
        (f"# header\x0cmore\n{odo}\n{seen}\n", None),  # a comment line whatever it holds
        (f"{odo}\r\n{seen}\r\n", None),  # CRLF
        (f"{odo}\x85{seen}\n", "1: a non-ASCII character '\\x85' at column 40"),
        (f"{odo}\u2028{seen}\n", "1: a non-ASCII character '\\u2028'"),
        (f"{odo}\n{seen}\x1cLANDMARK 1 7 3 4 0.4 0 0.4\n", "2: a control character '\\x1c' at column 27"),
    ]
    for i, (text, error) in enumerate(cases):
        path = tmp_path / f"case{i}.txt"
        path.write_bytes(text.encode())
        if error is None:
            d = read_dataset(path)
            assert d.num_poses == 2 and len(d.observations) == 1
        else:
            with pytest.raises(DataError, match=re.escape(f"{path}:{error}")):
                read_dataset(path)


def test_a_byte_order_mark_is_skipped(tmp_path):
    path = tmp_path / "bom.txt"
    path.write_text("\ufeff" + "\n".join(_GOOD) + "\n", encoding="utf-8")
    assert read_dataset(path).num_poses == read_dataset(_write(tmp_path, _GOOD)).num_poses


def test_a_dataset_built_in_python_refuses_tree_ids_gtsam_cannot_key():
    obs = make_observations([1], [2**60], [0.0], [5.0], [0.1], [0.1])
    with pytest.raises(DataError, match=r"tree ids must be in \[0, 2\*\*56\)"):
        Dataset(name="toy", source="test", pose_ids=[0, 1], odometry=[[1.0, 0, 0]],
                odometry_covariances=[np.eye(3) * 1e-4], observations=obs)


def test_empty_and_missing_files(tmp_path):
    with pytest.raises(DataError, match="no ODOMETRY"):
        read_dataset(_write(tmp_path, ["# nothing"]))
    with pytest.raises(DataError, match="cannot read"):
        read_dataset(tmp_path / "missing.txt")
    with pytest.raises(DataError, match="cannot read"):
        victoria_park(tmp_path / "missing.txt")


def test_a_file_that_is_not_utf8_is_a_data_error_naming_it(tmp_path):
    binary = tmp_path / "victoria.bin"
    binary.write_bytes(b"ODOMETRY 0 1 \xff\xfe\x00\n")
    for read in (read_dataset, victoria_park):
        with pytest.raises(DataError) as info:
            read(binary)
        msg = str(info.value)
        assert msg.startswith(str(binary)) and "UTF-8" in msg and "0xff" in msg, msg


def test_a_file_with_a_bom_reports_the_bad_byte_at_its_offset_in_the_file(tmp_path):
    path = tmp_path / "bom.txt"
    path.write_bytes(b"\xef\xbb\xbfODOMETRY \xff\n")
    with pytest.raises(DataError, match=r"byte 0xff at offset 12$"):  # was 9: counted after the BOM
        read_dataset(path)


def test_a_path_with_a_nul_is_a_data_error_naming_it():
    # regression: "ValueError: embedded null byte" (only OSError was caught)
    for read in (read_dataset, victoria_park):
        with pytest.raises(DataError, match=r"^'a\\x00b': not a data file path: it contains a NUL character$"):
            read("a\0b")


def test_a_device_is_refused_before_it_is_read():
    # regression: /dev/zero was read until the memory ran out (MemoryError; tested through the CLI, in
    # tests/test_config.py, under a memory cap); /dev/null, the same kind of file, was "no ODOMETRY lines"
    if not os.path.exists("/dev/null"):
        pytest.skip("no /dev/null")
    for read in (read_dataset, victoria_park):
        with pytest.raises(DataError, match="^/dev/null: cannot read data file: it is a character device, not a regular file$"):
            read("/dev/null")


def test_a_directory_is_refused_as_not_a_regular_file(tmp_path):
    with pytest.raises(DataError, match=r": cannot read data file: it is a directory, not a regular file$") as info:
        read_dataset(tmp_path)
    assert str(info.value).startswith(str(tmp_path))


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes")
def test_a_pipe_is_refused_without_waiting_for_a_writer(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(DataError, match=r"it is a pipe, not a regular file$"):
        read_dataset(fifo)


def test_a_file_larger_than_the_cap_is_refused_naming_its_size(tmp_path, monkeypatch):
    from mrslam.datasets import victoria

    path = _write(tmp_path, _GOOD)
    size = path.stat().st_size
    monkeypatch.setattr(victoria, "MAX_FILE_BYTES", size)
    assert read_dataset(path).num_poses == 3  # at the cap: read
    monkeypatch.setattr(victoria, "MAX_FILE_BYTES", size - 1)
    with pytest.raises(DataError, match=rf"^{re.escape(str(path))}: data file is {size:,} bytes, larger than the "
                                        rf"{size - 1:,} read_dataset reads \(MAX_FILE_BYTES\)$"):
        read_dataset(path)


def test_a_file_that_says_it_is_empty_is_read_no_further_than_the_cap(monkeypatch):
    # a /proc file says 0 bytes and has more: the reader stops at the cap, it does not trust st_size
    from mrslam.datasets import victoria

    path = "/proc/self/status"
    if not os.path.exists(path) or os.stat(path).st_size != 0:
        pytest.skip("needs a Linux /proc file that reports size 0")
    monkeypatch.setattr(victoria, "MAX_FILE_BYTES", 100)
    with pytest.raises(DataError, match=r"^/proc/self/status: data file is larger than the 100 bytes read_dataset reads"):
        read_dataset(path)


def test_the_file_cap_is_far_above_victoria_parks_size():
    from mrslam.datasets import victoria

    assert 1000 * victoria_park_path().stat().st_size < victoria.MAX_FILE_BYTES


def test_dataset_checks_its_shapes():
    none = make_observations([], [], [], [], [], [])
    with pytest.raises(DataError, match="odometry"):
        Dataset("x", "test", [0, 1, 2], [[1.0, 0, 0]], np.eye(3)[None], none)
    with pytest.raises(DataError, match="at least 2 poses"):
        Dataset("x", "test", [0], np.zeros((0, 3)), np.zeros((0, 3, 3)), none)
    with pytest.raises(DataError, match="pose index"):
        Dataset("x", "test", [0, 1], [[1.0, 0, 0]], np.eye(3)[None], make_observations([5], [9], [0], [1], [1], [1]))


def _toy(**change):
    """The arguments of a small valid Dataset (3 poses, one sighting), with ``change`` applied."""
    args = dict(
        name="toy", source="test", pose_ids=[0, 1, 2], odometry=[[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
        odometry_covariances=np.tile(np.eye(3) * 1e-4, (2, 1, 1)),
        observations=make_observations([1], [9], [0.0], [5.0], [0.01], [0.1]),
    )
    args.update(change)
    return args


def test_dataset_refuses_a_non_symmetric_odometry_covariance():
    # review: only the symmetric part's eigenvalues were tested; gtsam reads the raw matrix
    # and the local map's theta variance came out 18,000x too small, without a word
    run = synthetic_park(robots=1, seed=1, distance=45.0).runs[0]
    covs = np.array(run.odometry_covariances)
    covs[5, 0, 1] += 1e-3
    covs[5, 1, 0] -= 1e-3  # antisymmetric: the symmetric part is unchanged
    before = covs.copy()
    with pytest.raises(DataError, match=r"^data set 'synthetic-r1' .*odometry covariance 5 \(the step from pose id 5 "
                                        r"to 6\) is not symmetric"):
        Dataset(run.name, run.source, run.pose_ids, run.odometry, covs, run.observations)
    np.testing.assert_array_equal(covs, before)
    # rounding-level asymmetry (relative 1e-12) is symmetric enough, as in check_covariance
    covs = np.array(run.odometry_covariances)
    covs[5, 0, 1] = covs[5, 0, 0] * 1e-12
    assert Dataset(run.name, run.source, run.pose_ids, run.odometry, covs, run.observations).num_poses == run.num_poses


@pytest.mark.parametrize("change, field", [
    (dict(pose_ids=[0.7, 1.2, 2.9]), r"pose_ids must be integers \(an integer dtype\), got dtype float64 \(e.g. 0.7"),
    (dict(pose_ids=[0.0, 1.0, 2.0]), r"pose_ids must be integers"),  # no float, even integer-valued
    (dict(pose_ids=[0, 1, np.nan]), r"pose_ids must be integers .*nan"),  # was INT64_MIN (a RuntimeWarning only)
    (dict(pose_ids=[0, 1, 2**70]), r"pose_ids must fit a 64-bit integer, got 1180591620717411303424"),
    (dict(pose_ids=np.array([0, 1, 2**63], dtype=np.uint64)), r"pose_ids must fit a 64-bit integer"),
    (dict(pose_ids=[True, False, True]), r"pose_ids must be integers .*dtype bool"),
    (dict(pose_ids=["0", "1", "2"]), r"pose_ids must be integers"),
    (dict(pose_ids=[[0, 1, 2]]), r"pose_ids must be a 1-D array, got shape \(1, 3\)"),
    (dict(odometry=[[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]), r"odometry must have shape \(2, 3\) .*got \(3, 2\)"),
    (dict(odometry=np.zeros(6)), r"odometry must have shape \(2, 3\) .*got \(6,\)"),
    (dict(odometry=[[1.0, 0.0, 0.0], [1.0, 0.0]]), r"odometry is not an array of numbers"),
    (dict(odometry=[[True, False, False]] * 2), r"odometry must be real numbers, got dtype bool"),
    # one bool among numbers: numpy read the lists as numbers, True as 1
    (dict(odometry=[[1.0, True, 0.0], [1.0, 0.0, 0.0]]), r"odometry holds a bool among its numbers"),
    (dict(pose_ids=[0, True, 2]), r"pose_ids holds a bool among its numbers"),
    (dict(odometry_covariances=np.tile(np.eye(3) * 1e-4, (2, 1)).reshape(2, 9)),
     r"odometry_covariances must have shape \(2, 3, 3\) .*got \(2, 9\)"),
    (dict(odometry_covariances=np.eye(3) * 1e-4), r"odometry_covariances must have shape \(2, 3, 3\)"),
    # finite steps whose sums overflow (helper-72's report: distance inf, a segment's nan, then "Indeterminate")
    (dict(odometry=[[1e308, 0.0, 0.0]] * 2), r"the odometry's sums overflow \(distance travelled inf m, turned 0 rad\)"),
    (dict(odometry=[[1.0, 0.0, 1e308]] * 2), r"the odometry's sums overflow \(distance travelled 2 m, turned inf rad\)"),
])
def test_dataset_refuses_what_it_would_have_reshaped_or_rounded(change, field):
    # review: a (3, 2) odometry array was re-read as other numbers, float ids were truncated,
    # NaN or 2**70 gave raw numpy errors without the data set's name, bools were ids
    with pytest.raises(DataError, match=r"^data set 'toy' \(test\): " + field):
        Dataset(**_toy(**change))


@pytest.mark.parametrize("column, values, message", [
    ("pose", [0.7], r"pose must be integers \(an integer dtype\), got dtype float64 \(e.g. 0.7"),
    ("tree", [9.9], r"tree must be integers .*9.9"),  # was tree 9
    ("tree", [np.nan], r"tree must be integers .*nan"),
    ("tree", [2**70], r"tree must fit a 64-bit integer"),
    ("pose", [True], r"pose must be integers .*dtype bool"),
    ("bearing", [0.0, True], r"bearing holds a bool among its numbers"),
    ("pose", [[0]], r"pose must be a 1-D array, got shape \(1, 1\)"),
    ("bearing", [[0.0]], r"bearing must have shape \(m,\), got \(1, 1\)"),
    ("range_", ["5"], r"range must be real numbers"),
])
def test_make_observations_refuses_non_integer_ids_and_reshaped_columns(column, values, message):
    cols = dict(pose=[0], tree=[9], bearing=[0.0], range_=[5.0], bearing_sigma=[0.01], range_sigma=[0.1])
    cols[column] = values
    with pytest.raises(DataError, match=r"^make_observations: " + message):
        make_observations(**cols)


def test_integer_ids_of_any_integer_dtype_and_empty_columns_are_taken():
    obs = make_observations(np.array([0], np.int32), np.array([9], np.uint16), [0.0], [5.0], [0.01], [0.1])
    assert obs["pose"].tolist() == [0] and obs["tree"].tolist() == [9]
    assert len(make_observations([], [], [], [], [], [])) == 0  # [] is a float array to numpy
    d = Dataset(**_toy(pose_ids=np.array([4, 5, 6], dtype=np.uint8)))
    assert d.pose_ids.dtype == np.int64 and d.pose_ids.tolist() == [4, 5, 6]


def test_dataset_stays_read_only_through_pickle_and_copies():
    # review: pickle and deepcopy gave writable arrays back
    import copy
    import pickle

    run = synthetic_park(robots=1, seed=1, distance=45.0).runs[0]
    for twin in (pickle.loads(pickle.dumps(run)), copy.deepcopy(run), copy.copy(run)):
        for name in ("pose_ids", "odometry", "odometry_covariances", "observations"):
            a, b = getattr(run, name), getattr(twin, name)
            assert not b.flags.writeable, name
            assert a.tobytes() == b.tobytes() and a.dtype == b.dtype
        assert (twin.name, twin.source) == (run.name, run.source)


# --- synthetic park -----------------------------------------------------------------------


@pytest.fixture(scope="session")
def park():
    return synthetic_park(robots=3, seed=7, distance=400.0)


def test_synthetic_is_deterministic_for_a_seed(park):
    again = synthetic_park(robots=3, seed=7, distance=400.0)
    for a, b in zip(park.runs, again.runs):
        np.testing.assert_array_equal(a.odometry, b.odometry)
        np.testing.assert_array_equal(a.observations, b.observations)
    np.testing.assert_array_equal(park.true_trees, again.true_trees)
    other = synthetic_park(robots=3, seed=8, distance=400.0)
    assert not np.array_equal(park.true_trees, other.true_trees)


def test_synthetic_shapes_and_bounds(park):
    assert park.robots == 3 and len(park.true_poses) == 3
    width, height = park.size
    for run, true in zip(park.runs, park.true_poses):
        assert true.shape == (run.num_poses, 3)
        assert run.distance == pytest.approx(400.0, rel=0.05)
        assert np.all((true[:, 0] > 0) & (true[:, 0] < width) & (true[:, 1] > 0) & (true[:, 1] < height))
        np.testing.assert_allclose(run.dead_reckoning()[0], 0.0)
        assert set(run.tree_ids.tolist()) <= set(park.tree_ids.tolist())
    # runs share trees, so their maps can be fused
    seen = [set(r.tree_ids.tolist()) for r in park.runs]
    assert len(seen[0] & seen[1]) >= 10 and len(seen[1] & seen[2]) >= 10


def test_synthetic_noise_matches_its_stated_sigmas(park):
    """Normalised residuals against ground truth have unit variance (so covariances can be trusted)."""
    z_odo, z_obs = [], []
    trees = park.tree_positions()
    for run, true in zip(park.runs, park.true_poses):
        rel = se2.between(true[:-1], true[1:])
        err = se2.logmap(se2.between(rel, run.odometry))
        z_odo.append(err / np.sqrt(np.diagonal(run.odometry_covariances, axis1=1, axis2=2)))
        obs = run.observations
        where = np.array([trees[int(t)] for t in obs["tree"]])
        local = se2.between(true[obs["pose"]], np.c_[where, np.zeros(len(where))])
        z_obs.append(
            np.c_[
                se2.wrap_angle(obs["bearing"] - np.arctan2(local[:, 1], local[:, 0])) / obs["bearing_sigma"],
                (obs["range"] - np.hypot(local[:, 0], local[:, 1])) / obs["range_sigma"],
            ]
        )
    for z in (np.concatenate(z_odo), np.concatenate(z_obs)):
        assert np.all(np.abs(z.mean(axis=0)) < 0.1)
        np.testing.assert_allclose(z.std(axis=0), 1.0, atol=0.08)


def test_synthetic_ranges_stay_positive_with_a_noisy_sensor():
    """range_sigma = 3 m (inside the accepted range) with trees seen from 0.5 m:
    the noise is redrawn where it would give a range <= 0, and the park is valid."""
    noisy = synthetic_park(seed=3, robots=2, range_sigma=3.0)
    ranges = np.concatenate([r.observations["range"] for r in noisy.runs])
    assert len(ranges) > 100 and ranges.min() > 0.0


def test_synthetic_rejects_bad_arguments():
    with pytest.raises(ValueError, match="robots"):
        synthetic_park(robots=0)
    with pytest.raises(ValueError, match="distance"):
        synthetic_park(distance=-1.0)
    with pytest.raises(ValueError, match="detection_probability"):
        synthetic_park(detection_probability=1.5)


@pytest.mark.parametrize("kwargs, name", [
    ({"size": (10,)}, "size"),  # was a bare IndexError
    ({"size": 160.0}, "size"),
    ({"size": (160.0, -1.0)}, "size"),
    ({"size": (160.0, True)}, "size"),
    ({"odometry_sigmas": (0.1, 0.1)}, "odometry_sigmas"),  # was numpy's broadcast error
    ({"odometry_sigmas": "abc"}, "odometry_sigmas"),
    ({"seed": -1}, "seed"),  # was numpy's unnamed "expected non-negative integer"
    ({"seed": 1.5}, "seed"),  # was the park of seed 1, with .seed == 1
    ({"seed": True}, "seed"),
    ({"robots": True}, "robots"),  # was one robot
    ({"robots": 2.0}, "robots"),
    ({"trees": "many"}, "trees"),  # was int()'s unnamed ValueError
    ({"observe_every": np.bool_(True)}, "observe_every"),
    ({"distance": True}, "distance"),
    ({"distance": "far"}, "distance"),  # was numpy's isfinite TypeError
    ({"range_sigma": float("nan")}, "range_sigma"),
    ({"field_of_view": 10**400}, "field_of_view"),
])
def test_synthetic_names_the_argument_it_refuses(kwargs, name):
    with pytest.raises(ValueError, match=f"^synthetic_park: {name} must be"):
        synthetic_park(**{"distance": 20.0, **kwargs})


@pytest.mark.parametrize("kwargs, message", [
    # were numpy's "array is too big" (tracebacks) ...
    ({"trees": 2**63 - 1}, r"^synthetic_park: trees must be an integer in \[1, 1000000\], got 9223372036854775807$"),
    ({"trees": 1_000_001}, r"^synthetic_park: trees must be an integer in \[1, 1000000\], got 1000001$"),
    ({"robots": 1_001}, r"^synthetic_park: robots must be an integer in \[1, 1000\], got 1001$"),  # 10**12 hung
    # ... "Unable to allocate 218. TiB", "Maximum allowed dimension exceeded", an OverflowError
    ({"distance": 1e13}, r"^synthetic_park: distance = 1e\+13 m at step_length = 1 m gives 10,000,000,000,001 poses "
                         r"per robot, more than the 2,000,000 allowed \(MAX_POSES\); give a shorter distance or a "
                         r"longer step_length$"),
    ({"step_length": 1e-300}, r"^synthetic_park: distance = 20 m at step_length = 1e-300 m gives about 2e\+301 poses"),
    ({"distance": 1e308, "step_length": 1e-308}, r"^synthetic_park: .* gives over 1e\+308 poses per robot"),
], ids=["trees_int64", "trees_limit", "robots_limit", "distance", "step_length", "overflow"])
def test_synthetic_refuses_sizes_it_cannot_build(kwargs, message):
    import tracemalloc

    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=message):
            synthetic_park(**{"distance": 20.0, **kwargs})
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1e6, f"refused after allocating {peak / 1e6:.0f} MB"


def test_synthetic_size_limits_and_their_boundaries():
    from mrslam.datasets.synthetic import MAX_POSES, MAX_ROBOTS, MAX_TREES, poses_problem

    assert (MAX_ROBOTS, MAX_TREES, MAX_POSES) == (1_000, 1_000_000, 2_000_000)
    assert poses_problem(MAX_POSES - 1, 1.0) is None  # 1,999,999 steps: 2,000,000 poses
    assert "2,000,001 poses" in poses_problem(MAX_POSES - 0.5, 1.0)  # round() as synthetic_park rounds
    assert poses_problem(1e300, 1e297) is None and poses_problem(1e-300, 1.0) is None  # only the ratio counts


def test_synthetic_park_refuses_too_many_poses_in_all(monkeypatch):
    import tracemalloc

    from mrslam.datasets import synthetic as synthetic_module

    assert synthetic_module.MAX_TOTAL_POSES == 4_000_000
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=r"^synthetic_park: robots = 1000 runs of 2,000,000 poses \(distance = "
                                             r"1999999 m at step_length = 1 m\) give 2,000,000,000 poses, more than "
                                             r"the 4,000,000 allowed in all \(MAX_TOTAL_POSES\)"):
            synthetic_park(robots=1000, distance=1_999_999.0)
        assert tracemalloc.get_traced_memory()[1] < 1e6  # refused before anything is built
    finally:
        tracemalloc.stop()
    monkeypatch.setattr(synthetic_module, "MAX_TOTAL_POSES", 202)  # the real one takes minutes to reach
    assert [r.num_poses for r in synthetic_park(robots=2, distance=100.0).runs] == [101, 101]
    with pytest.raises(ValueError, match=r"^synthetic_park: robots = 3 runs of 101 poses .* give 303 poses"):
        synthetic_park(robots=3, distance=100.0)


def test_synthetic_park_refuses_one_pose_beyond_the_limit(monkeypatch):
    from mrslam.datasets import synthetic as synthetic_module

    monkeypatch.setattr(synthetic_module, "MAX_POSES", 100)  # the real one takes a minute to reach
    assert synthetic_park(robots=1, distance=99.0).runs[0].num_poses == 100
    with pytest.raises(ValueError, match=r"^synthetic_park: distance = 100 m at step_length = 1 m gives 101 poses per "
                                         r"robot, more than the 100 allowed \(MAX_POSES\)"):
        synthetic_park(robots=1, distance=100.0)


def test_synthetic_observe_every_beyond_the_run_means_only_the_first_pose():
    # regression: observe_every beyond int64 was numpy's IndexError ("arrays used as indices must be of integer")
    huge = synthetic_park(robots=1, distance=20.0, observe_every=10**30)
    long = synthetic_park(robots=1, distance=20.0, observe_every=21)
    assert _park_bytes(huge) == _park_bytes(long)
    assert set(huge.runs[0].observations["pose"].tolist()) <= {0}


def test_synthetic_takes_numpy_scalars_as_the_numbers_they_are():
    ref = synthetic_park(robots=2, seed=3, distance=50.0)
    same = synthetic_park(
        robots=np.int64(2), seed=np.uint8(3), distance=np.float32(50.0), size=np.array([160.0, 120.0]),
        odometry_sigmas=np.array([0.02, 0.01, 0.004]),
    )
    assert same.seed == 3 and type(same.seed) is int and same.size == ref.size
    for a, b in zip(ref.runs, same.runs):
        np.testing.assert_array_equal(a.odometry, b.odometry)
        np.testing.assert_array_equal(a.observations, b.observations)


# --- SE(2) helpers, with gtsam as the oracle -----------------------------------------------

_pose = st.tuples(
    st.floats(-50, 50), st.floats(-50, 50), st.floats(-math.pi + 1e-6, math.pi - 1e-6)
)


def _vec(p: gtsam.Pose2) -> np.ndarray:
    return np.array([p.x(), p.y(), p.theta()])


def _close_pose(a, b) -> None:
    np.testing.assert_allclose(a[:2], b[:2], atol=1e-9)
    assert abs(float(se2.wrap_angle(a[2] - b[2]))) < 1e-9


@settings(max_examples=60, deadline=None)
@given(_pose, _pose)
def test_compose_and_between_agree_with_gtsam(a, b):
    ga, gb = gtsam.Pose2(*a), gtsam.Pose2(*b)
    _close_pose(se2.compose(a, b), _vec(ga.compose(gb)))
    _close_pose(se2.between(a, b), _vec(ga.between(gb)))
    np.testing.assert_allclose(se2.transform_from(a, [b[:2]])[0], ga.transformFrom(gtsam.Point2(*b[:2])), atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-3.0, 3.0)))
@example(xi=(1.6875, 1.0, 1e-10))  # gtsam's Expmap is off by 1e-6 here (cancellation below its small-angle cut)
@example(xi=(0.0, 3.0, 1e-09))  # ours was: (1 - cos w) / w cancelled to 0 just above our own cut (x = 0, not -1.5e-9)
def test_expmap_logmap_agree_with_gtsam(xi):
    if 0 < abs(xi[2]) < 1e-6:  # gtsam is the inaccurate one: compare with the first-order series instead
        t = xi[2]
        series = [xi[0] - xi[1] * t / 2, xi[1] + xi[0] * t / 2, t]
        np.testing.assert_allclose(se2.expmap(xi)[:2], series[:2], atol=1e-9)
    else:
        _close_pose(se2.expmap(xi), _vec(gtsam.Pose2.Expmap(np.array(xi))))
    np.testing.assert_allclose(se2.logmap(se2.expmap(xi)), xi, atol=1e-8)


@settings(max_examples=30, deadline=None)
@given(st.lists(_pose, min_size=1, max_size=8))
def test_dead_reckon_is_repeated_compose(steps):
    poses = se2.dead_reckon(steps)
    acc = gtsam.Pose2()
    for k, s in enumerate(steps, start=1):
        acc = acc.compose(gtsam.Pose2(*s))
        np.testing.assert_allclose(poses[k, :2], [acc.x(), acc.y()], atol=1e-7)
        assert abs(float(se2.wrap_angle(poses[k, 2] - acc.theta()))) < 1e-9


def test_wrap_angle_gives_a_half_turn_as_plus_pi_like_gtsam_and_the_backend():
    # review: the twin modules disagreed: mrslam.backend.se2 wraps to (-pi, pi] (gtsam's +pi
    # for a half turn), this one wrapped to [-pi, pi)
    from mrslam.backend import se2 as backend_se2

    for theta in (-np.pi, np.pi, 3 * np.pi, -3 * np.pi):
        assert float(se2.wrap_angle(theta)) == np.pi == backend_se2.wrap_angle(theta)
    half = gtsam.Pose2(0, 0, np.pi / 2).compose(gtsam.Pose2(0, 0, np.pi / 2))
    assert se2.compose([0, 0, np.pi / 2], [0, 0, np.pi / 2])[2] == half.theta() == np.pi
    assert se2.between([0, 0, -np.pi / 2], [0, 0, np.pi / 2])[2] == np.pi
    assert se2.wrap_angle([-np.pi, 0.0]).tolist() == [np.pi, 0.0]
    assert isinstance(se2.wrap_angle(1.0), np.floating)  # a scalar for a scalar, as before


def test_wrap_angle_keeps_every_other_angle_bit_for_bit():
    # the synthetic parks are pinned: only -pi itself may change
    x = np.random.default_rng(0).uniform(-50.0, 50.0, 200_000)
    edges = [np.nextafter(-np.pi, 0.0), np.nextafter(np.pi, 4.0), -np.pi, np.pi, 0.0, -0.0, 2 * np.pi, 1e-300]
    x = np.concatenate([x, edges])
    old = (x + np.pi) % (2.0 * np.pi) - np.pi
    new = se2.wrap_angle(x)
    changed = old.view(np.int64) != new.view(np.int64)
    assert np.all(old[changed] == -np.pi) and np.all(new[changed] == np.pi)
    assert np.all((new > -np.pi) & (new <= np.pi))


@pytest.mark.parametrize("module", ['mrslam.datasets.se2', 'mrslam.datasets.dataset', 'mrslam.datasets.victoria', 'mrslam.datasets.synthetic'])
def test_docstring_examples_run(module):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def _park_bytes(park) -> bytes:
    return b"".join(
        np.ascontiguousarray(a).tobytes()
        for run in park.runs
        for a in (run.pose_ids, run.odometry, run.odometry_covariances, run.observations)
    )


def test_synthetic_park_is_the_same_whatever_its_chunk_size(monkeypatch):
    from mrslam.datasets import synthetic as synthetic_module

    kwargs = dict(robots=2, trees=150, distance=120.0, seed=3)
    whole = _park_bytes(synthetic_park(**kwargs))
    monkeypatch.setattr(synthetic_module, "_PAIRS_PER_CHUNK", 7 * 150 + 5)  # chunks of 7 poses, a short last one
    assert _park_bytes(synthetic_park(**kwargs)) == whole


def test_synthetic_park_memory_grows_with_sightings_not_poses_times_trees():
    # regression: a (observing poses x trees x 3) array was built at once: 650 MB for 20,000 trees over 1 km
    import tracemalloc

    tracemalloc.start()
    try:
        synthetic_park(robots=1, trees=20000, distance=400.0, size=(700.0, 700.0))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 96e6, f"peak {peak / 1e6:.0f} MB"


# --- from a mutation run on this session's commits: each test kills a mutant the suite let live
# kills victoria.py:150 printing the condition number with .3g again ("condition number 1e+10 > 1e+10")
def test_a_covariance_just_past_the_condition_bound_says_by_how_much(tmp_path):
    path = _write(tmp_path, [*_GOOD[:2], "ODOMETRY 1 3 1.0 0.0 0.1 1.000001e-2 0 0 1e-2 0 1.000001e8"])
    with pytest.raises(DataError) as info:
        read_dataset(path)
    assert str(info.value).endswith("(condition number 1.000001e+10 > 1e+10)"), str(info.value)


# regression (found by the mutation run): the reader's range messages still printed the value as its bound
# ("has eigenvalues 1e-12..0.0001, outside [1e-12, ...]"), after commit 3ca83c1 said they no longer did
@pytest.mark.parametrize("line,value", [
    ("ODOMETRY 1 3 1.0 0.0 0.1 9.9999e-13 0 0 1e-4 0 1e-4", "9.9999e-13"),  # 'has eigenvalues 1e-12..0.0001, outside [1e-12, ...'
    ("LANDMARK 1 2 3.0 4.0 9.9999e-13 0 9.9999e-13", "9.9999e-13"),  # 'vxx = 1e-12 (...) is outside [1e-12, 1e+12]'
    ("ODOMETRY 1 3 1.0 0.0 0.1 1.0001e12 0 0 1e3 0 1e3", "1.0001e+12"),  # '1e+03..1e+12, outside [1e-12, 1e+12]'
])
def test_a_victoria_variance_just_past_its_range_prints_apart_from_the_bound(tmp_path, line, value):
    path = _write(tmp_path, [*_GOOD[:2], line])
    with pytest.raises(DataError) as info:
        read_dataset(path)
    assert value in str(info.value), str(info.value)
