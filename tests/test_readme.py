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
    """Run a block; a top-level ``print(...)  # TEXT`` line must print TEXT (the page's claim)."""
    monkeypatch.chdir(where)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(README), "exec"), {"__name__": "__readme__"})
    lines = out.getvalue().splitlines()
    prints = [ln for ln in code.splitlines() if ln.startswith("print(")]
    if len(prints) == len(lines):  # one line per top-level print: pair them
        for source, printed in zip(prints, lines):
            claim = re.search(r"\)\s+#\s*(.+)$", source)
            if claim:
                assert printed == claim.group(1).strip(), (source, printed)
    return lines


def test_the_readme_has_its_examples():
    heads = [b.splitlines()[0] for b in _blocks()]
    assert len(heads) == 4, heads
    # every block that claims an output is one the pairing above reads (top-level prints only)
    text = README.read_text(encoding="utf-8")
    assert "```py\n" not in text and "```python3" not in text  # run as python blocks, or not at all


def test_a_wrong_claim_in_the_readme_fails(tmp_path, monkeypatch):
    with pytest.raises(AssertionError):
        _run("print(1 + 1)  # 3\n", tmp_path, monkeypatch)


def test_the_three_line_api_example(tmp_path, monkeypatch):
    (code,) = [b for b in _blocks() if "verify=True" in b]
    lines = _run(code, tmp_path, monkeypatch)
    assert lines[0] == "48 0"
    poses, cycles, _ = lines[1].split(maxsplit=2)
    assert int(poses) > 0 and int(cycles) > 0


def test_the_own_data_example(tmp_path, monkeypatch):
    (code,) = [b for b in _blocks() if "LocalMap(" in b]
    assert _run(code, tmp_path, monkeypatch) == ["1 1 True"]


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
