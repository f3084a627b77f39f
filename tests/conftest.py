"""Test configuration: the tests compare with float64 references, so x64 is enabled here.

The library never changes JAX's configuration; ``test_precision.py`` checks float32 in a subprocess.

Speed (issue #18): one persistent compilation cache for the whole suite, shared by the two xdist
workers, every subprocess (``RIPJAX_CACHE_DIR``) and the next run (``.pytest_cache/jax-cache`` in the
checkout, or ``$RIPJAX_TEST_CACHE_DIR``); the CLI runs in this process wherever the outputs, not the
process, are the subject (:func:`run_here`); the paper's reproduction is computed once per worker
(:func:`reproduction`; the files that use it share an xdist group, so once per run).
"""

import contextlib
import io
import os
from pathlib import Path
from typing import NamedTuple

import jax

jax.config.update("jax_enable_x64", True)

_CACHE = os.environ.get("RIPJAX_TEST_CACHE_DIR") or str(Path(__file__).resolve().parent.parent / ".pytest_cache"
                                                         / "jax-cache")
os.environ["RIPJAX_CACHE_DIR"] = _CACHE  # inherited by every subprocess and read by in-process CLI runs
jax.config.update("jax_compilation_cache_dir", _CACHE)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)
# start JAX's backends now, with one CPU device: an in-process CLI run (an entry point) would otherwise ask
# for one device per core if it were the first to touch JAX in a worker, and every later test of that
# worker would run sharded over two devices (which moves some results by an ulp and breaks test_sharding's
# one-device reference), depending on the order xdist hands out the tests
jax.devices()

import pytest  # noqa: E402

import ripjax  # noqa: E402
from ripjax.search.verify import numpy_dynamics, reference_run  # noqa: E402,F401  (re-exported to the tests)

WIRING_T = 0.5
"""The one horizon (s) of the wiring tests (tests of what a command writes, not of the physics): every
horizon compiles its own scan, so the suite uses as few as it can."""


@pytest.fixture(scope="session")
def lin():
    return ripjax.linearize()


@pytest.fixture(scope="session")
def gains(lin):
    A, B, _, _ = lin
    return {"C1": ripjax.place(A, B, ripjax.C1), "C2": ripjax.place(A, B, ripjax.C2)}


_REPRODUCTION = {}


def shared_reproduction():
    """The paper's reproduction (float64, the paper's settings), computed once per process: test_paper
    checks its numbers, test_cli_reproduce the command's wiring on the same result.  Returns
    ``(reproduction, progress messages)``."""
    if not _REPRODUCTION:
        from ripjax.paper.reproduce import compute_reproduction

        steps = []
        _REPRODUCTION["rep"] = (compute_reproduction(progress=steps.append), steps)
    return _REPRODUCTION["rep"]


@pytest.fixture(scope="session")
def reproduction():
    return shared_reproduction()[0]


# ---------------------------------------------------------------- the CLI in this process (test_cli*, shared)

_JAX_KEYS = ("jax_enable_x64", "jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs")


def run_here(argv):
    """``ripjax.cli.main(argv)`` in this process; argparse's own refusals come back as their exit code.

    The command configures JAX as an entry point does (precision, cache); the test process's settings
    are put back afterwards, so a ``--float32`` run does not change the tests after it.
    """
    from ripjax.cli import main

    saved = {k: getattr(jax.config, k) for k in _JAX_KEYS}
    try:
        return main([str(a) for a in argv])
    except SystemExit as exc:
        return exc.code
    finally:
        for k, v in saved.items():
            if getattr(jax.config, k) != v:
                jax.config.update(k, v)


class Ran(NamedTuple):
    """What :func:`run_captured` returns: the fields of ``subprocess.CompletedProcess`` that tests read."""

    returncode: int
    stdout: str
    stderr: str


def run_captured(argv, cwd=None):
    """:func:`run_here` with stdout and stderr captured (usable in module-scoped fixtures, where pytest's
    ``capsys`` is not), optionally in another working folder."""
    out, err = io.StringIO(), io.StringIO()
    old = os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = run_here(argv)
    finally:
        os.chdir(old)
    return Ran(code, out.getvalue(), err.getvalue())


def wait_for_pause(proc, point):
    """Read a child's stderr until the test hook says it stopped at ``point`` (``ripjax._testhook``);
    returns what it printed before.  Fails with the child's output if it exited first."""
    seen = []
    while True:
        line = proc.stderr.readline()
        if not line:
            out, err = proc.communicate()
            raise AssertionError(f"the child exited ({proc.returncode}) before the pause at {point}: "
                                 f"{''.join(seen)}{err}{out}")
        if line.strip() == f"ripjax: paused at {point}":
            return "".join(seen)
        seen.append(line)


@pytest.fixture
def here(tmp_path, monkeypatch):
    """A fresh working folder."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def rows(path):
    """A CSV file's rows as dicts."""
    import csv

    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# ---------------------------------------------------------------- a clean end of an xdist run

@pytest.hookimpl(tryfirst=True)
def pytest_sessionfinish(session):
    """In an xdist worker, ignore SIGINT once its session is over.  The "KeyboardInterrupt" printed inside
    JAX's gc callback after the 100 % line came from execnet: when a worker is still busy 5 s after the
    controller asked it to end, execnet sends the worker a SIGINT (``execnet/gateway_base.py``,
    ``_terminate_execution``: "sending ourselves a SIGINT"), and it landed in whatever ran then (JAX's gc
    callback, freeing the session's arrays), where Python prints it as "Exception ignored".  Once the
    session is over there is nothing left to interrupt."""
    if hasattr(session.config, "workerinput"):
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)


# ---------------------------------------------------------------- which files stay in one worker

KEEP_TOGETHER = {
    # files whose module-scoped fixtures are expensive (a server, a browser, a subprocess, a computed
    # report or sweep): under --dist loadgroup their tests would otherwise be spread over both workers,
    # and each worker would build the fixture again
    "test_animate.py", "test_checkpoint.py", "test_cli.py", "test_design.py", "test_design_browser.py",
    "test_design_server.py", "test_docs_site.py", "test_experiments.py", "test_imports.py", "test_plots.py",
    "test_precision.py", "test_report.py", "test_robust.py", "test_sharding.py",
}


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Mark the tests of :data:`KEEP_TOGETHER` with an ``xdist_group`` of their file (before xdist reads
    the marks); every other test is handed to whichever worker is free."""
    for item in items:
        name = item.path.name
        if name in KEEP_TOGETHER and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(name.removesuffix(".py")))
