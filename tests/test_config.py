"""Configuration files: defaults, the built-in copies, and errors that name what is wrong and where."""

from __future__ import annotations

import dataclasses
import os
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mrslam
from mrslam.config import (
    DEFAULT_CONFIG_NAMES,
    Config,
    config_from_dict,
    default_config,
    default_config_path,
    load_config,
)
from mrslam.errors import ConfigError

REPO_CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def test_victoria_park_default_is_the_paper_protocol():
    cfg = default_config()
    assert cfg == default_config("victoria_park") == Config()
    assert cfg.data.source == "victoria_park" and cfg.data.path == ""
    assert cfg.local_maps.segment_length == 40.0
    assert cfg.protocol.maps_per_robot == (21, 14, 13, 13, 17, 21)
    assert cfg.protocol.remainder == "drop"


def test_fixed_sections_have_the_agreed_defaults():
    for name in DEFAULT_CONFIG_NAMES:
        cfg = default_config(name)
        assert dataclasses.asdict(cfg.fusion) == {
            "min_shared_trees": 4, "min_shared_ratio": 0.3, "fuse_overlap": 0.5, "confidence": 0.99,
            "min_paired_nodes": 2,
        }
        assert cfg.regional.hops == 2
        assert cfg.solver.relinearize_threshold == 0.01 and cfg.solver.relinearize_skip == 1
        assert cfg.solver.root_prior_sigmas == (0.001, 0.001, 0.0001)
        assert cfg.solver.factorization == "auto"
        assert isinstance(cfg.fusion.min_shared_ratio, float) and isinstance(cfg.fusion.min_shared_trees, int)


def test_odometry_noise_scale_is_the_data_sets_calibration():
    # Victoria Park's file states odometry noise about 10x smaller than its drift (README); synthetic noise is true
    assert default_config("victoria_park").local_maps.odometry_sigma_scale == 10.0
    assert default_config("synthetic").local_maps.odometry_sigma_scale == 1.0
    assert default_config("synthetic_large").local_maps.odometry_sigma_scale == 1.0


