"""The Python examples of README.md run, and print what the page says they print."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"


def _blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", README.read_text(encoding="utf-8"), flags=re.S | re.M)


def _run(code: str, where: Path, monkeypatch) -> list[str]:
    monkeypatch.chdir(where)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(README), "exec"), {"__name__": "__readme__"})
    return out.getvalue().splitlines()


def test_the_readme_has_its_examples():
    heads = [b.splitlines()[0] for b in _blocks()]
    assert len(heads) == 4, heads


def test_the_three_line_api_example(tmp_path, monkeypatch):
    (code,) = [b for b in _blocks() if "verify=True" in b]
    lines = _run(code, tmp_path, monkeypatch)
    assert lines[0] == "48 0"  # as its comment says
    poses, cycles, _ = lines[1].split(maxsplit=2)
    assert int(poses) > 0 and int(cycles) > 0


def test_the_own_data_example(tmp_path, monkeypatch):
    (code,) = [b for b in _blocks() if "LocalMap(" in b]
    assert _run(code, tmp_path, monkeypatch) == ["1 1 True"]  # as its comment says


@pytest.mark.slow
def test_the_viewer_example(tmp_path, monkeypatch):
    pytest.importorskip("rerun")
    (code,) = [b for b in _blocks() if "open_recording" in b]
    lines = _run(code, tmp_path, monkeypatch)
    assert (tmp_path / "replay.rrd").stat().st_size > 100_000 and lines and lines[0].startswith("r")


def test_the_cycle_basis_example(tmp_path, monkeypatch):
    (code,) = [b for b in _blocks() if "CycleBasis()" in b]
    (line,) = _run(code, tmp_path, monkeypatch)
    cycles, weight = line.split("] ")[0] + "]", line.split("] ")[1].split(" {")[0]
    assert sorted(map(sorted, eval(cycles))) == [["a", "b", "c"], ["a", "e", "f"]]  # two triangles, as it says
    assert float(weight) == 6.0
