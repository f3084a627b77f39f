"""``ripjax design`` as a server: malformed requests, a port in use, bad command lines, a missing extra.

The server (a subprocess) must answer every bad request with a clear message and keep serving; nothing
here needs a browser.  It is the one server of this file and ``test_design_browser.py`` (one xdist group:
one worker runs both files, one after the other, and the server starts once; issue 18), in float64 for
the browser's comparisons with this process's library; that ``ripjax design`` computes in float32 unless
given ``--float64`` is checked at the entry point (:func:`test_the_server_computes_in_float32_unless_asked`).
The command-line refusals (bad options, a port in use) run ``python -m ripjax.design``'s
:func:`ripjax.design.main` in this process: the message and the exit code are the subject, not the
process (issue 18); a refusal that failed to happen would start a server, which these tests forbid
(:func:`refused`).
"""

from __future__ import annotations

import contextlib
import io
import json
import socket
import urllib.error
import urllib.request

import jax
import pytest

pytest.importorskip("bokeh", reason='needs the design extra: pip install ".[design]"')
pytestmark = [pytest.mark.slow,  # a real server process
              pytest.mark.xdist_group("design")]  # the server of test_design_browser.py

from ripjax.design.testing import SHARED_ARGS, release_shared_server, shared_server  # noqa: E402


@pytest.fixture(scope="module")
def server(request):
    srv = shared_server(*SHARED_ARGS)  # --grid 21 --sobol 256 --float64
    yield srv
    release_shared_server(request, *SHARED_ARGS)


def _get(url, timeout=60):
    try:
        with urllib.request.urlopen(url, timeout=timeout) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


def _api(server, query):
    status, body = _get(server.url + "api/" + query)
    return status, json.loads(body)


def _healthy(server):
    assert server.alive()
    status, body = _api(server, "health")
    assert status == 200 and body["ok"] is True


@pytest.mark.parametrize("query, message", [
    ("evaluate?poles=banana", "unknown pole set"),
    ("evaluate?poles=-1,-5,-1%2B3j", "expected 4 poles"),
    ("evaluate?poles=-1,-5,-1%2B3j,-2-3j", "conjugate pairs"),
    ("evaluate?poles=-1e6,-5,-1%2B3j,-1-3j", "too fast"),
    ("evaluate?poles=nan,-5,-1%2B3j,-1-3j", "finite"),
    ("evaluate?poles=C2&grid=100000", "too large"),
    ("evaluate?poles=C2&grid=2", "too small"),
    ("evaluate?poles=C2&grid=abc", "whole number"),
    ("evaluate?poles=C2&plane=x9x9", "unknown plane"),
    ("evaluate?poles=" + "1" * 600, "too long"),
    ("evaluate?poles=optimized:nosuch", "optimized"),
    ("response?poles=C2&x0=1,2", "4 comma-separated"),
    ("response?poles=C2&x0=a,b,c,d", "4 comma-separated"),
])
def test_bad_api_requests_get_a_clear_400(server, query, message):
    status, body = _api(server, query)
    assert status == 400
    assert message in body["error"]
    _healthy(server)


def test_the_api_computes_after_bad_requests(server):
    status, body = _api(server, "evaluate?poles=C1&grid=21")
    assert status == 200
    assert sum(body["counts"].values()) == 21 * 21
    assert body["numbers"]["n_sobol"] == 256
    assert 0 < body["numbers"]["caught_fraction"] <= body["numbers"]["held_fraction"] < 1
    status, body = _api(server, "response?poles=C2&x0=0,0.3,0,0")
    assert status == 200 and body["caught"] is True and 1.0 < body["peak_abs_u"] < 3.0


def test_garbage_on_the_wire_does_not_hurt_the_server(server):
    for payload in (b"\x00\xff\x13garbage\r\n\r\n", b"GET /" + b"a" * 70000 + b" HTTP/1.1\r\nHost: x\r\n\r\n",
                    b"POST /api/evaluate HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 5\r\n\r\nhello",
                    b"GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                    b"Sec-WebSocket-Key: x\r\nSec-WebSocket-Version: 13\r\n\r\n\x81\x05hello",
                    b"GET / HTTP/1.1\r\n"):  # the last one is left half-open
        with socket.create_connection(("127.0.0.1", server.port), timeout=10) as s:
            s.sendall(payload)
            s.settimeout(3)
            try:
                s.recv(4096)
            except (TimeoutError, ConnectionError, OSError):
                pass
        _healthy(server)
    status, _ = _get(server.url + "no/such/page")
    assert status == 404
    status, body = _get(server.url + "?poles=%ZZ&grid=-3&plane=%00&x0=" + "9" * 300)
    assert status == 200 and b"bokeh" in body.lower()
    _healthy(server)


