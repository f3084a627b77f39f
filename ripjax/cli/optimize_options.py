"""The options of ``ripjax optimize`` and the checks made before any work (:mod:`ripjax.cli.optimize`).

The parsers of ``--init``, ``--box`` and ``--objective``, the parser's arguments, the one budget of each
``--method`` (:func:`resolve_budget`), the ``--out`` file and the start's placement on the plant; and the two
lines both search paths print (the result's poles, the warning for a result no better than its start).  No
JAX at import: these checks come before JAX's import.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import CLIError, as_input_error, first_line
from .options import (
    Given,
    OptionValueError,
    add_common,
    add_params,
    add_plants,
    add_rig,
    add_u_max,
    given,
    integer,
    learning_rate,
    positive_float,
)
from .output import check_out_parent

if TYPE_CHECKING:
    import argparse
    from collections.abc import Sequence

    from numpy.typing import ArrayLike

    from ..params import Params


__all__ = ["INITS", "parse_init", "parse_box", "parse_objective", "add_arguments", "check_out_file",
           "check_start_placement", "format_result_poles", "resolve_budget", "warn_not_improved", "RIG_ONLY",
           "DEFAULT_STEPS", "DEFAULT_RIG_STEPS", "DEFAULT_EVALUATIONS", "HYBRID", "POPSIZE"]

INITS = {"c1": "C1", "c2": "C2", "random": "random"}


def parse_init(text: str) -> str:
    """``--init``: C1, C2 or random (any case), or a pole string (checked against --box later)."""
    key = str(text).strip().lower()
    if key in INITS:
        return INITS[key]
    from ..poles import parse_poles

    try:
        parse_poles(text)
    except ValueError as exc:
        raise OptionValueError(f"--init must be C1, C2, random or four poles, got {text!r}: "
                               f"{first_line(exc)}") from None
    return str(text)


def parse_box(values: Sequence[str]) -> tuple:
    """``--box RE_MIN RE_MAX IM_MAX`` -> a ripjax.search.space.DesignBox (one-line errors)."""
    from ..search.space import DesignBox

    re_min, re_max, im_max = values
    if not all(math.isfinite(v) for v in values):
        raise CLIError(f"--box needs three finite numbers RE_MIN RE_MAX IM_MAX, got {values}")
    if not re_max < 0:
        raise CLIError(f"--box must lie strictly in the left half-plane: RE_MAX must be < 0, got {re_max:g}")
    if not re_min < re_max:
        raise CLIError(f"--box is empty: RE_MIN ({re_min:g}) must be below RE_MAX ({re_max:g})")
    if not im_max >= 0:
        raise CLIError(f"--box IM_MAX must be >= 0, got {im_max:g}")
    return DesignBox(re_min=re_min, re_max=re_max, im_max=im_max)


def parse_objective(text: str) -> str:
    key = str(text).strip().lower()
    if key not in ("caught", "held"):
        raise OptionValueError(f"--objective must be caught or held, got {text!r}")
    return key


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--init", type=parse_init, default="C2",
                   help="starting poles: C1, C2, random, or four poles inside --box such as '-3,-4,-2+1j,-2-1j' "
                        "(default C2)")
    p.add_argument("--objective", type=parse_objective, default="caught", action=Given,
                   help="caught (default: held and back home at t_f) or held (MP < pi only, the paper's criterion)")
    p.add_argument("--arm-limit", type=positive_float, default=None, metavar="RAD",
                   help="a start whose arm travels farther than RAD (max |x1|) is not caught (default: none)")
    p.add_argument("--box", nargs=3, type=float, default=None, metavar=("RE_MIN", "RE_MAX", "IM_MAX"),
                   help="design box of the poles (default: -50 -1 50)")
    p.add_argument("--t-final", type=positive_float, default=5.0, metavar="S", help="horizon t_f in s (default 5)")
    add_params(p)
    add_u_max(p)
    p.add_argument("--method", choices=("hybrid", "gradient", "cmaes", "random"), default=None, action=Given,
                   help="hybrid (default: 60 minibatch Adam steps through the simulator, then CMA-ES from the best; "
                        "the gradient's own options --steps, --lr, --resume, --checkpoint-every, --eval-every "
                        "select gradient), gradient (Adam alone), cmaes or random (scored candidates); with --rig: "
                        "cmaes (default) or gradient")
    p.add_argument("--steps", type=integer(1), default=None, action=Given,
                   help="the budget of --method gradient: Adam steps (default 120, with --rig 60)")
    p.add_argument("--evaluations", type=integer(1), default=None, metavar="N", action=Given,
                   help="the budget of --method hybrid/cmaes/random: at most N scored candidates, the start included "
                        "(default 97: the start and 12 generations of 8); for hybrid, evaluation equivalents "
                        "(one = a rollout of every training state; a gradient rollout counts 4)")
    p.add_argument("--budget", type=positive_float, default=None, metavar="SECONDS", action=Given,
                   help="an optional wall-clock cap on top of --steps/--evaluations; the first step or "
                        "evaluation (compilation) is not counted (default: none)")
    p.add_argument("--seed", type=integer(0), default=0, action=Given, help="seed for --init random (default 0)")
    p.add_argument("--out", required=True, metavar="FILE.json", help="result file (JSON)")
    p.add_argument("--resume", action="store_true", help="continue from <out>.ckpt.json")
    p.add_argument("--force", action="store_true", help="overwrite an existing result or checkpoint")
    p.add_argument("--lr", type=learning_rate, default=0.05, action=Given,
                   help="Adam learning rate on theta (default 0.05)")
    p.add_argument("--n-train", type=integer(1), default=1024, action=Given,
                   help="training states (Sobol, seed 1, exactly this many; default 1024, with --rig 128)")
    p.add_argument("--n-validation", type=integer(1), default=2**14, action=Given,
                   help="validation states (Sobol, seed 0; default 16384, with --rig 4096)")
    p.add_argument("--eval-every", type=integer(1), default=5, action=Given,
                   help="measure the train/validation held fractions every N steps (default 5)")
    p.add_argument("--checkpoint-every", type=integer(1), default=1, action=Given,
                   help="checkpoint every N steps (default 1)")
    add_rig(p, "runs the robust search (ripjax.search.robust) on it")
    add_plants(p, 48, 100, what=" to train on")
    p.add_argument("--tolerance", metavar="FILE", default=None, action=Given,
                   help="with --rig: the plant tolerances of this file's [tolerance] table instead of the profile's "
                        "(e.g. the tolerance.toml of ripjax identify, from its standard errors)")
    p.add_argument("--validation-plants", type=integer(1), default=16, metavar="M", action=Given,
                   help="with --rig: held-out plants (seed 0) for the result's robust_measures (default 16)")
    add_common(p)


def check_out_file(text: str) -> Path:
    if text is None or not str(text).strip():
        raise CLIError(f"--out must name a .json file, got {str(text)!r}")
    out = Path(text)
    if out.suffix != ".json":
        raise CLIError(f"--out must be a .json file, got {out}")
    if out.is_dir():
        raise CLIError(f"--out {out} is a folder; give a .json file name")
    if out.is_symlink():  # write through the link: lock and replace its target, never the link itself
        import os

        out = Path(os.path.realpath(out))
        if out.is_dir():
            raise CLIError(f"--out {text} links to the folder {out}; give a .json file name")
    check_out_parent(out)
    return out


def check_start_placement(poles: ArrayLike | str | None, params: Params) -> None:
    """The start placed on the plant's float64 linearisation, checked (``ripjax.place``), before any work: a
    plant on which it cannot be placed (nearly uncontrollable, say) is one line saying so, not a search that
    ends in "K must be finite".  ``poles``: a pole string or array, or None (a random start: the plant only)."""
    from ..place import place, plant_matrices
    from ..poles import parse_poles

    with as_input_error():
        A, B = plant_matrices(params)
        if poles is not None:
            place(A, B, parse_poles(poles) if isinstance(poles, str) else poles)


def format_result_poles(poles_re_im: Sequence[Sequence[float]]) -> str:
    """``[[-4.75, 0], [-2, 3], [-2, -3], ...]`` -> ``-4.75, -2±3j, ...`` (as the other commands print poles)."""
    import numpy as np

    from ..poles import format_poles

    return format_poles(np.array([complex(re, im) for re, im in poles_re_im]), compact=True)


RIG_ONLY = ("plants", "plant_seed", "validation_plants", "tolerance")
DEFAULT_STEPS, DEFAULT_RIG_STEPS, DEFAULT_EVALUATIONS = 120, 60, 97
HYBRID = "hybrid"
"""The default method on the ideal loop (issue 22; the comparison: results/search/gradient_vs_cma.md)."""
POPSIZE = 8


def resolve_budget(args: argparse.Namespace, rig: bool) -> None:
    """``args.method`` and its one budget (``args.steps`` or ``args.evaluations``); the other is refused."""
    if args.method is None:
        gradient_options = [o for o in ("steps", "lr", "checkpoint_every", "eval_every") if given(args, o)]
        gradient_options += ["resume"] if getattr(args, "resume", False) else []
        args.method = "cmaes" if rig else ("gradient" if gradient_options else HYBRID)
    if rig and args.method in ("random", HYBRID):
        raise CLIError(f"--method {args.method} does not apply with --rig; give cmaes or gradient")
    if args.method == "gradient":
        if given(args, "evaluations"):
            raise CLIError("--evaluations is the budget of --method hybrid/cmaes/random; "
                           "--method gradient counts --steps")
        if args.steps is None:
            args.steps = DEFAULT_RIG_STEPS if rig else DEFAULT_STEPS
    else:
        if given(args, "steps"):
            raise CLIError(f"--steps is the budget of --method gradient; --method {args.method} counts --evaluations")
        if given(args, "lr"):
            raise CLIError(f"--lr applies to --method gradient, not {args.method}")
        if args.evaluations is None:
            args.evaluations = DEFAULT_EVALUATIONS


def warn_not_improved(result: dict, init_label: str, budget_text: str) -> None:
    """One warning line on stderr when the result is the start (the search found nothing better)."""
    if result.get("improved", True):
        return
    why = " (stopped by the --budget cap)" if result.get("stopped_by") == "budget_s" else ""
    print(f"ripjax optimize: warning: the search found nothing better than its start {init_label} in "
          f"{budget_text}{why}; the result is the start's poles", file=sys.stderr)
