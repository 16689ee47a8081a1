"""mrslam.replay end to end: the Victoria Park six-robot protocol (paper section V)."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

import mrslam
from mrslam.config import default_config
from mrslam.keys import MapKey
from mrslam.reports import ReplayResult, to_jsonable

SUMMARY_KEYS = {
    "maps", "robots", "steps", "fusions_accepted", "fusions_rejected", "graph_fusions", "graphs",
    "cycles", "basis_weight", "verify_checks", "verify_mismatches", "seconds",
    "loop_closures", "chords", "seconds_local_maps", "seconds_match", "seconds_basis", "seconds_solve",
}


@pytest.fixture(scope="module")
def vp():
    calls = []
    res = mrslam.replay(mrslam.default_config("victoria_park"), verify=True, on_step=lambda r, m: calls.append(r))
    return res, calls


def test_victoria_park_six_robots_fuse_into_one_graph(vp):
    res, calls = vp
    assert isinstance(res, ReplayResult)
    s = res.summary
    assert SUMMARY_KEYS <= set(s)
    assert (s["maps"], s["robots"], s["steps"]) == (99, 6, 21)
    assert s["graph_fusions"] == 5 and s["graphs"] == 1
    assert s["graphs_qr"] == 0 and res.manager.factorizations() == {MapKey(1, 0): "cholesky"}  # Cholesky never failed
    assert s["fusions_accepted"] >= 5
    assert len(calls) == 99 and calls == list(res.steps)
    fusions = [g for r in res.steps for g in r.graph_fusions]
    # robot 1 has the highest priority: its root survives the last fusion
    assert fusions[-1].kept_root == MapKey(1, 0)
    assert all(g.kept_root.robot < g.absorbed_root.robot for g in fusions)
    assert {g.absorbed_root.robot for g in fusions} == {2, 3, 4, 5, 6}
    assert set(res.manager.global_map().graph_of.values()) == {MapKey(1, 0)}


def test_victoria_park_basis_is_minimum_after_every_submission(vp):
    res, _ = vp
    assert res.summary["verify_checks"] == 99
    assert res.summary["verify_mismatches"] == 0
    res.manager.basis.check()


def test_victoria_park_replay_is_fast_and_serialisable(vp):
    res, _ = vp
    assert res.summary["seconds_submit"] < 30  # a few seconds on the reference machine
    data = to_jsonable(res.steps[-1])
    assert data["key"] == "r6:20"


def test_replay_with_the_same_stream_is_deterministic(vp):
    res, _ = vp
    again = mrslam.replay(mrslam.default_config("victoria_park"))
    keys = ("fusions_accepted", "fusions_rejected", "graph_fusions", "cycles", "basis_weight")
    assert {k: again.summary[k] for k in keys} == {k: res.summary[k] for k in keys}


def test_victoria_park_keeps_distinct_nodes_and_several_cycles(vp):
    res, _ = vp
    s = res.summary
    # partial overlaps are loop closures, not fusions: the graph keeps its places apart
    assert s["nodes"] >= 30 and s["cycles"] >= 10
    assert s["loop_closures"] >= s["chords"] >= 10
    assert s["fusions_accepted"] == sum(len(r.fusions) for r in res.steps)
    assert s["loop_closures"] == sum(len(r.loop_closures) for r in res.steps)  # as StepReport.accepted says


def test_every_fusion_and_loop_factor_is_counted_once(vp):
    # a graph fusion's pair whose maps its other pairs had fused already (r2:0-r6:0 after
    # r3:0-r6:0 at submission 10, r1:0-r5:0 after r4:0-r5:0 at 12) added a fusion factor that
    # no report or counter held (58 fusion factors, 56 fusions); now it is redundant, as a
    # same-graph candidate is
    res, _ = vp
    kinds = [f.kind for f in res.manager.factors.values()]
    s, c = res.summary, res.manager.counters
    assert kinds.count("fusion") == s["fusions_accepted"] == sum(len(r.fusions) for r in res.steps)
    assert kinds.count("loop") == s["loop_closures"]
    redundant_in_groups = c["fusions_redundant"] - sum(
        cand.decision == "redundant" for r in res.steps for cand in r.candidates
    )
    assert redundant_in_groups == 2  # the two pairs above, which were reported as pending at their submission
    assert kinds.count("branch") == s["maps"] - s["robots"]


def test_victoria_park_fusions_and_loop_closures_are_consistent_with_the_final_map(vp):
    # no ground truth here: every accepted match must fit the final estimate within the chi2 bound
    import gtsam
    import numpy as np

    from mrslam.backend.chi2 import chi2_quantile

    mgr = vp[0].manager
    matches = [f for f in mgr.factors.values() if f.kind in ("fusion", "loop")]
    assert len(matches) >= 100
    for f in matches:
        est = mgr.estimate(f.a).between(mgr.estimate(f.b))
        nu = gtsam.Pose2.Logmap(est.between(gtsam.Pose2(*f.measured)))
        assert float(nu @ np.linalg.solve(f.covariance, nu)) < chi2_quantile(0.99, 3)


def test_summary_reports_time_per_phase(vp):
    s = vp[0].summary
    phases = [s[k] for k in ("seconds_match", "seconds_basis", "seconds_solve")]
    assert all(t > 0 for t in phases) and s["seconds_local_maps"] > 0
    assert sum(phases) <= s["seconds_submit"] + 1e-6
    assert s["seconds_solve"] == pytest.approx(sum(r.timings["solve"] for r in vp[0].steps))


def test_max_steps_stops_after_that_many_protocol_steps(vp):
    res = mrslam.replay(mrslam.default_config("victoria_park"), max_steps=3)
    assert res.summary["steps"] == 3 and res.summary["maps"] == 18 == len(res.steps)
    assert {r.step for r in res.steps} == {0, 1, 2}
    # the first 18 reports are those of the full run
    full = vp[0].steps[:18]
    assert [(r.key, r.node, len(r.fusions)) for r in res.steps] == [(r.key, r.node, len(r.fusions)) for r in full]
    assert mrslam.replay(mrslam.default_config("victoria_park"), max_steps=np.int64(1)).summary["steps"] == 1
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="max_steps"):
            mrslam.replay(mrslam.default_config("victoria_park"), max_steps=bad)


def test_verify_basis_counts_a_basis_that_fails_its_own_check(vp, monkeypatch):
    # count and weight agree with de Pina, but an invariant is broken: a mismatch, not a pass
    from mrslam.mcb import CycleBasis
    from mrslam.runner import verify_basis

    mgr = vp[0].manager
    assert verify_basis(mgr) == (True, True)

    def broken_check(self):
        raise AssertionError("<S_j, C_k> != 0")

    monkeypatch.setattr(CycleBasis, "check", broken_check)
    assert verify_basis(mgr) == (False, False)
    res = mrslam.replay(mrslam.default_config("victoria_park"), verify=True, max_steps=1)
    assert res.summary["verify_checks"] == res.summary["verify_mismatches"] == 6
    assert res.summary["verify_identical"] == 0


def test_verify_basis_flags_a_basis_heavier_than_the_minimum_by_1e_10(monkeypatch):
    # with the engine's old tie tolerance (1e-9) the basis below is 1 heavier than the
    # minimum in 4e10; verify's own rel_tol of 1e-9 passed it too
    from types import SimpleNamespace

    from mcb_helpers import three_routes
    from mrslam.mcb import CycleBasis, _search, basis as basis_module
    from mrslam.runner import verify_basis

    def build() -> CycleBasis:
        return three_routes(1e10)

    assert verify_basis(SimpleNamespace(basis=build())) == (True, True)
    monkeypatch.setattr(basis_module, "REL_TOL", 1e-9)
    monkeypatch.setattr(_search, "REL_TOL", 1e-9)
    old = build()
    monkeypatch.undo()
    assert old.weight() == 4e10 + 4  # the minimum is 4e10 + 3
    assert verify_basis(SimpleNamespace(basis=old)) == (False, False)
    assert verify_basis(SimpleNamespace(basis=old), rel_tol=1e-9) == (True, False)


def test_summary_names_a_data_file_of_the_users_own(tmp_path):
    """A Victoria Park-format file given as [data] path is named in the summary."""
    import shutil

    import gtsam

    from mrslam.config import config_from_dict

    own = tmp_path / "my_park.txt"
    shutil.copy(gtsam.findExampleDataFile("victoria_park.txt"), own)
    res = mrslam.replay(config_from_dict({"data": {"path": str(own)}}), max_steps=1)
    assert res.summary["source"] == f"victoria_park ({own})"
    assert mrslam.replay(mrslam.default_config(), max_steps=1).summary["source"] == "victoria_park"


def test_a_synthetic_summary_does_not_claim_a_data_file():
    # regression: [data] path = "does_not_exist.txt" gave source 'synthetic (does_not_exist.txt)', a file never read
    import dataclasses

    from mrslam.config import config_from_dict

    base = dataclasses.asdict(mrslam.default_config("synthetic"))
    base["data"]["path"] = "does_not_exist.txt"
    res = mrslam.replay(config_from_dict(base), max_steps=1)
    assert res.summary["source"] == "synthetic"


@pytest.mark.parametrize("config, hint", [
    ("victoria_park", r"mrslam\.default_config\('victoria_park'\)"),
    ("my.toml", r"mrslam\.load_config\('my\.toml'\)"),
    (None, r"default_config\(name\).*load_config\(path\)"),
    (42, r"got int.*default_config\(name\)"),
])
def test_replay_says_it_takes_a_config(config, hint):
    # regression: a bare AttributeError: 'str' object has no attribute 'local_maps'
    with pytest.raises(TypeError, match=r"^replay: config must be a Config.*" + hint):
        mrslam.replay(config)


def test_replay_of_a_given_stream_takes_none_for_the_managers_defaults():
    # regression (this session): the TypeError for None also refused it next to a stream
    from mrslam.protocol import load_stream

    stream = load_stream(mrslam.default_config("synthetic"))
    res = mrslam.replay(None, stream=stream, max_steps=2)
    assert res.summary["maps"] == sum(min(2, len(ms)) for ms in stream.maps_by_robot.values())
    # the stream was built before the call: its build time is not this call's (was 0.7 s of a 0.01 s call)
    assert stream.seconds > 0 and res.summary["seconds_local_maps"] == 0.0
    assert res.summary["seconds"] >= res.summary["seconds_submit"]


def test_replay_names_a_path_object_as_a_file_to_load(tmp_path):
    with pytest.raises(TypeError, match="load_config"):
        mrslam.replay(tmp_path / "my.toml")


def test_step_reports_are_immutable_and_hashable(vp):
    # regression: StepReport was frozen with eq, but hash() raised "unhashable type: 'dict'"
    # and its timings / basis_stats dicts could be edited in place
    import copy
    import pickle

    report = vp[0].steps[-1]
    assert hash(report) == hash(copy.deepcopy(report)) and report == pickle.loads(pickle.dumps(report))
    assert len(set(vp[0].steps)) == len(vp[0].steps)
    for mapping in (report.timings, report.basis_stats):
        with pytest.raises(TypeError):
            mapping["solve"] = 0.0
        assert mapping == dict(mapping) and dict(mapping) == mapping
    assert set(report.timings) == {"match", "basis", "solve", "total"}
    # built from a dict the caller keeps: changing the dict afterwards changes nothing
    import dataclasses

    timings = dict(report.timings)
    again = dataclasses.replace(report, timings=timings)
    timings["solve"] = -1.0
    assert again == report and hash(again) == hash(report)


def test_a_replay_result_as_json_leaves_the_manager_out(vp):
    # regression: "manager": "<mrslam.manager.MapManager object at 0x...>"
    import json

    data = to_jsonable(vp[0])
    assert set(data) == {"summary", "steps"}
    assert data["summary"]["maps"] == 99 and len(data["steps"]) == 99
    json.dumps(data)


def test_reports_go_to_json_through_to_jsonable_as_readme_says():
    # a user's report: README said json.dumps takes the reports' mappings; it refuses MapKey keys
    import json

    from mrslam.runner import demo_run

    manager, steps = demo_run()
    glob = manager.global_map()
    with pytest.raises(TypeError, match="keys must be str"):
        json.dumps(glob.poses)
    data = json.loads(json.dumps(to_jsonable(glob)))
    assert sorted(data["poses"]) == sorted(str(k) for k in glob.poses)
    assert json.loads(json.dumps(to_jsonable(steps[-1])))["key"] == str(steps[-1].key)


def test_to_jsonable_refuses_keys_that_would_collide():
    # {1: "x", "1": "y"} used to become {"1": "y"}, one entry lost without a word
    with pytest.raises(ValueError, match="keys 1 and '1' both become the JSON key '1'"):
        to_jsonable({1: "x", "1": "y"})
    assert to_jsonable({1: "x", 2: [float("nan"), -float("inf")]}) == {"1": "x", "2": ["nan", "-inf"]}


def test_results_are_frozen_all_the_way_down():
    # regression: ReplayResult.summary, GlobalMap's and RegionalMap's dicts and arrays could be written
    import json

    from mrslam.runner import demo_run

    res = mrslam.replay(mrslam.default_config("synthetic"), max_steps=1)
    with pytest.raises(TypeError, match="read-only"):
        res.summary["maps"] = 0
    assert json.loads(json.dumps(res.summary)) == to_jsonable(res.summary)  # still a dict to json and dict()
    assert dict(res.summary) == res.summary and isinstance(res.steps, tuple)
    manager, _ = demo_run()
    world = manager.global_map()
    tree = next(iter(world.landmarks))
    with pytest.raises(ValueError, match="read-only"):
        world.landmarks[tree][0] = 1e9
    with pytest.raises(TypeError, match="read-only"):
        world.poses.pop(next(iter(world.poses)))
    assert manager.global_map().landmarks[tree].tolist() == world.landmarks[tree].tolist()
    region = manager.regional_map("r2:2", hops=1)
    with pytest.raises(ValueError, match="read-only"):
        region.covariances[region.center][0, 0] = 0.0
    with pytest.raises(TypeError, match="read-only"):
        region.landmarks.clear()


def test_frozen_results_stay_frozen_through_copies_and_share_nothing_with_the_manager():
    # review: GlobalMap.poses were the solver's own Pose2 objects (deserialize wrote through them),
    # pickled or deep-copied reports had writable arrays, and __init__ could refill a frozen mapping
    import copy
    import pickle

    from mrslam.runner import demo_run

    manager, steps = demo_run()
    world = manager.global_map()
    key = sorted(world.poses, key=str)[1]
    before = manager.estimate(key).x()
    world.poses[key].deserialize(gtsam.Pose2(99.0, 99.0, 0.0).serialize())
    assert manager.estimate(key).x() == before and manager.global_map().poses[key].x() == before
    tree = next(iter(world.landmarks))
    for twin in (pickle.loads(pickle.dumps(world)), copy.deepcopy(world)):
        assert not twin.landmarks[tree].flags.writeable
    region = manager.regional_map("r2:2", hops=1)
    assert not copy.deepcopy(region).covariances[region.center].flags.writeable
    report = steps[-1]
    h, timings = hash(report), dict(report.timings)
    report.timings.__init__(total=-1.0)
    assert dict(report.timings) == timings and hash(report) == h
    assert to_jsonable(gtsam.Pose2(float("nan"), 0.0, 0.0)) == ["nan", 0.0, 0.0]  # valid JSON with allow_nan=False


@pytest.fixture(scope="module")
def one_step_stream():
    from mrslam.protocol import load_stream

    return load_stream(mrslam.default_config("synthetic"), max_steps=1)


_STREAM = object()  # stands for the one_step_stream fixture in the parameters below


@pytest.mark.parametrize("kwargs, message", [
    ({"verify": "no", "stream": _STREAM}, r"verify must be True or False, got 'no' \(str\)"),
    ({"verify": 1, "stream": _STREAM}, r"verify must be True or False, got 1 \(int\)"),
    ({"verify": None, "stream": _STREAM}, r"verify must be True or False, got None"),
    ({"on_step": 5, "stream": _STREAM}, r"on_step must be None or a callable\(StepReport, MapManager\), got 5 \(int\)"),
    ({"on_step": "viewer", "stream": _STREAM}, r"on_step must be None or a callable.*'viewer' \(str\)"),
    ({"progress": 5, "max_steps": 1}, r"progress must be None or a callable\(done, total\), got 5 \(int\)"),
    ({"progress": 5, "stream": _STREAM}, r"progress must be None or a callable"),
    ({"stream": object()}, r"stream must be None or a mrslam\.protocol\.Stream .*\(object\) "
                           r"\(it has no maps_by_robot, order, source\)"),
    ({"stream": {"order": []}}, r"stream must be .*\(dict\) \(it has no maps_by_robot, order, source\)"),
    ({"on_start": 5, "stream": _STREAM}, r"on_start must be None or a callable\(Stream\), got 5 \(int\)"),
    # a hook that cannot take its arguments failed once called, after every map was built
    # and one submitted, as "<lambda>() takes 1 positional argument but 2 were given"
    ({"on_step": lambda report: None, "stream": _STREAM},
     r"on_step is called as on_step\(StepReport, MapManager\), but <function .*> \(function\) "
     r"has the signature \(report\) \(too many positional arguments\)$"),
    ({"on_start": lambda: None, "max_steps": 1}, r"on_start is called as on_start\(Stream\), but .* has the signature \(\) "),
    ({"progress": lambda done: None, "max_steps": 1}, r"progress is called as progress\(done, total\), but .*\(done\)"),
    ({"on_step": lambda r, m, *, viewer: None, "stream": _STREAM}, r"on_step is called .*missing a required argument: 'viewer'"),
])
def test_replay_checks_its_arguments_before_any_work(kwargs, message, one_step_stream, monkeypatch):
    # regression: verify="no" ran the verification; on_step=5 / progress=5 raised a bare
    # "'int' object is not callable" after work was done; stream=object() an AttributeError
    import mrslam.manager
    import mrslam.protocol

    def no_work(*args, **kwargs):
        raise AssertionError("replay started work before checking its arguments")

    kwargs = {k: one_step_stream if v is _STREAM else v for k, v in kwargs.items()}
    monkeypatch.setattr(mrslam.protocol, "load_stream", no_work)
    monkeypatch.setattr(mrslam.manager, "MapManager", no_work)
    calls = []
    kwargs.setdefault("on_step", lambda r, m: calls.append(r))
    with pytest.raises(TypeError, match=r"^replay: " + message):
        mrslam.replay(mrslam.default_config("synthetic"), **kwargs)
    assert calls == []


def test_an_error_in_a_hook_says_which_hook_and_where(one_step_stream):
    config = mrslam.default_config("synthetic")

    def on_step(report, manager):
        if len(manager.maps) == 3:
            raise ValueError("viewer went away")

    with pytest.raises(ValueError, match="^viewer went away") as caught:
        mrslam.replay(config, on_step=on_step, stream=one_step_stream)
    assert caught.value.__notes__ == ["raised by replay's on_step hook after submitting r3:0 (step 0, 3 maps submitted)"]
    with pytest.raises(KeyError) as caught:
        mrslam.replay(config, on_start=lambda stream: stream.truth["nowhere"], stream=one_step_stream)
    assert caught.value.__notes__ == ["raised by replay's on_start hook, before the first submission"]
    # hooks of any shape that takes the arguments: defaults, *args, bound methods, builtins
    calls: list = []
    mrslam.replay(config, on_step=lambda *a: calls.append(a), on_start=calls.append, stream=one_step_stream)
    mrslam.replay(config, on_step=lambda r, m, extra=1: None, stream=one_step_stream)
    assert len(calls) == 1 + len(one_step_stream.order)


def test_replay_takes_numpy_bools_hooks_and_a_stream_like_object(one_step_stream):
    from types import SimpleNamespace

    config = mrslam.default_config("synthetic")
    calls, done = [], []
    res = mrslam.replay(config, verify=np.bool_(True), on_step=lambda r, m: calls.append(r), stream=one_step_stream)
    assert res.summary["verify_checks"] == len(calls) == res.summary["maps"] > 0
    like = SimpleNamespace(**{f: getattr(one_step_stream, f) for f in ("maps_by_robot", "order", "source")})
    again = mrslam.replay(config, verify=np.bool_(False), stream=like)
    assert [r.key for r in again.steps] == [r.key for r in res.steps] and again.summary["verify_checks"] == 0
    mrslam.replay(config, max_steps=1, progress=lambda d, t: done.append((d, t)))
    assert done


def test_a_key_with_a_huge_number_is_not_a_map_key():
    # regression: MapKey.parse("r1:" + "9" * 5000) raised Python's "Exceeds the limit (4300 digits) for
    # integer string conversion ...; use sys.set_int_max_str_digits()", and regional_map the same
    from mrslam.runner import demo_run

    why = r"a robot or index number has at most 18, so that it fits a 64-bit integer\)$"
    with pytest.raises(ValueError, match=r"^not a map key: 'r1:9{53}\.\.\. \(its index has 5000 digits; " + why):
        MapKey.parse("r1:" + "9" * 5000)
    with pytest.raises(ValueError, match=r"^not a map key: '9{56}\.\.\. \(its robot has 5000 digits; " + why):
        MapKey.parse("9" * 5000 + ":1")
    with pytest.raises(ValueError, match=r"^not a map key: 'r1:9{19}' \(its index has 19 digits; " + why):
        MapKey.parse("r1:" + "9" * 19)
    assert MapKey.parse("r1:" + "9" * 18) == MapKey(1, 10**18 - 1)
    assert MapKey.parse("r1:" + "0" * 5000 + "7") == MapKey(1, 7)  # leading zeros are no digits of the number
    with pytest.raises(ValueError, match=r"^not a map key: 'x{56}\.\.\. \(expected ROBOT:INDEX"):  # shortened too
        MapKey.parse("x" * 5000)
    manager, _ = demo_run()
    regions = list(manager._regions)
    with pytest.raises(ValueError, match=r"^not a map key: 'r1:9{53}\.\.\. \(its index has 5000 digits; " + why):
        manager.regional_map("r1:" + "9" * 5000)
    assert list(manager._regions) == regions


def test_a_key_of_anything_but_ints_does_not_print_as_the_key_it_is_not():
    # MapKey("1", "2") != MapKey(1, 2) but printed as r1:2 too (so "map r1:2 has not been submitted"
    # for a submitted r1:2); a key of a huge int could not be printed at all
    from mrslam.errors import UnknownKeyError
    from mrslam.runner import demo_run

    assert str(MapKey(np.int64(1), np.int32(2))) == "r1:2" == str(MapKey.parse(str(MapKey(np.int64(1), 2))))
    for key, text in [
        (MapKey("1", "2"), "MapKey(robot='1', index='2')"),
        (MapKey(True, 0), "MapKey(robot=True, index=0)"),
        (MapKey(1.0, 2), "MapKey(robot=1.0, index=2)"),
        (MapKey(10**5000, 0), "MapKey(robot=<int of 16610 bits>, index=0)"),
    ]:
        assert str(key) == text
        with pytest.raises(ValueError, match="^not a map key: .*expected ROBOT:INDEX"):
            MapKey.parse(str(key))
    manager, _ = demo_run()
    with pytest.raises(UnknownKeyError, match=r"MapKey\(robot='1', index='2'\) is not a map key: its robot and index"):
        manager.regional_map(MapKey("1", "2"))
    with pytest.raises(UnknownKeyError, match=r"map MapKey\(robot=<int of 16610 bits>, index=0\) has not been submitted"):
        manager.regional_map(MapKey(10**5000, 0))


def test_a_key_string_takes_ascii_digits_only():
    # regression: the pattern's \d also matched Unicode digits, so "r\u0661:\u0663" parsed as r1:3
    # (and full-width digits the same), a key nobody typed
    for text in ("r\u0661:\u0663", "r\uff11:\uff13", "\u0967:3", "r1:\u0663"):
        with pytest.raises(ValueError, match="^not a map key: .*expected ROBOT:INDEX"):
            MapKey.parse(text)
    assert MapKey.parse("\tr1 : 3\n") == MapKey(1, 3)


def test_a_map_key_given_as_text_to_a_report_mapping_says_how_to_look_up():
    # global_map().poses["r1:1"] was a bare KeyError: 'r1:1', though the manager's methods take key strings
    from mrslam.runner import demo_run

    manager, _ = demo_run()
    world = manager.global_map()
    with pytest.raises(KeyError, match=r"'r1:1': the keys are MapKey, not text; look up MapKey.parse\('r1:1'\)"):
        world.poses["r1:1"]
    assert world.poses[MapKey.parse("r1:1")] is not None
    for missing in ("r9:1", "nonsense", MapKey(9, 0)):  # not a key here in any spelling: the plain KeyError
        with pytest.raises(KeyError) as info:
            world.poses[missing]
        assert info.value.args == (missing,)
    assert world.poses.get("r1:1") is None and "r1:1" not in world.poses  # a Mapping's other reads are as they were


# --- from a mutation run on this session's commits: each test kills a mutant the suite let live
# kills runner.py:295 graphs_qr = 0 (the only test asserts 0 on Victoria Park, where Cholesky never fails)
def test_the_summary_counts_the_graphs_solved_with_qr():
    qr = mrslam.replay(default_config("synthetic", {"solver.factorization": "qr"}), max_steps=2).summary
    assert qr["graphs"] >= 2 and qr["graphs_qr"] == qr["graphs"]
    cholesky = mrslam.replay(default_config("synthetic", {"solver.factorization": "cholesky"}), max_steps=2).summary
    assert cholesky["graphs"] == qr["graphs"] and cholesky["graphs_qr"] == 0


def test_on_start_gets_the_stream_once_before_the_first_submission(one_step_stream, monkeypatch):
    """The viewer takes a synthetic park's ground truth from the stream (Viewer.on_start)."""
    import mrslam.manager

    calls = []
    submit = mrslam.manager.MapManager.submit

    def recorded(self, *args, **kwargs):
        calls.append(("submit", None))
        return submit(self, *args, **kwargs)

    monkeypatch.setattr(mrslam.manager.MapManager, "submit", recorded)
    mrslam.replay(mrslam.default_config("synthetic"), stream=one_step_stream,
                  on_start=lambda stream: calls.append(("start", stream)),
                  on_step=lambda report, manager: calls.append(("step", report.submission)))
    assert calls[0] == ("start", one_step_stream) and [c for c, _ in calls].count("start") == 1
    assert [c for c, _ in calls[1:]] == ["submit", "step"] * ((len(calls) - 1) // 2) and len(calls) > 1
    assert one_step_stream.truth  # what the viewer takes from it
