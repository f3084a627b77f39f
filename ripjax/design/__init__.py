"""``ripjax design``: an interactive pole designer in the browser.

A local web server (127.0.0.1 only) with a page on which the four closed-loop poles are dragged in the
s-plane, and the region map (caught / held / fell), the time response from a clicked start and the
numbers (K, caught and held fractions, reaches, peak |u|, settling time) follow from the nonlinear
simulation.  See ``docs/design.md``.

It needs the optional extra: ``pip install "ripjax[design]"`` (Bokeh; its JavaScript is served by the
server from the installed package, nothing is loaded from the internet).

Python entry points: :func:`serve` (blocking), :func:`add_arguments` and :func:`run` for the CLI.
Importing this package does not import Bokeh or change JAX's configuration.
"""

from __future__ import annotations

import argparse
import math
import socket
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import os
    from collections.abc import Callable

    from numpy.typing import ArrayLike

    from ..params import Params

__all__ = ["add_arguments", "run", "serve", "INSTALL_HINT", "main"]

INSTALL_HINT = 'ripjax design needs the "design" extra: pip install "ripjax[design]"'
DEFAULT_PORT = 8050

EPILOG = """\
examples:
  ripjax design                                  # C2, opens the browser at http://127.0.0.1:8050/
  ripjax design --poles "-1,-5,-1+3j,-1-3j" --u-max 10 --port 8051
  ripjax design --poles optimized:unsaturated --no-browser
"""


def _u_max(text: str):
    t = str(text).strip().lower()
    if t in ("none", "inf", "off", "no"):
        return None
    try:
        v = float(t)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a voltage in V or 'none', got {text!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"the voltage limit must be a positive number of volts, got {text!r}")
    return v


def _port(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number, got {text!r}") from None
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"a port is a number from 1 to 65535 (0: any free port), got {v}")
    return v


