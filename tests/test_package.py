"""The installed package: typing marker, lazy public names, light import."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import mrslam

ROOT = Path(__file__).resolve().parent.parent


def test_the_package_ships_its_pep561_marker():
    # without py.typed, type checkers ignore the package's annotations once it is installed
    assert (Path(mrslam.__file__).parent / "py.typed").is_file()
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    assert "py.typed" in data["mrslam"]


def test_dir_lists_the_lazy_public_names():
    names = dir(mrslam)
    for name in mrslam.__all__:
        assert name in names, name
        assert getattr(mrslam, name) is not None


def test_submodules_are_attributes_after_a_plain_import():
    # regression: README writes mrslam.runner.demo_run(), mrslam.datasets.victoria_park(), ... but after
    # `import mrslam` alone they were AttributeErrors (only `import mrslam.runner` made them work)
    code = ("import sys, mrslam; print(mrslam.datasets.victoria_park.__name__, mrslam.runner.demo_run.__name__, "
            "mrslam.localmap.build_local_maps.__name__, 'runner' in dir(mrslam)); mrslam.nosuch")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert out.stdout.split() == ["victoria_park", "demo_run", "build_local_maps", "True"], out.stderr
    assert out.stderr.strip().endswith("AttributeError: module 'mrslam' has no attribute 'nosuch'"), out.stderr
    for name in mrslam._SUBMODULES:
        assert (Path(mrslam.__file__).parent / name).with_suffix(".py").is_file() or \
            (Path(mrslam.__file__).parent / name / "__init__.py").is_file(), name


def test_importing_mrslam_loads_neither_gtsam_nor_rerun():
    code = "import sys, mrslam; dir(mrslam); print(sorted(m for m in ('gtsam', 'rerun') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_package_and_its_typical_use_type_check(tmp_path):
    # mypy (pinned in the test extra) over mrslam/ (pyproject's [tool.mypy]) and over
    # tests/typing_usage.py: how users call the API, e.g. fuse(weights=dict[int, float])
    out = subprocess.run(
        [sys.executable, "-m", "mypy", "--cache-dir", str(tmp_path / "cache"), "mrslam", "tests/typing_usage.py"],
        cwd=ROOT, capture_output=True, text=True,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "Success: no issues found" in out.stdout
