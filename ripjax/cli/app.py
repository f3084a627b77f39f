"""The ``ripjax`` command line: reproduce, sweep, simulate, optimize, animate, report (and design).

Entry points choose precision explicitly: every subcommand runs in float64 unless ``--float32`` is
given; the library itself never changes JAX's configuration.  Each subcommand lives in its own module
(``ripjax.cli.sweep`` ...) with ``NAME``, ``HELP``, ``EPILOG``, ``add_arguments(parser)`` and
``run(args)``; the options they share are in :mod:`ripjax.cli.options`, and :mod:`ripjax.cli.output`
makes every output all-or-nothing with one writer at a time.

Errors: a mistake in the input (:class:`ripjax.errors.InputError`, which :class:`CLIError` is) or a
file problem (``OSError``) is one line on stderr, ``ripjax COMMAND: error: ...``, and exit code 2;
anything else is a bug and keeps its traceback.  Ctrl-C and SIGTERM remove the partial output and
exit with 130 and 143.
"""

from __future__ import annotations

import argparse
import gc
import os
import signal
import sys
import threading
from typing import TYPE_CHECKING

from ..errors import InputError
from . import animate, excite, export, identify, measure, optimize, report, reproduce, simulate, sweep
from .early_checks import check_before_jax
from .options import CLIError, CLIInterrupt, Parser, first_line, normalise_argv
from .output import describe_os_error

if TYPE_CHECKING:
    from collections.abc import Sequence


__all__ = ["main", "build_parser", "CLIError", "COMMANDS"]

COMMANDS = (reproduce, sweep, simulate, measure, optimize, animate, report, export, excite, identify)
"""The subcommand modules, in the order of ``ripjax --help``."""

DESIGN_HINT = 'the pole designer needs its optional dependency Bokeh: pip install "ripjax[design]"'


def configure_jax(args: argparse.Namespace) -> None:
    """Precision (float64 unless --float32), one CPU device per core and the persistent compilation
    cache: :func:`ripjax.cli.entry.configure_entry_point`."""
    from .entry import configure_entry_point

    configure_entry_point(float64=not getattr(args, "float32", False))


class _ConfigureJaxOnImport:
    """A ``sys.meta_path`` finder that configures JAX (:func:`configure_jax`) right after its first import
    (before any array), so a subcommand's checks of its input run, and fail in one line, before JAX's
    import (about 2.5 s).  It finds JAX as Python would and runs JAX's own loader, then configures."""

    def __init__(self, args):
        self.args = args

    def find_spec(self, name, path=None, target=None):
        if name != "jax":
            return None
        _remove_jax_hook()
        from importlib.machinery import PathFinder

        spec = PathFinder.find_spec(name, path)
        if spec is not None and spec.loader is not None:
            spec.loader = _ThenConfigure(spec.loader, self.args)
        return spec


class _ThenConfigure:
    """JAX's loader, then :func:`configure_jax`."""

    def __init__(self, loader, args):
        self.loader, self.args = loader, args

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module):
        module.__loader__ = module.__spec__.loader = self.loader
        self.loader.exec_module(module)
        configure_jax(self.args)


def _remove_jax_hook() -> None:
    sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _ConfigureJaxOnImport)]


def configure_on_first_import(args: argparse.Namespace) -> None:
    """:func:`configure_jax` now if JAX is already imported (the command run in a Python process), else
    when it is first imported (``ripjax ...``: the input is checked first, without JAX)."""
    if "jax" in sys.modules:
        configure_jax(args)
    else:
        _remove_jax_hook()
        sys.meta_path.insert(0, _ConfigureJaxOnImport(args))


# ----------------------------------------------------------------------------------------------
# ripjax design (optional: ripjax.design, which needs Bokeh only when it runs)


def _is_bokeh(exc: ModuleNotFoundError) -> bool:
    return (exc.name or "").split(".")[0] == "bokeh"


def _design_module():
    """``ripjax.design`` if it offers ``add_arguments`` and ``run``; ``"no-bokeh"`` if importing it
    already needs Bokeh; ``None`` if it is not part of this installation."""
    try:
        from .. import design
    except ModuleNotFoundError as exc:
        if _is_bokeh(exc):
            return "no-bokeh"
        if exc.name in ("ripjax.design",):
            return None
        raise
    if callable(getattr(design, "add_arguments", None)) and callable(getattr(design, "run", None)):
        return design
    return None


def _design_missing(args) -> int:
    print(f"ripjax design: error: {DESIGN_HINT}", file=sys.stderr)
    return 2


def _add_design(sub, commands: dict) -> None:
    design = _design_module()
    if design is None:
        return
    help_ = "an interactive pole designer in the browser (needs the 'design' extra)"
    p = sub.add_parser("design", help=help_, description=help_[0].upper() + help_[1:] + ".",
                       epilog=getattr(design, "EPILOG", None), formatter_class=argparse.RawDescriptionHelpFormatter)
    if design == "no-bokeh":
        p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
        p.set_defaults(func=_design_missing, configure=False)
    else:
        design.add_arguments(p)

        def run(args) -> int:  # ripjax.design configures JAX itself (its own --float64)
            try:
                return int(design.run(args) or 0)
            except ModuleNotFoundError as exc:
                if not _is_bokeh(exc):
                    raise
                return _design_missing(args)

        p.set_defaults(func=run, configure=False)
    commands["design"] = p


