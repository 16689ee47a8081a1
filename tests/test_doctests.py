"""The docstring examples of the public modules run (numpydoc Examples sections)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import numpy as np
import pytest

import mrslam


def _modules() -> list[str]:
    names = []
    for info in pkgutil.walk_packages(mrslam.__path__, prefix="mrslam."):
        if info.name.endswith("__main__"):
            continue
        names.append(info.name)
    return sorted(names)


def _as_pasted(module) -> dict:
    """What a user pasting an example has: ``np`` (numpydoc's convention) and the names of the
    module documented; everything else the example imports itself."""
    own = {k: v for k, v in vars(module).items() if getattr(v, "__module__", None) == module.__name__}
    own.update({k: getattr(module, k) for k in getattr(module, "__all__", ()) if hasattr(module, k)})
    return {"np": np, **own}


@pytest.mark.parametrize("name", _modules())
def test_docstring_examples_run(name):
    # run as pasted, not in the module's namespace: a user's report: examples used MapKey
    # and np without importing them, and passed only because the module had them
    module = importlib.import_module(name)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    failed = []
    for test in doctest.DocTestFinder().find(module):
        test.globs = _as_pasted(module)
        if runner.run(test, clear_globs=True).failed:
            failed.append(test.name)
    assert not failed, f"docstring examples of {name} failed: {failed}"


def test_the_mcb_examples_are_really_collected():
    from mrslam.mcb import basis

    finder = doctest.DocTestFinder()
    examples = sum(len(t.examples) for t in finder.find(basis))
    assert examples >= 8