def test_the_page_loads_its_javascript_from_the_server_not_a_cdn(server):
    status, html = _get(server.url)
    assert status == 200
    text = html.decode()
    assert "/static/js/bokeh.min.js" in text
    assert "cdn." not in text and "https://" not in text.split("<body", 1)[0]
    status, js = _get(server.url + "static/js/bokeh.min.js")
    assert status == 200 and len(js) > 100_000


_JAX = ("jax_enable_x64", "jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs")


@pytest.fixture
def refused(monkeypatch):
    """``python -m ripjax.design ARGS`` in this process: ``(exit code, stdout, stderr)``.  Starting a server
    fails the test (the refusal must come before it); JAX's settings, which the entry point changes as
    a command does, are put back afterwards."""
    from bokeh.server import server as bokeh_server

    from ripjax.design import main

    def no_server(*args, **kwargs):
        raise AssertionError("ripjax design started a server instead of refusing the command line")

    monkeypatch.setattr(bokeh_server.Server, "__init__", no_server)

    def run(*args):
        saved = {k: getattr(jax.config, k) for k in _JAX}
        out, err = io.StringIO(), io.StringIO()
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                try:
                    code = main(["--no-browser", *args])
                except SystemExit as exc:  # argparse's refusals
                    code = exc.code
        finally:
            for k, v in saved.items():
                if getattr(jax.config, k) != v:
                    jax.config.update(k, v)
        return code, out.getvalue(), err.getvalue()

    return run


def test_a_port_in_use_gives_one_line_and_exit_2(server, refused):
    code, out, err = refused("--port", str(server.port))  # the real server holds the port
    assert code == 2
    assert f"port {server.port} on 127.0.0.1 is in use" in err
    assert len(err.strip().splitlines()) == 1
    assert "serving" not in out
    _healthy(server)


@pytest.mark.parametrize("args, message", [
    (["--poles", "banana"], "unknown pole set"),
    (["--poles", "-1,-5,-1+3j,-2-3j"], "conjugate pairs"),
    (["--grid", "500"], "--grid must be between 5 and 121"),
    (["--port", "70000"], "a port is a number"),
    (["--u-max", "-3"], "positive number of volts"),
    (["--params", "/no/such/plant.toml"], "plant.toml"),
])
def test_bad_command_lines_fail_fast_with_one_line(refused, args, message):
    code, out, err = refused("--port", "0", *args)
    assert code == 2
    assert message in err
    assert "serving" not in out


@pytest.mark.parametrize("flag, x64", [([], False), (["--float64"], True)])
def test_the_server_computes_in_float32_unless_asked(monkeypatch, flag, x64):
    """``ripjax design`` configures JAX as an entry point before it serves: float32 by default (as users run
    it), float64 with ``--float64``.  The precision is read where the server would start (the shared
    server of these tests runs in float64); JAX's settings are put back afterwards."""
    import ripjax.design as design

    seen = {}

    def serve(poles, **kwargs):
        seen.update(x64=bool(jax.config.jax_enable_x64), float_dtype=str(jax.numpy.zeros(()).dtype), **kwargs)
        return 0

    monkeypatch.setattr(design, "serve", serve)
    saved = {k: getattr(jax.config, k) for k in _JAX}
    try:
        code = design.main(["--no-browser", "--port", "0", "--grid", "21", "--sobol", "256", *flag])
    finally:
        for k, v in saved.items():
            if getattr(jax.config, k) != v:
                jax.config.update(k, v)
    assert code == 0
    assert seen["x64"] is x64 and seen["float_dtype"] == ("float64" if x64 else "float32")
    assert (seen["grid"], seen["n_sobol"], seen["port"], seen["open_browser"]) == (21, 256, 0, False)
