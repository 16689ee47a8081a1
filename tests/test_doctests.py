"""The docstring examples of the public modules run (numpydoc Examples sections)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import mrslam


def _modules() -> list[str]:
    names = []
    for info in pkgutil.walk_packages(mrslam.__path__, prefix="mrslam."):
        if info.name.endswith("__main__"):
            continue
        names.append(info.name)
    return sorted(names)


@pytest.mark.parametrize("name", _modules())
def test_docstring_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} docstring example(s) of {name} failed"


def test_the_mcb_examples_are_really_collected():
    from mrslam.mcb import basis

    finder = doctest.DocTestFinder()
    examples = sum(len(t.examples) for t in finder.find(basis))
    assert examples >= 8