# ----------------------------------------------------------------------------------------------
# parser and entry point


class _Version(argparse.Action):
    """``--version``: the installed version, looked up (importlib.metadata) only when asked."""

    def __call__(self, parser, namespace, values, option_string=None):
        from .. import __version__

        print(f"ripjax {__version__}")  # on stdout, as argparse's own version action does
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The ``ripjax`` parser; ``parser.commands`` maps each subcommand's name to its parser.  Building it
    imports no JAX, NumPy or ripjax core (the subcommands import those when they run), so ``--help`` and
    argument errors answer at once (``python benchmarks/startup.py``)."""
    parser = Parser(
        prog="ripjax",
        formatter_class=lambda prog: argparse.HelpFormatter(prog, max_help_position=16),
        description="Rotary inverted pendulum under pole-placement state feedback (JAX). "
        "Run 'ripjax COMMAND --help' for a worked example of each command.",
    )
    parser.add_argument("--version", action=_Version, nargs=0, help="show the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    commands = {}
    for mod in COMMANDS:
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP[0].upper() + mod.HELP[1:] + ".",
                           epilog=mod.EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(func=mod.run, configure=True)
        commands[mod.NAME] = p
    _add_design(sub, commands)
    parser.commands = commands
    return parser


def _would_be_lost(frame) -> bool:
    """Whether an exception raised in ``frame`` would be printed as "Exception ignored" and dropped: inside
    a garbage-collector callback (JAX registers one) or a ``__del__``.  A signal handler that raised there
    would leave the command running to the end, its output kept (measured: 2 of 2 interrupt tests ran
    to completion that way under load)."""
    callbacks = {getattr(cb, "__code__", None) for cb in gc.callbacks}
    while frame is not None:
        if frame.f_code in callbacks or frame.f_code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


def _interrupt_handler(make_exception):
    """A signal handler that raises ``make_exception()`` where the exception reaches the command, and
    otherwise sends the signal again 50 ms later (when the callback has returned)."""
    def handler(signum, frame):
        if _would_be_lost(frame):
            threading.Timer(0.05, os.kill, (os.getpid(), signum)).start()
            return
        _received.append(signum)
        exc = make_exception()
        exc.ripjax_signal = signum  # so _resend_if_dropped knows it
        raise exc
    return handler


def _resend_if_dropped(previous_hook):
    """A ``sys.unraisablehook`` for the length of a command: Python drops an exception raised where it
    cannot propagate (a weakref callback run by the garbage collector, which :func:`_would_be_lost` cannot
    recognise from the frames, as well as gc callbacks and ``__del__``).  If that exception is one of the
    handlers' interrupts, the signal is sent again 50 ms later instead of being lost; anything else goes
    to the previous hook."""
    def hook(unraisable):
        signum = getattr(unraisable.exc_value, "ripjax_signal", None)
        if signum is None:
            return previous_hook(unraisable)
        threading.Timer(0.05, os.kill, (os.getpid(), signum)).start()
    return hook


_received: list = []
"""The signals the handlers turned into exceptions during this command: the exit code follows the first
one (143 for SIGTERM) even where a command catches the exception and raises its own (``optimize`` says
what its checkpoint kept)."""


def _terminated():
    exc = CLIInterrupt("terminated (SIGTERM); nothing of this run was kept")
    exc.exit_code = 143
    return exc


_on_sigterm = _interrupt_handler(_terminated)
_on_sigint = _interrupt_handler(KeyboardInterrupt)


def _run(args) -> int:
    prog = f"ripjax {args.command}"
    previous = {}
    _received.clear()
    for signum, handler in ((signal.SIGTERM, _on_sigterm), (signal.SIGINT, _on_sigint)):
        if signum == signal.SIGINT and signal.getsignal(signum) is not signal.default_int_handler:
            continue  # an ignored Ctrl-C (a background job) stays ignored
        try:
            previous[signum] = signal.signal(signum, handler)
        except ValueError:  # not the main thread
            break
    previous_hook = sys.unraisablehook
    sys.unraisablehook = _resend_if_dropped(previous_hook)
    try:
        if args.configure:
            from .entry import cpu_devices

            cpu_devices()  # a bad $RIPJAX_CPU_DEVICES is refused before any work, in one line
            configure_on_first_import(args)
        check_before_jax(args)
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"{prog}: error: {first_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"{prog}: error: {describe_os_error(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print(f"{prog}: {first_line(exc) if str(exc) else 'interrupted; nothing of this run was kept'}",
              file=sys.stderr)
        if hasattr(exc, "exit_code"):
            return exc.exit_code
        return 143 if _received and _received[0] == signal.SIGTERM else 130
    finally:
        sys.unraisablehook = previous_hook
        _remove_jax_hook()
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def main(argv: Sequence[str] | None = None) -> int:
    argv = normalise_argv(list(sys.argv[1:] if argv is None else argv))
    parser = build_parser()
    args, extras = parser.parse_known_args(argv)
    if extras:
        parser.commands.get(args.command, parser).error(f"unrecognized arguments: {' '.join(extras)}")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    args._argv = argv
    return _run(args)