def _int_range(lo, hi, what):
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number for {what}, got {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{what} must be between {lo} and {hi}, got {v}")
        return v
    return parse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``ripjax design`` (no Bokeh import: ``--help`` works without the extra)."""
    parser.add_argument("--poles", default="C2", metavar="POLES",
                        help="the starting pole set: C1, C2, optimized:NAME or four numbers (default: C2)")
    parser.add_argument("--params", metavar="FILE", help="plant parameters from a TOML file (default: Table 1)")
    parser.add_argument("--u-max", type=_u_max, default=None, metavar="VOLTS",
                        help="clip the motor voltage to [-VOLTS, VOLTS] (default: none, as in the paper)")
    parser.add_argument("--port", type=_port, default=DEFAULT_PORT,
                        help=f"port on 127.0.0.1 (default: {DEFAULT_PORT}; 0 picks a free one)")
    parser.add_argument("--no-browser", action="store_true", help="do not open a browser window")
    parser.add_argument("--grid", type=_int_range(5, 121, "--grid"), default=41, metavar="N",
                        help="region-map grid, N x N (default: 41)")
    parser.add_argument("--plane", choices=("x1x2", "x2x4", "x1x3"), default="x1x2",
                        help="region-map plane (default: x1x2)")
    parser.add_argument("--sobol", type=_int_range(16, 2**16, "--sobol"), default=1024, metavar="N",
                        help="Sobol starts for the caught/held fractions of the 4-D box (default: 1024)")
    parser.add_argument("--optimized", metavar="FILE", default=None,
                        help="where optimized[:NAME] looks (default: results/optimized_poles.json)")
    parser.add_argument("--float64", action="store_true", help="compute in float64 (default: float32, faster)")


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _configure_jax(float64: bool) -> None:
    """Entry point only: :func:`ripjax.cli.entry.configure_entry_point` (devices, precision, compile cache)."""
    from ..cli.entry import configure_entry_point

    configure_entry_point(float64=float64)


def serve(poles: str | ArrayLike = "C2", *, params: Params | None = None, u_max: float | None = None,
          port: int = DEFAULT_PORT, open_browser: bool = True, grid: int = 41, plane: str = "x1x2",
          n_sobol: int = 1024, optimized_path: str | os.PathLike[str] | None = None, t_final: float = 5.0,
          dt: float = 1e-3, ready: Callable[[str, object], None] | None = None,
          log: Callable[[str], None] = print) -> int:
    """Start the designer and serve until interrupted (blocking).  Returns an exit code.

    ``params`` is a :class:`ripjax.Params` (or ``None`` for Table 1).  ``ready(url, server)`` is called
    once the server listens (for embedding and tests).  JAX must be configured by the caller (precision,
    devices); :func:`run` does that.
    """
    try:
        from bokeh.server.server import Server
    except ImportError:
        log(INSTALL_HINT)
        return 2

    import ripjax

    from .api import api_routes
    from .app import Registry, make_app
    from .engine import DesignSettings, Engine, Worker, check_grid, parse_pole_text

    try:
        settings = DesignSettings(params=params or ripjax.PAPER_PARAMS, u_max=u_max, t_final=t_final, dt=dt,
                                  n_sobol=n_sobol, optimized_path=optimized_path)
        start = parse_pole_text(poles, optimized_path)
        grid = check_grid(grid)
        engine = Engine(settings)  # the plant's linearisation, float64 whatever the precision
        engine.gain(start)  # a plant on which the start cannot be placed: say why, before serving
    except ValueError as exc:  # InputError is a ValueError
        log(f"ripjax design: error: {exc}")
        return 2
    if port == 0:
        port = _free_port()
    elif not _port_free(port):
        log(f"ripjax design: error: port {port} on 127.0.0.1 is in use (another ripjax design?); "
            f"pick another with --port N, or --port 0 for any free port")
        return 2

    worker = Worker()
    registry = Registry()
    defaults = {"poles": start, "plane": plane, "grid": grid}
    # compile the default kernels first (the persistent cache makes this quick on later starts)
    worker.submit(("server", "warmup"), lambda: engine.warm_up(grids=(grid,), plane=plane), lambda r, e: None,
                  priority=-1)
    app = make_app(engine, worker, registry, defaults)
    url = f"http://127.0.0.1:{port}/"
    try:
        server = Server({"/": app}, port=port, address="127.0.0.1",
                        allow_websocket_origin=[f"127.0.0.1:{port}", f"localhost:{port}"],
                        extra_patterns=api_routes(engine, worker, registry),
                        unused_session_lifetime_milliseconds=60_000,
                        check_unused_sessions_milliseconds=10_000)
        server.start()
    except OSError as exc:
        log(f"ripjax design: error: cannot listen on 127.0.0.1:{port}: {exc.strerror or exc}")
        worker.stop()
        return 2
    log(f"ripjax design: serving {url} (127.0.0.1 only; Ctrl-C to stop)")
    if ready is not None:
        ready(url, server)
    if open_browser:
        import webbrowser

        server.io_loop.add_callback(lambda: webbrowser.open(url))
    try:
        server.io_loop.start()
    except KeyboardInterrupt:
        log("ripjax design: stopped")
    finally:
        worker.stop()
    return 0


def run(args: argparse.Namespace) -> int:
    """``ripjax design`` from parsed arguments (see :func:`add_arguments`); returns the exit code."""
    try:
        import bokeh  # noqa: F401
    except ImportError:
        print(INSTALL_HINT, file=sys.stderr)
        return 2
    try:
        _configure_jax(getattr(args, "float64", False))
    except ValueError as exc:  # InputError is a ValueError: a bad $RIPJAX_CPU_DEVICES
        print(f"ripjax design: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    params = None
    if getattr(args, "params", None):
        import ripjax

        try:
            params = ripjax.load_params(args.params)
        except (OSError, ValueError) as exc:
            print(f"ripjax design: error: {str(exc).splitlines()[0]}", file=sys.stderr)
            return 2

    def log(msg):
        print(msg, file=sys.stderr if "error" in msg else sys.stdout, flush=True)

    return serve(args.poles, params=params, u_max=args.u_max, port=args.port, open_browser=not args.no_browser,
                 grid=args.grid, plane=args.plane, n_sobol=args.sobol, optimized_path=args.optimized, log=log)


def main(argv: list[str] | None = None) -> int:
    """``python -m ripjax.design``: the same options as ``ripjax design``."""
    p = argparse.ArgumentParser(prog="ripjax design", description="Interactive pole designer in the browser.",
                                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    argv = list(sys.argv[1:] if argv is None else argv)
    # "--poles -1,-5,..." as the CLI allows it
    out, i = [], 0
    while i < len(argv):
        if argv[i] == "--poles" and i + 1 < len(argv) and argv[i + 1].startswith("-") and argv[i + 1] != "-h":
            out.append(f"--poles={argv[i + 1]}")
            i += 2
            continue
        out.append(argv[i])
        i += 1
    return run(p.parse_args(out))