def test_synthetic_defaults():
    cfg = default_config("synthetic")
    assert cfg.data.source == "synthetic"
    assert cfg.data.synthetic.robots == 4
    assert cfg.protocol.maps_per_robot == ()
    assert 20.0 <= cfg.local_maps.segment_length <= 40.0
    large = default_config("synthetic_large").data.synthetic
    assert large.robots * int(large.distance // default_config("synthetic_large").local_maps.segment_length) >= 500


@pytest.mark.parametrize("name", DEFAULT_CONFIG_NAMES)
def test_repository_configs_equal_the_built_in_ones(name):
    repo = REPO_CONFIGS / f"{name}.toml"
    assert repo.read_bytes() == default_config_path(name).read_bytes()
    assert load_config(repo) == default_config(name)


def test_every_repository_config_loads():
    files = sorted(REPO_CONFIGS.glob("*.toml"))
    assert {f.stem for f in files} >= set(DEFAULT_CONFIG_NAMES)
    for f in files:
        load_config(f)


def test_built_in_config_lives_in_the_package():
    path = Path(str(default_config_path("victoria_park")))
    assert path.parent == Path(mrslam.__file__).parent / "configs"


def test_default_config_works_from_any_folder(tmp_path):
    code = "from mrslam.config import default_config; print(default_config('synthetic').name)"
    # import mrslam from wherever this test process found it (site-packages after pip install, or the checkout)
    env = {**os.environ, "PYTHONPATH": str(Path(mrslam.__file__).resolve().parent.parent)}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "synthetic"


def test_unknown_default_name():
    with pytest.raises(ConfigError, match="no built-in configuration 'paris'"):
        default_config("paris")


def _write(tmp_path, text: str) -> Path:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p



def test_a_section_that_is_no_table_is_named_so_with_an_override_too(tmp_path):
    # helper-74's report: with --set regional.hops=1 the file's "regional = 3" was blamed on the
    # override, "regional is a setting, not a section"
    from mrslam.config import ConfigError, load_config

    path = tmp_path / "bad.toml"
    path.write_text("regional = 3\n")
    for overrides in (None, {"regional.hops": 1}):
        with pytest.raises(ConfigError, match=r"bad\.toml \[regional\]: expected a table, got integer 3$"):
            load_config(path, overrides)
    ok = tmp_path / "ok.toml"
    ok.write_text("")
    with pytest.raises(ConfigError, match=r"override regional\.hops\.x: regional\.hops is a setting, not a section"):
        load_config(ok, {"regional.hops.x": 1})  # a real setting still gets its own words


def test_a_config_path_with_a_nul_byte_is_a_config_error():
    # helper-74's report: Python's own "ValueError: embedded null byte", naming no file
    from mrslam.config import ConfigError, load_config, named_config

    for call in (load_config, named_config):
        with pytest.raises(ConfigError, match=r"^'a\\x00b\.toml': not a file path \(embedded null byte\)$"):
            call("a\0b.toml")

@pytest.mark.parametrize(
    "text, words",
    [
        ("[fusionn]\nconfidence = 0.9\n", ["unknown section [fusionn]", "fusion", "regional", "solver"]),
        ("colour = 'red'\n", ["unknown key 'colour'", "valid sections and keys: name, data"]),
        ("[fusion]\nmin_shared = 4\n", ["[fusion]", "unknown key 'min_shared'", "min_shared_trees, min_shared_ratio"]),
        ("[data.synthetic]\nrobot = 4\n", ["[data.synthetic]", "unknown key 'robot'", "robots"]),
        ("[fusion]\nmin_shared_trees = '4'\n", ["[fusion]", "min_shared_trees", "expected an integer, got string"]),
        ("[fusion]\nmin_shared_trees = 4.0\n", ["min_shared_trees", "expected an integer, got float"]),
        ("[fusion]\nmin_shared_trees = true\n", ["min_shared_trees", "expected an integer, got boolean"]),
        ("[local_maps]\nkeep_remainder = 1\n", ["[local_maps]", "keep_remainder", "expected a boolean"]),
        ("[solver]\nroot_prior_sigmas = [0.1, 0.1]\n", ["[solver]", "root_prior_sigmas", "3 numbers, got 2"]),
        ("[solver]\nroot_prior_sigmas = 0.1\n", ["root_prior_sigmas", "expected an array, got float"]),
        ("[solver]\nfactorization = \"LLT\"\n", ["[solver]", "factorization", "must be one of ['auto', 'cholesky', 'qr']"]),
        ("[solver]\nfactorization = 1\n", ["[solver]", "factorization", "expected a string, got integer"]),
        ("[protocol]\nmaps_per_robot = [21, 'x']\n", ["[protocol]", "maps_per_robot[1]", "integer"]),
        ("fusion = 3\n", ["[fusion]", "expected a table"]),
        ("[fusion]\nconfidence = 1.0\n", ["[fusion]", "confidence", "(0, 1)", "1.0"]),
        ("[fusion]\nmin_shared_ratio = 1.5\n", ["min_shared_ratio", "[0, 1]"]),
        ("[fusion]\nmin_paired_nodes = 0\n", ["min_paired_nodes", ">= 1"]),
        ("[fusion]\nmin_shared_trees = 1\n", ["[fusion]", "min_shared_trees", ">= 2", "two shared trees"]),
        ("[local_maps]\nsegment_length = 0\n", ["[local_maps]", "segment_length", "> 0"]),
        ("[local_maps]\nodometry_sigma_scale = 0\n", ["[local_maps]", "odometry_sigma_scale", "> 0"]),
        ("[fusion]\nfuse_overlap = 0\n", ["[fusion]", "fuse_overlap", "(0, 1]"]),
        ("[fusion]\nfuse_overlap = 1.5\n", ["[fusion]", "fuse_overlap", "(0, 1]"]),
        ("[regional]\nhops = -1\n", ["[regional]", "hops", ">= 0"]),
        ("[protocol]\nremainder = 'keep'\n", ["[protocol]", "remainder", "drop", "last_robot", "extra_robot"]),
        ("[protocol]\nmaps_per_robot = [21, 0]\n", ["maps_per_robot", "positive"]),
        ("[data]\nsource = 'paris'\n", ["[data]", "source", "victoria_park", "synthetic"]),
        ("[data.synthetic]\nsize = [100.0, -1.0]\n", ["[data.synthetic]", "size"]),
        ("[data.synthetic]\ndetection_probability = 0.0\n", ["detection_probability", "(0, 1]"]),
        ("[solver]\nrelinearize_threshold = nan\n", ["relinearize_threshold", "finite"]),
        ("[fusion\n", ["not valid TOML"]),
        # numbers beyond what the libraries take
        ("[solver]\nrelinearize_skip = 3000000000\n", ["[solver]", "relinearize_skip", "C int", "3000000000"]),
        ("[local_maps]\nsegment_length = 1" + "0" * 400 + "\n", ["[local_maps]", "segment_length", "too large for a float"]),
        ("[fusion]\nconfidence = 1" + "0" * 400 + "\n", ["[fusion]", "confidence", "too large for a float"]),
        ("[data.synthetic]\nobserve_every = 9223372036854775808\n", ["[data.synthetic]", "observe_every", "64-bit integer"]),
        ("[protocol]\nmaps_per_robot = [21, 99999999999999999999]\n", ["[protocol]", "maps_per_robot[1]", "64-bit integer"]),
        # sane ranges: values that validated but broke gtsam (RuntimeError) or localmap (OverflowError) later
        ("[solver]\nroot_prior_sigmas = [1e-200, 1e-200, 1e-200]\n", ["[solver]", "root_prior_sigmas", "[1e-09, 10]"]),
        ("[solver]\nroot_prior_sigmas = [0.001, 0.001, 1e3]\n", ["[solver]", "root_prior_sigmas", "[1e-09, 10]"]),
        ("[local_maps]\nodometry_sigma_scale = 1e200\n", ["[local_maps]", "odometry_sigma_scale", "[0.01, 1000]"]),
        ("[local_maps]\nodometry_sigma_scale = 1e-3\n", ["[local_maps]", "odometry_sigma_scale", "[0.01, 1000]"]),
        ("[data.synthetic]\nodometry_sigmas = [1e-9, 0.01, 0.004]\n", ["[data.synthetic]", "odometry_sigmas", "[0.0001, 1000]"]),
        ("[data.synthetic]\nbearing_sigma = 1e-200\n", ["[data.synthetic]", "bearing_sigma", "[0.0001, 1000]"]),
        ("[data.synthetic]\nrange_sigma = 1e200\n", ["[data.synthetic]", "range_sigma", "[0.0001, 1000]"]),
        # sizes a park cannot be built with: were numpy's "array is too big", a 218 TiB allocation,
        # "Maximum allowed dimension exceeded" (tracebacks), or a hang
        ("[data.synthetic]\ntrees = 9223372036854775807\n",
         ["[data.synthetic]", "trees", "[1, 1000000]", "9223372036854775807"]),
        ("[data.synthetic]\ntrees = 1000001\n", ["[data.synthetic]", "trees", "[1, 1000000]", "1000001"]),
        ("[data.synthetic]\nrobots = 1001\n", ["[data.synthetic]", "robots", "[1, 1000]", "1001"]),
        ("[data.synthetic]\ndistance = 1e13\n",
         ["[data.synthetic]: distance:", "distance = 1e+13 m at step_length = 1 m", "10,000,000,000,001 poses per robot",
          "2,000,000", "a shorter distance or a longer step_length"]),
        ("[data.synthetic]\nstep_length = 1e-300\n",
         ["[data.synthetic]: step_length:", "step_length = 1e-300 m", "6.2e+302 poses", "2,000,000"]),
        ("[data.synthetic]\ndistance = 2000000.0\n", ["[data.synthetic]: distance:", "2,000,001 poses"]),
        ("[data.synthetic]\ndistance = 1e300\nstep_length = 1e-300\n", ["[data.synthetic]", "over 1e+308 poses"]),
        # was "ValueError: embedded null byte" from the reader
        ('[data]\npath = "a\\u0000b"\n', ["[data]", "path", "NUL", "'a\\x00b'"]),
        # a cross-section check, reported under the section whose key is wrong
        ("[data]\nsource = 'synthetic'\n[protocol]\nmaps_per_robot = [21, 14, 13, 13, 17, 21]\n",
         ["[protocol]", "maps_per_robot", "6 counts for 4 synthetic robots"]),
        ("[data]\nsource = 'synthetic'\n[data.synthetic]\nrobots = 2\n[protocol]\nmaps_per_robot = [3]\n",
         ["[protocol]", "maps_per_robot", "1 counts for 2 synthetic robots"]),
    ],
)
def test_bad_config_names_file_section_and_key(tmp_path, text, words):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    for w in words:
        assert w in msg, (w, msg)


def test_a_file_that_is_not_utf8_is_a_config_error_naming_it(tmp_path):
    path = tmp_path / "b.toml"
    path.write_bytes(b"\xff\xfe")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    msg = str(info.value)
    assert msg.startswith(str(path)) and "UTF-8" in msg and "0xff" in msg, msg


def test_range_bounds_are_accepted(tmp_path):
    cfg = load_config(_write(tmp_path, "[solver]\nroot_prior_sigmas = [1e-9, 10, 10]\n"
                                       "[local_maps]\nodometry_sigma_scale = 0.01\n"))
    assert cfg.solver.root_prior_sigmas == (1e-9, 10.0, 10.0) and cfg.local_maps.odometry_sigma_scale == 0.01
    cfg = load_config(_write(tmp_path, "[local_maps]\nodometry_sigma_scale = 1000\n"
                                       "[data.synthetic]\nodometry_sigmas = [1e-4, 1e3, 1e3]\nrange_sigma = 1e-4\n"))
    assert cfg.local_maps.odometry_sigma_scale == 1000.0 and cfg.data.synthetic.range_sigma == 1e-4


def test_synthetic_size_limits_are_accepted_up_to_the_bound(tmp_path):
    from mrslam.datasets.synthetic import MAX_POSES, MAX_ROBOTS, MAX_TOTAL_POSES, MAX_TREES

    cfg = load_config(_write(tmp_path, f"[data.synthetic]\nrobots = {MAX_ROBOTS}\ntrees = {MAX_TREES}\n"
                                       f"distance = {MAX_TOTAL_POSES // MAX_ROBOTS - 1}.0\nstep_length = 1.0\n"
                                       "observe_every = 9223372036854775807\n"))
    assert (cfg.data.synthetic.robots, cfg.data.synthetic.trees) == (MAX_ROBOTS, MAX_TREES)
    cfg = load_config(_write(tmp_path, f"[data.synthetic]\nrobots = 2\ndistance = {MAX_POSES - 1}.0\n"
                                       "step_length = 1.0\n"))  # two runs of MAX_POSES: MAX_TOTAL_POSES in all
    assert (cfg.data.synthetic.robots, cfg.data.synthetic.distance) == (2, MAX_POSES - 1)
    assert 2 * MAX_POSES == MAX_TOTAL_POSES  # (so the file above is exactly at the bound)
    cfg = load_config(_write(tmp_path, "[data.synthetic]\ndistance = 1e300\nstep_length = 1e297\n"))
    assert cfg.data.synthetic.distance == 1e300  # 1,001 poses: only the ratio counts


def test_synthetic_size_limits_are_far_above_every_built_in_config():
    from mrslam.datasets.synthetic import MAX_POSES, MAX_ROBOTS, MAX_TREES

    for name in DEFAULT_CONFIG_NAMES:
        syn = default_config(name).data.synthetic
        assert 100 * syn.robots <= MAX_ROBOTS and 1000 * syn.trees <= MAX_TREES, name
        assert 500 * (round(syn.distance / syn.step_length) + 1) <= MAX_POSES, name


def test_the_docstrings_state_the_synthetic_size_limits():
    from mrslam import config as config_module
    from mrslam.datasets import synthetic as synthetic_module

    for doc in (config_module.__doc__, config_module.SyntheticConfig.__doc__, synthetic_module.synthetic_park.__doc__):
        for limit in (synthetic_module.MAX_ROBOTS, synthetic_module.MAX_TREES, synthetic_module.MAX_POSES,
                      synthetic_module.MAX_TOTAL_POSES):
            assert f"{limit:,}" in " ".join(doc.split()), (limit, doc[:60])


def test_a_data_path_with_a_nul_is_refused_in_python_too():
    with pytest.raises(ConfigError, match=r"^<dict> \[data\]: path: must not contain a NUL character, got 'a\\x00b'$"):
        config_from_dict({"data": {"path": "a\0b"}})


_UNBUILDABLE = [  # the reviewer's reproductions: each was a traceback (exit 1), or ran out of memory
    ('[data]\nsource = "synthetic"\n[data.synthetic]\nrobots = 2\ntrees = 9223372036854775807\n'
     "[protocol]\nmaps_per_robot = []\n", "[data.synthetic]: trees: must be in [1, 1000000]"),
    ('[data]\nsource = "synthetic"\n[data.synthetic]\nrobots = 2\ndistance = 1e13\n'
     "[protocol]\nmaps_per_robot = []\n", "[data.synthetic]: distance: distance = 1e+13 m"),
    ('[data]\nsource = "synthetic"\n[data.synthetic]\nrobots = 2\nstep_length = 1e-300\n'
     "[protocol]\nmaps_per_robot = []\n", "[data.synthetic]: step_length: distance = 620 m at step_length = 1e-300 m"),
    ('[data]\nsource = "victoria_park"\npath = "a\\u0000b"\n', "[data]: path: must not contain a NUL character"),
    ('[data]\nsource = "victoria_park"\npath = "/dev/zero"\n',
     "bad.toml [data] path: /dev/zero: cannot read data file: it is a character device"),
]


@pytest.mark.skipif(not os.path.exists("/dev/zero") or sys.platform == "win32", reason="needs /dev/zero and rlimits")
@pytest.mark.parametrize("text, needle", _UNBUILDABLE, ids=["trees", "distance", "step_length", "nul_path", "dev_zero"])
def test_the_cli_refuses_unbuildable_data_settings_in_one_line(tmp_path, text, needle):
    import resource

    def _cap_memory():  # so that a regression fails with a MemoryError instead of filling the machine
        resource.setrlimit(resource.RLIMIT_AS, (8 << 30, 8 << 30))

    path = _write(tmp_path, text)
    env = {**os.environ, "PYTHONPATH": str(Path(mrslam.__file__).resolve().parent.parent)}
    proc = subprocess.run(
        [sys.executable, "-m", "mrslam", "replay", str(path), "--viewer", "none", "-q", "--steps", "1"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL,
        preexec_fn=_cap_memory,
    )
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, (proc.returncode, proc.stderr)
    assert needle in lines[0], (needle, lines[0])


def test_a_synthetic_protocol_with_one_count_per_robot_validates(tmp_path):
    cfg = load_config(_write(tmp_path, "[data]\nsource = 'synthetic'\n[data.synthetic]\nrobots = 2\n"
                                       "[protocol]\nmaps_per_robot = [3, 1]\n"))
    assert cfg.protocol.maps_per_robot == (3, 1)
    # Victoria Park has one run, dealt to as many robots as there are counts
    assert load_config(_write(tmp_path, "[protocol]\nmaps_per_robot = [50, 49]\n")).protocol.maps_per_robot == (50, 49)


def test_name_defaults_to_the_file_stem(tmp_path):
    # regression: a synthetic config without a name was titled "victoria_park"
    path = tmp_path / "my_park.toml"
    path.write_text("[data]\nsource = 'synthetic'\n[protocol]\nmaps_per_robot = []\n")
    assert load_config(path).name == "my_park"
    assert config_from_dict({"data": {"source": "synthetic"}, "protocol": {"maps_per_robot": []}}).name == "synthetic"
    assert config_from_dict({}).name == "victoria_park" and config_from_dict({"name": "x"}).name == "x"
    for name in DEFAULT_CONFIG_NAMES:  # the built-in files name themselves
        assert default_config(name).name == name


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.toml")


def test_partial_file_takes_defaults(tmp_path):
    cfg = load_config(_write(tmp_path, 'name = "mine"\n[fusion]\nmin_shared_trees = 6\n[local_maps]\nsegment_length = 25\n'))
    assert cfg.name == "mine" and cfg.fusion.min_shared_trees == 6
    assert cfg.local_maps.segment_length == 25.0 and isinstance(cfg.local_maps.segment_length, float)
    assert cfg.fusion.confidence == 0.99 and cfg.protocol == Config().protocol


def test_configs_are_frozen():
    cfg = default_config()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.fusion.confidence = 0.5  # type: ignore[misc]


@settings(max_examples=50, deadline=None)
@given(
    st.integers(2, 50),
    st.floats(0.0, 1.0),
    st.floats(0.001, 0.999),
    st.integers(1, 10),
    st.lists(st.integers(1, 30), max_size=8),
    st.floats(0.001, 1.0),
)
def test_valid_values_round_trip(trees, ratio, confidence, paired, counts, overlap):
    table = {
        "fusion": {"min_shared_trees": trees, "min_shared_ratio": ratio, "fuse_overlap": overlap,
                   "confidence": confidence, "min_paired_nodes": paired},
        "protocol": {"maps_per_robot": counts},
    }
    cfg = config_from_dict(table)
    assert dataclasses.asdict(cfg.fusion) == table["fusion"]
    assert cfg.protocol.maps_per_robot == tuple(counts)
    assert config_from_dict(dataclasses.asdict(cfg)) == cfg


@pytest.mark.parametrize("module", ['mrslam.config'])
def test_docstring_examples_run(module):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def test_a_relative_data_path_is_taken_from_the_config_files_folder(tmp_path, monkeypatch):
    conf = tmp_path / "conf"
    conf.mkdir()
    (conf / "my.toml").write_text('[data]\npath = "data/vp.txt"\n')
    (conf / "abs.toml").write_text(f'[data]\npath = "{tmp_path / "x.txt"}"\n')
    (conf / "none.toml").write_text('[data]\npath = ""\n')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert load_config(conf / "my.toml").data.path == str(conf / "data" / "vp.txt")
    # absolute, so that it still names the file after a chdir (a user's report: it was
    # "../conf/data/vp.txt", which the replay then looked for from the new folder)
    relative = load_config("../conf/my.toml")
    assert relative.data.path == str(elsewhere / ".." / "conf" / "data" / "vp.txt")
    (conf / "data").mkdir()
    (conf / "data" / "vp.txt").write_text("")
    monkeypatch.chdir(tmp_path)
    assert Path(relative.data.path).is_file()
    monkeypatch.chdir(elsewhere)
    (conf / "dots.toml").write_text('[data]\npath = "link/../vp.txt"\n')  # joined, not normalised
    assert load_config(conf / "dots.toml").data.path == str(conf / "link" / ".." / "vp.txt")
    (conf / "nouser.toml").write_text('[data]\npath = "~nosuchuser-mrslam/vp.txt"\n')
    with pytest.raises(ConfigError, match=r"nouser.toml \[data\]: path: cannot expand '~nosuchuser-mrslam/vp.txt'"):
        load_config(conf / "nouser.toml")
    assert load_config(conf / "abs.toml").data.path == str(tmp_path / "x.txt")
    assert load_config(conf / "none.toml").data.path == ""


_BAD_SETTINGS = {
    ("fusion", "min_shared_trees"): 1,
    ("fusion", "min_shared_ratio"): 1.5,
    ("fusion", "fuse_overlap"): 0.0,
    ("fusion", "confidence"): 1.0,
    ("fusion", "min_paired_nodes"): 0,
    ("regional", "hops"): -1,
    ("solver", "relinearize_threshold"): -0.1,
    ("solver", "relinearize_skip"): 0,
}


def test_every_setting_rule_has_a_bad_value_case():
    from mrslam.config import _SETTING_RULES

    assert set(_BAD_SETTINGS) == {(s, k) for s, rules in _SETTING_RULES.items() for k in rules}


@pytest.mark.parametrize("section, key", sorted(_BAD_SETTINGS))
def test_the_loader_and_the_manager_refuse_a_setting_by_the_same_rule(section, key):
    from mrslam.config import _SETTING_RULES, read_setting

    bad = _BAD_SETTINGS[section, key]
    text = _SETTING_RULES[section][key].text
    with pytest.raises(ConfigError) as from_file:
        config_from_dict({section: {key: bad}})
    with pytest.raises(ConfigError) as from_python:
        read_setting(SimpleNamespace(**{key: bad}), section, key)
    assert f"[{section}]: {key}: {text}, got {bad!r}" in str(from_file.value)
    assert str(from_python.value) == f"[{section}] {key} {text}, got {bad!r}"


def test_read_setting_defaults_are_the_default_config():
    from mrslam.config import _SETTING_RULES, read_setting

    cfg = config_from_dict({})
    for section, rules in _SETTING_RULES.items():
        for key in rules:
            assert read_setting(None, section, key) == getattr(getattr(cfg, section), key)
            assert read_setting(SimpleNamespace(), section, key) == getattr(getattr(cfg, section), key)


def test_synthetic_runs_that_are_too_many_together_are_refused(tmp_path):
    # regression: each setting was bounded alone, so 1,000 robots of 2,000,000 poses (about 1.5 TB) were accepted
    with pytest.raises(ConfigError, match=r"\[data\.synthetic\]: robots: robots = 1000 runs of 10,001 poses "
                                          r"\(distance = 10000 m at step_length = 1 m\) give 10,001,000 poses, "
                                          r"more than the 4,000,000 allowed in all \(MAX_TOTAL_POSES\); give fewer"):
        load_config(_write(tmp_path, "[data.synthetic]\nrobots = 1000\ndistance = 10000.0\nstep_length = 1.0\n"))
    # named by the setting that grew most from its default (it always said robots)
    with pytest.raises(ConfigError, match=r"distance: robots = 3 runs of 2,000,000 poses"):  # the runs grew most
        load_config(_write(tmp_path, "[data.synthetic]\nrobots = 3\ndistance = 1999999.0\nstep_length = 1.0\n"))
    with pytest.raises(ConfigError, match=r"step_length: robots = 4 runs of 1,000,001 poses"):
        load_config(_write(tmp_path, "[data.synthetic]\ndistance = 620.0\nstep_length = 0.00062\n"))


def test_a_missing_config_names_the_built_in_ones(tmp_path):
    # a mistyped built-in name ("victoria") only said "configuration file not found"
    with pytest.raises(ConfigError, match=r"victoria: configuration file not found; did you mean the built-in "
                                          r"'victoria_park'\? \(built-in configurations: victoria_park, synthetic, "
                                          r"synthetic_large\)$"):
        load_config(tmp_path / "victoria")
    with pytest.raises(ConfigError, match=r"nope\.toml: configuration file not found; built-in configurations: "
                                          r"victoria_park, synthetic, synthetic_large$"):
        load_config(tmp_path / "nope.toml")


def test_overrides_replace_settings_and_are_checked_like_the_file(tmp_path, monkeypatch):
    from mrslam.config import parse_override

    assert parse_override("fusion.confidence=0.99") == ("fusion.confidence", 0.99)
    assert parse_override(" protocol.maps_per_robot = [3, 2] ") == ("protocol.maps_per_robot", [3, 2])
    assert parse_override("data.source=synthetic") == ("data.source", "synthetic")  # a bare word is text
    assert parse_override('name="my run"') == ("name", "my run")
    for bad in ("fusion.confidence", "=3", "fusion..confidence=1", "fusion. confidence=1"):
        with pytest.raises(ConfigError, match="expected SECTION.KEY=VALUE"):
            parse_override(bad)
    cfg = default_config("synthetic", {"data.synthetic.robots": 2, "fusion.confidence": 0.99})
    assert (cfg.data.synthetic.robots, cfg.fusion.confidence) == (2, 0.99)
    assert default_config("synthetic").data.synthetic.robots == 4  # the built-in copy is as it was
    path = _write(tmp_path, "[regional]\nhops = 3\n")
    assert load_config(path, {"regional.hops": 1}).regional.hops == 1 and load_config(path).regional.hops == 3
    with pytest.raises(ConfigError, match=r"bad\.toml \(with overrides regional\.hopz=1\) \[regional\]: unknown key 'hopz'"):
        load_config(path, {"regional.hopz": 1})
    with pytest.raises(ConfigError, match=r"\[regional\]: hops: must be >= 0, got -1"):
        load_config(path, {"regional.hops": -1})
    with pytest.raises(ConfigError, match=r"bad\.toml override regional: regional is a section; set one of its keys$"):
        load_config(path, {"regional": 1})
    with pytest.raises(ConfigError, match=r"override regional\.hops\.x: regional\.hops is a setting, not a section$"):
        load_config(path, {"regional.hops.x": 1})
    with pytest.raises(ConfigError, match=r"bad\.toml override name\.x: name is a setting, not a section$"):
        load_config(path, {"name.x": 1})
    # a data path given on the command line is the user's, from the current folder (the file's are from its own)
    (tmp_path / "sub").mkdir()
    cfg_path = _write(tmp_path / "sub", '[data]\npath = "in_sub.txt"\n')
    monkeypatch.chdir(tmp_path)
    assert load_config(cfg_path).data.path == str(tmp_path / "sub" / "in_sub.txt")
    assert load_config(cfg_path, {"data.path": "here.txt"}).data.path == str(tmp_path / "here.txt")


def test_override_messages_name_the_option_the_user_typed(capsys):
    # a user's report: default_config(..., overrides=...) said "(with --set ...)" to a Python caller
    from mrslam.cli import main

    with pytest.raises(ConfigError, match=r"^synthetic \(with overrides fusion\.confidnce=0\.9\) \[fusion\]: unknown key"):
        default_config("synthetic", {"fusion.confidnce": 0.9})
    assert main(["replay", "synthetic", "--set", "fusion.confidnce=0.9", "--viewer", "none"]) == 2
    assert "synthetic (with --set fusion.confidnce=0.9) [fusion]: unknown key 'confidnce'" in capsys.readouterr().err
    assert main(["replay", "synthetic", "--set", "regional=1", "--viewer", "none"]) == 2
    assert "synthetic --set regional: regional is a section; set one of its keys" in capsys.readouterr().err
    with pytest.raises(ConfigError, match=r"^synthetic override regional: regional is a section"):
        default_config("synthetic", {"regional": 1})  # the command line's words did not stay behind


def test_a_synthetic_config_gets_the_parks_defaults_where_it_says_nothing(tmp_path):
    # a user's report: a file with source = "synthetic" ran with Victoria Park's odometry scale
    # of 10 (covariances 100x too large: RMSE 0.140 m against 0.105 m at 1) and was refused for
    # Victoria Park's six maps_per_robot counts
    from mrslam.config import SOURCE_DEFAULTS

    cfg = load_config(_write(tmp_path, "[data]\nsource = 'synthetic'\n[data.synthetic]\nrobots = 2\n"))
    assert (cfg.local_maps.segment_length, cfg.local_maps.odometry_sigma_scale) == (30.0, 1.0)
    assert cfg.protocol.maps_per_robot == () and cfg.local_maps.keep_remainder is False
    built_in = default_config("synthetic")  # the same values as the shipped synthetic park
    assert (built_in.local_maps, built_in.protocol.maps_per_robot) == (cfg.local_maps, ())
    assert set(SOURCE_DEFAULTS) == {"synthetic"}
    # what the file says wins, and so does an override
    cfg = load_config(_write(tmp_path, "[data]\nsource = 'synthetic'\n[local_maps]\nodometry_sigma_scale = 3.0\n"),
                      {"local_maps.segment_length": 25.0})
    assert (cfg.local_maps.segment_length, cfg.local_maps.odometry_sigma_scale) == (25.0, 3.0)
    # Victoria Park keeps the dataclasses' defaults, and a bad section is still refused as one
    assert load_config(_write(tmp_path, "[regional]\nhops = 1\n")).local_maps.odometry_sigma_scale == 10.0
    with pytest.raises(ConfigError, match=r"local_maps"):
        config_from_dict({"data": {"source": "synthetic"}, "local_maps": 3})


def test_python_overrides_take_numpy_numbers_and_must_be_a_mapping():
    # a user's report: regional.hops=np.int64(3) was refused ("expected an integer, got int64")
    # while np.float64 passed and the manager takes both; a str of overrides, or load_config(None),
    # was a raw ValueError / TypeError from deep inside
    import numpy as np
    from fractions import Fraction

    cfg = default_config("synthetic", {"regional.hops": np.int64(3), "fusion.confidence": np.float32(0.5),
                                       "fusion.min_shared_ratio": Fraction(1, 4)})
    assert type(cfg.regional.hops) is int and cfg.regional.hops == 3
    assert type(cfg.fusion.confidence) is float and cfg.fusion.confidence == 0.5
    assert cfg.fusion.min_shared_ratio == 0.25
    for bad in (np.float64(3.0), np.bool_(True), True):
        with pytest.raises(ConfigError, match=r"\[regional\]: hops: expected an integer"):
            default_config("synthetic", {"regional.hops": bad})
    for overrides in ("regional.hops=3", [("regional.hops", 3)]):
        with pytest.raises(TypeError, match=r"^synthetic: overrides must be a mapping of dotted key -> value"):
            default_config("synthetic", overrides)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^load_config: path must be a file name \(str or path-like\), got NoneType$"):
        load_config(None)  # type: ignore[arg-type]


def test_switching_data_source_by_override_says_to_start_from_the_other_config(tmp_path, capsys):
    # the last session's note: --set data.source=synthetic on the Victoria Park file failed on
    # that file's six maps_per_robot counts with no word on why they were there
    from mrslam.cli import main

    hint = ("(data.source='synthetic' keeps the rest of victoria_park, written for 'victoria_park': "
            "start from the built-in 'synthetic' config instead)")
    with pytest.raises(ConfigError, match=r"maps_per_robot: 6 counts for 4 synthetic robots") as err:
        default_config("victoria_park", {"data.source": "synthetic"})
    assert str(err.value).endswith(hint)
    assert main(["replay", "--set", "data.source=synthetic", "--viewer", "none", "-q"]) == 2
    assert capsys.readouterr().err.rstrip().endswith(hint)
    # an error of its own (not the switch's) has no hint; nor one without a switch of source
    for overrides in ({"data.source": "synthetic", "fusion.confidence": 2}, {"fusion.confidence": 2},
                      {"data.source": "victoria_park", "fusion.confidence": 2}):
        with pytest.raises(ConfigError) as err:
            default_config("victoria_park", overrides)
        assert "start from the built-in" not in str(err.value), overrides
    # a user's file names itself; a switch that works needs no hint
    path = _write(tmp_path, "[protocol]\nmaps_per_robot = [3, 3]\n")
    with pytest.raises(ConfigError, match=rf"keeps the rest of {re.escape(str(path))}, written for 'victoria_park'"):
        load_config(path, {"data.source": "synthetic"})
    assert load_config(path, {"data.source": "synthetic", "data.synthetic.robots": 2}).data.source == "synthetic"


@pytest.mark.parametrize("name", ["victoria_park", "synthetic"])
def test_a_whole_section_as_an_override_is_refused_whatever_the_file_holds(name):
    # a user's report: data.synthetic={robots=2} was refused on synthetic (its file has the
    # table) and taken on victoria_park (whose file has none)
    with pytest.raises(ConfigError, match=rf"^{name} override data\.synthetic: data\.synthetic is a section; set one"):
        default_config(name, {"data.synthetic": {"robots": 2}})
    assert default_config(name, {"data.synthetic.robots": 2}).data.synthetic.robots == 2
    # review: a key below a setting was "a setting, not a section" only where the file sets it
    for dotted, setting in (("fusion.confidence.x", "fusion.confidence"), ("data.synthetic.size.x", "data.synthetic.size")):
        with pytest.raises(ConfigError, match=rf"^{name} override {re.escape(dotted)}: {re.escape(setting)} is a setting, not a section$"):
            default_config(name, {dotted: 1})


def test_overrides_of_a_built_in_config_name_it_and_text_stays_text():
    # the messages showed the package's internal path (site-packages/.../synthetic.toml) for a built-in config
    with pytest.raises(ConfigError, match=r"^synthetic \(with overrides fusion\.confidence=2\) \[fusion\]: confidence: "):
        default_config("synthetic", {"fusion.confidence": 2})
    # a setting that is text takes the value as written: name=2024 was the integer 2024 (refused)
    from mrslam.config import parse_override

    for text, value in [("name=2024", "2024"), ("name=true", "true"), ("data.source=synthetic", "synthetic"),
                        ('name="quoted"', "quoted"), ("fusion.confidence=0.9", 0.9), ("regional.hops=2", 2)]:
        assert parse_override(text) == (text.partition("=")[0], value), text
    assert default_config(overrides=dict([parse_override("name=2024")])).name == "2024"
    # ~nosuchuser in a data.path override is a ConfigError like the file's (it was gtsam's "the solver failed")
    with pytest.raises(ConfigError, match=r"^victoria_park override data\.path: cannot expand '~nosuchuser-mrslam/x"):
        default_config(overrides={"data.path": "~nosuchuser-mrslam/x.txt"})


def test_named_config_reads_a_file_of_a_built_ins_name_and_says_when_it_is_the_files_fault(tmp_path, monkeypatch):
    from mrslam.config import default_config_path, named_config

    monkeypatch.chdir(tmp_path)
    assert named_config("synthetic").name == "synthetic"  # no such file here: the built-in
    (tmp_path / "synthetic").mkdir()
    assert named_config("synthetic").data.source == "synthetic"  # a folder is no config
    (tmp_path / "synthetic").rmdir()
    (tmp_path / "synthetic").write_text(default_config_path("victoria_park").read_text())
    assert named_config("synthetic").data.source == "victoria_park"  # the file wins, as in mrslam replay
    # an override's error is not the file's: no advice to rename it
    with pytest.raises(ConfigError) as bad_override:
        named_config("synthetic", {"fusion.confidence": 5})
    assert "must be in (0, 1)" in str(bad_override.value) and "shadows" not in str(bad_override.value)
    (tmp_path / "synthetic").write_text("junk [\n")
    with pytest.raises(ConfigError, match="shadows the built-in config 'synthetic': rename it"):
        named_config("synthetic", {"fusion.confidence": 0.9})
    # a Path is always a path
    (tmp_path / "synthetic").unlink()
    with pytest.raises(ConfigError, match="configuration file not found"):
        named_config(Path("synthetic"))
