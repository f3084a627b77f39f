"""The ``>>>`` examples in the library's docstrings run and print what they show (the equivalent of
``--doctest-modules``, limited to importable library modules: ``__main__`` modules are entry points).

They run under the suite's float64 (conftest); an example whose output depends on the precision says
so in its text.  Each module is one test, so a failure names the module and the example.
"""

import doctest
import importlib
import pkgutil

import matplotlib
import pytest

import ripjax


def _modules_with_examples():
    names = []
    for info in pkgutil.walk_packages(ripjax.__path__, prefix="ripjax."):
        if info.name.rsplit(".", 1)[-1] == "__main__":
            continue
        spec = importlib.util.find_spec(info.name)
        if spec is None or spec.origin is None or not spec.origin.endswith(".py"):
            continue
        with open(spec.origin, encoding="utf-8") as fh:
            if ">>>" in fh.read():
                names.append(info.name)
    return sorted(names)


MODULES = _modules_with_examples()


def test_the_examples_are_found():
    # the modules that document their API with examples (a module that loses its examples is noticed)
    assert {"ripjax.trajectory", "ripjax.model", "ripjax.place", "ripjax.poles", "ripjax.metrics"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name, tmp_path, monkeypatch):
    matplotlib.use("Agg")  # examples that draw write files; no window
    monkeypatch.chdir(tmp_path)  # and write them here
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    tests = [t for t in finder.find(module, name, globs={}) if t.examples]
    assert tests, f"{name} has '>>>' text but no runnable example"
    for t in tests:
        runner.run(t)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name} (output above)"
