"""Test configuration: the tests compare with float64 references, so x64 is enabled here.

The library never changes JAX's configuration; ``test_precision.py`` checks float32 in a subprocess.
"""

import jax

jax.config.update("jax_enable_x64", True)

import pytest  # noqa: E402

import ripjax  # noqa: E402
from ripjax.search.verify import numpy_dynamics, reference_run  # noqa: E402,F401  (re-exported to the tests)


@pytest.fixture(scope="session")
def lin():
    return ripjax.linearize()


@pytest.fixture(scope="session")
def gains(lin):
    A, B, _, _ = lin
    return {"C1": ripjax.place(A, B, ripjax.C1), "C2": ripjax.place(A, B, ripjax.C2)}


# ---------------------------------------------------------------- the CLI in this process (test_cli*, shared)

def run_here(argv):
    """``ripjax.cli.main(argv)`` in this process; argparse's own refusals come back as their exit code."""
    from ripjax.cli import main

    try:
        return main([str(a) for a in argv])
    except SystemExit as exc:
        return exc.code


@pytest.fixture
def here(tmp_path, monkeypatch):
    """A fresh working folder, without the persistent compilation cache."""
    monkeypatch.setenv("RIPJAX_CACHE_DIR", "off")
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
