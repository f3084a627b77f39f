"""The options every ``ripjax`` subcommand shares, with one parser per kind of value.

Value parsers (``type=`` functions) check the syntax and the range of one value and raise
:class:`OptionValueError` (an ``argparse.ArgumentTypeError`` and a ``ValueError``); :class:`Parser`
prints that as ``ripjax sweep: error: --dpi must be >= 10, got 0``.  Checks that need several
options (steps of ``--dt`` in ``--t-final``) raise :class:`CLIError`.  Nothing here computes or
writes anything.
"""

from __future__ import annotations

import argparse
import math
import os
import re
from typing import TYPE_CHECKING

from ..errors import quoted
from .errors import CLIError, CLIInterrupt, as_input_error, first_line

if TYPE_CHECKING:
    from collections.abc import Callable
    from typing import Any, NoReturn

    from ..params import Params
    from ..rig import RigProfile

__all__ = [
    "CLIError",
    "check_runs",
    "CLIInterrupt",
    "Parser",
    "first_line",
    "as_input_error",
    "OptionValueError",
    "parse_u_max",
    "positive_float",
    "integer",
    "parse_state",
    "normalise_argv",
    "add_common",
    "add_out",
    "add_params",
    "add_u_max",
    "add_sim",
    "add_run_options",
    "add_poles",
    "add_rig",
    "add_plants",
    "Given",
    "given",
    "check_steps",
    "load_params",
    "load_rig_option",
    "rig_u_max",
    "rig_record",
    "json_safe",
    "refuse_without_rig",
    "STATE_HELP",
]

STATE_HELP = "x1 arm angle [rad], x2 pendulum angle [rad], x3 arm rate [rad/s], x4 pendulum rate [rad/s]"
POLES_HELP = ("a pole set: C1, C2 (any case), optimized:NAME (an entry of --optimized), optimized (the one result "
              "of an 'ripjax optimize' file given as --optimized) or four poles such as '-1,-5,-1+3j,-1-3j' (i or j)")


def parse_gain(text: str) -> tuple:
    """``--gain``: four finite numbers ``k1,k2,k3,k4`` (commas and/or spaces, optional brackets)."""
    parts = [t for t in re.split(r"[,\s]+", str(text).strip().strip("[]()")) if t]
    try:
        values = tuple(float(t) for t in parts)
    except ValueError:
        values = ()
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise OptionValueError(f"--gain needs four finite numbers k1,k2,k3,k4 (u = -K x), got {text!r}")
    return values


# Any float a user may type after an option, including "-1e-3", "-inf" and "-nan" (argparse by itself
# takes only "-1" and "-1.5" for negative numbers and everything else for an option).
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*([eE][-+]?\d+)?|\.\d+([eE][-+]?\d+)?|inf(inity)?|nan)$", re.IGNORECASE)


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors that name the subcommand and the option:
    ``ripjax sweep: error: --points must be >= 2, got 1 (see 'ripjax sweep --help')``."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str) -> NoReturn:  # noqa: D401 - argparse API
        m = re.match(r"argument (--[\w-]+)(?:/-\w)?: (.*)$", message)
        if m and m.group(2).startswith(m.group(1) + " "):  # the value parser named the option itself
            message = m.group(2)
        elif m and m.group(2).startswith("must "):  # "argument --dpi: must be >= 10" -> "--dpi must be >= 10"
            message = f"{m.group(1)} {m.group(2)}"
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


# ----------------------------------------------------------------------------------------------
# values


class OptionValueError(argparse.ArgumentTypeError, ValueError):
    """A value parser's refusal (also a ``ValueError``, for callers outside argparse)."""


def parse_u_max(text: str) -> float | None:
    """``--u-max``: ``none`` (also ``inf``, ``off``, ``no``, ``null``) -> ``None``; else a positive
    finite number of volts."""
    if str(text).strip().lower() in ("none", "inf", "off", "no", "null"):
        return None
    v = _number(text)
    if not math.isfinite(v) or v <= 0:
        raise OptionValueError(f"--u-max must be 'none' or a positive number of volts, got {text!r}")
    return v


def _number(text: str) -> float:
    """``float(text)``, NaN where it is no number (refused with the caller's message)."""
    try:
        return float(text)
    except ValueError:
        return math.nan


def positive_float(text: str) -> float:
    """A positive finite number (``--t-final``, ``--dt``, ``--fps``, ``--lr``)."""
    v = _number(text)
    if not math.isfinite(v) or v <= 0:
        raise OptionValueError(f"must be a positive finite number, got {text!r}")
    return v


def learning_rate(text: str) -> float:
    """``--lr``: a positive number, at most :data:`ripjax.search.gradient.MAX_LR` (100)."""
    v = positive_float(text)
    if v > 100.0:
        raise OptionValueError(f"must be at most 100 (a step in the design space theta; default 0.05), got {text!r}")
    return v


def integer(minimum: int, maximum: int | None = None) -> Callable[[str], int]:
    """A whole number in ``[minimum, maximum]``."""

    def parse(text: str) -> int:
        try:
            v = int(str(text).strip())
        except ValueError:
            raise OptionValueError(f"must be a whole number, got {text!r}") from None
        if v < minimum:
            raise OptionValueError(f"must be >= {minimum}, got {v}")
        if maximum is not None and v > maximum:
            raise OptionValueError(f"must be <= {maximum}, got {v}")
        return v

    parse.__name__ = "integer"
    return parse


BYTES_PER_RUN = 256
"""What one closed-loop run of a batch needs in memory at least (its start, its verdict record, the
reductions): ``check_runs`` refuses a sample that cannot fit, before any work."""


def available_memory() -> int:
    """Bytes of memory available now (``MemAvailable`` of /proc/meminfo; else the physical memory)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 2**34  # 16 GiB: a guess where the system does not say


def check_runs(what: str, runs: int, bytes_per_run: int = BYTES_PER_RUN) -> None:
    """Refuse, before any work, a sample of ``runs`` closed-loop runs that cannot fit in memory; the message
    names the options (``what``) and the limit."""
    avail = available_memory()
    cap = max(1, avail // bytes_per_run)
    if runs > cap:
        raise CLIError(f"{what} gives {runs:,} closed-loop runs; this machine's {avail / 2**30:.1f} GiB of available "
                       f"memory holds at most {cap:,} (at least {bytes_per_run} bytes each): give a smaller sample")


FLOAT32_MAX = 3.4028234663852886e38
"""The largest float32 number: a start beyond it is refused under --float32 before any work."""


def parse_state(text: str, float32: bool = False) -> list:
    """``"0,0.5,0,0"`` -> a list of 4 finite floats (brackets and spaces allowed); with ``float32`` each
    must also be finite in float32 (``|x| <= 3.4e38``)."""
    s = str(text).strip()
    if len(s) >= 2 and (s[0], s[-1]) in (("[", "]"), ("(", ")")):
        s = s[1:-1]
    parts = [p for p in s.replace(" ", ",").split(",") if p != ""]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = None
    if values is None or len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise CLIError(f"--x0 needs 4 comma-separated finite numbers x1,x2,x3,x4 (rad, rad, rad/s, rad/s), "
                       f"got {quoted(str(text))}")
    if float32 and any(abs(v) > FLOAT32_MAX for v in values):
        raise CLIError(f"--x0 {quoted(str(text))} is beyond float32's range (|x| <= {FLOAT32_MAX:.3g}) under "
                       "--float32; drop --float32 or give a smaller start")
    return values


# Options whose value may start with '-' and is not a number (a pole list, a state): argparse would
# take "-1,-5,..." for an option, so "--poles -1,..." is rewritten as "--poles=-1,..." before parsing.
_VALUE_OPTIONS = ("--poles", "--compare", "--x0", "--init", "--gain", "--x-ref", "--counts-at-zero")


def normalise_argv(argv: list[str]) -> list:
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a in _VALUE_OPTIONS and i + 1 < len(argv):
            nxt = argv[i + 1]
            if nxt.startswith("-") and not nxt.startswith("--") and nxt != "-h":
                out.append(f"{a}={nxt}")
                i += 2
                continue
        out.append(a)
        i += 1
    return out


# ----------------------------------------------------------------------------------------------
# option groups


def add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--float32", action="store_true", help="run in float32 (default: float64)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar or summary (warnings and errors are still printed)")
    p.add_argument("--progress", action="store_true",
                   help="show progress on stderr even when it is not a terminal (a log file, a pipe)")


def add_out(p: argparse.ArgumentParser, what: str = "results") -> None:
    p.add_argument("--out", required=True, metavar="DIR",
                   help=f"output folder for the {what}: created whole when the command succeeds, never left "
                        "half-written")
    p.add_argument("--force", action="store_true",
                   help="replace --out if it already holds results (the old folder is removed only once the new "
                        "one is complete)")


def add_params(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params", metavar="FILE|PRESET", help="plant parameters from a TOML file (a model = \"furuta\" "
                   "line selects the full model, docs/furuta.md) or a preset: srv02-rotpen, qube-servo-2 (default: the "
                   "paper's Table 1 under the paper's model, ripjax/data/paper_params.toml)")


class Given(argparse.Action):
    """``store``, and remember that the user gave the option (``given(args, dest)``), so that an explicit
    value can be told from the default (``--u-max`` over a rig profile's ``u_max``)."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        namespace.given = set(getattr(namespace, "given", None) or ()) | {self.dest}


def given(args: argparse.Namespace, dest: str) -> bool:
    """Whether the option stored in ``dest`` was on the command line (options added with ``action=Given``)."""
    return dest in (getattr(args, "given", None) or ())


def add_u_max(p: argparse.ArgumentParser) -> None:
    p.add_argument("--u-max", type=parse_u_max, default=None, metavar="VOLTS", action=Given,
                   help="clip the motor voltage to [-VOLTS, VOLTS], or 'none' (default: none, as in the paper; "
                        "with --rig the profile's u_max, and an explicit --u-max overrides the profile's)")


def add_sim(p: argparse.ArgumentParser, t_final: float = 5.0) -> None:
    """The closed-loop options: --u-max, --t-final, --dt, --optimized."""
    add_u_max(p)
    p.add_argument("--t-final", type=positive_float, default=t_final, metavar="S",
                   help=f"simulated time in s (default: {t_final:g}, the paper's t_f)")
    p.add_argument("--dt", type=positive_float, default=1e-3, metavar="S", help="RK4 step in s (default: 0.001)")
    p.add_argument("--optimized", metavar="FILE", default=None,
                   help="where optimized[:NAME] looks (default: results/optimized_poles.json)")


def add_run_options(p: argparse.ArgumentParser, what: str = "results") -> None:
    """What every closed-loop command takes after its own options: --u-max, --t-final, --dt,
    --optimized, --out, --force, --params, --float32, --quiet."""
    add_sim(p)
    add_out(p, what)
    add_params(p)
    add_common(p)


def add_poles(p: argparse.ArgumentParser, default: str = "C1 and C2", repeat: bool = True) -> None:
    if repeat:
        p.add_argument("--poles", action="append", metavar="POLES",
                       help=f"{POLES_HELP}; repeat to compare (default: {default}, unless --gain is given)")
        p.add_argument("--gain", action="append", metavar="K1,K2,K3,K4", type=parse_gain,
                       help="a state-feedback gain given directly, u = -K x (python-control's sign convention, "
                            "as control.place and control.lqr return K), e.g. '-0.92,6.58,-0.32,0.79'; its "
                            "closed-loop poles on --params are shown with it; repeat to compare, with --poles too")
    else:
        p.add_argument("--poles", metavar="POLES", help=f"{POLES_HELP} (default: {default})")


RIG_HELP = ("simulate the sampled rig instead of the continuous ideal loop: a TOML rig profile (keys Ts, "
            "counts_per_rev, omega_c, u_max, delay, tolerance; see docs/rig.md) or 'default' (1 ms, 2048 "
            "counts/rev, 50 rad/s rate filter, 10 V, no delay, 10 %% tolerance) or a preset's profile: "
            "srv02-rotpen, qube-servo-2 (docs/furuta.md). The voltage limit is then the "
            "profile's u_max unless --u-max is given, which overrides it. Default: the ideal loop")


def add_rig(p: argparse.ArgumentParser, what: str = "") -> None:
    """``--rig FILE|default`` (read and checked by :func:`load_rig_option`, before any work)."""
    p.add_argument("--rig", metavar="FILE|default", default=None, help=RIG_HELP + (f"; {what}" if what else ""))


def add_plants(p: argparse.ArgumentParser, default_m: int, default_seed: int = 0, what: str = "") -> None:
    """``--plants M`` and ``--plant-seed S``: the plants drawn within the rig's tolerance (only with --rig)."""
    p.add_argument("--plants", type=integer(1), default=default_m, metavar="M", action=Given,
                   help=f"with --rig: plants drawn within the profile's tolerance around the nominal plant{what} "
                        f"(default {default_m})")
    p.add_argument("--plant-seed", type=integer(0), default=default_seed, metavar="S", action=Given,
                   help=f"with --rig: seed of those plants (default {default_seed})")


def refuse_without_rig(args: argparse.Namespace, *dests: str) -> None:
    """Options that mean something only with --rig are refused without it (one line)."""
    if getattr(args, "rig", None) is not None:
        return
    for d in dests:
        if given(args, d):
            raise CLIError(f"--{d.replace('_', '-')} needs --rig (it applies to the sampled rig's plants only)")


def load_rig_option(args: argparse.Namespace) -> RigProfile | None:
    """The :class:`ripjax.rig.RigProfile` of ``--rig`` (``None`` without it), with an explicit ``--u-max``
    in place of the profile's, checked against ``--dt`` and ``--t-final``: every problem is one line,
    before any work."""
    text = getattr(args, "rig", None)
    if text is None:
        return None
    from ..rig import DEFAULT_RIG, load_rig

    text = str(text)
    if not text.strip():
        raise CLIError("--rig needs a TOML rig profile file or 'default', got ''")
    rig = DEFAULT_RIG if text.strip().lower() == "default" else load_rig(text)
    if given(args, "u_max"):
        rig = rig.replace(u_max=math.inf if args.u_max is None else args.u_max)
    dt = getattr(args, "dt", 1e-3)
    ratio = rig.Ts / dt
    n_sub = int(round(ratio))
    if n_sub < 1 or abs(ratio - n_sub) > 1e-6 * max(1.0, ratio):
        raise CLIError(f"--rig: the sample period Ts = {rig.Ts:g} s must be a whole multiple of --dt {dt:g} s, "
                       f"got Ts/dt = {ratio:.6g}")
    t_final = getattr(args, "t_final", None)
    if t_final is not None:
        n = check_steps(args) if hasattr(args, "dt") else int(round(t_final / dt))
        if n % n_sub:
            raise CLIError(f"--t-final {t_final:g} s must be a whole number of rig samples Ts = {rig.Ts:g} s, "
                           f"got t_final/Ts = {t_final / rig.Ts:.6g}")
    return rig


def rig_u_max(rig: RigProfile) -> float | None:
    """The voltage limit of ``rig`` as the CLI writes it: ``None`` for none (inf)."""
    return None if math.isinf(rig.u_max) else float(rig.u_max)


def rig_record(rig: RigProfile) -> dict:
    """``rig.to_dict()`` for JSON (``u_max`` ``None`` where there is no limit)."""
    d = rig.to_dict()
    d["u_max"] = rig_u_max(rig)
    return d


def json_safe(obj: Any) -> Any:
    """``obj`` with every non-finite float as ``None`` (strict JSON has no inf or NaN)."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


# ----------------------------------------------------------------------------------------------
# checks across options


def check_steps(args: argparse.Namespace) -> int:
    """``--t-final`` must be a whole number of ``--dt`` steps, and at most the library's limit."""
    from .._checks import MAX_STEPS

    ratio = args.t_final / args.dt
    if ratio > MAX_STEPS:
        raise CLIError(f"--t-final {args.t_final:g} s at --dt {args.dt:g} s is {ratio:.3g} steps, over the limit of "
                       f"{MAX_STEPS:.0e}; shorten --t-final or lengthen --dt")
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-6 * max(1.0, ratio):
        raise CLIError(f"--t-final {args.t_final:g} s is not a whole number of steps of --dt {args.dt:g} s "
                       f"(t_final/dt = {ratio:.6g})")
    return n


def load_params(args: argparse.Namespace) -> Params:
    """The plant of ``--params`` (Table 1 without it)."""
    from ..params import PAPER_PARAMS, load_params

    if getattr(args, "params", None) is None:
        return PAPER_PARAMS
    with as_input_error():
        return load_params(args.params)
