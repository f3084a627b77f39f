"""``ripjax optimize``: the pole search from the command line (see :mod:`ripjax.search`; by default the hybrid of
:mod:`ripjax.search.hybrid`).

The result file ``--out FILE.json`` and its checkpoint ``FILE.ckpt.json`` have one writer at a time
(the lock ``FILE.json.lock``); both are written atomically (write, then rename).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from .feedback import enabled, stage
from .options import (
    CLIError,
    CLIInterrupt,
    Given,
    OptionValueError,
    add_common,
    add_params,
    add_plants,
    add_rig,
    add_u_max,
    as_input_error,
    check_runs,
    check_steps,
    first_line,
    given,
    integer,
    json_safe,
    learning_rate,
    load_params,
    load_rig_option,
    parse_u_max,
    positive_float,
    refuse_without_rig,
    rig_record,
    rig_u_max,
)
from .output import FileLock, WriteError, check_out_parent, make_parents, remove_empty

__all__ = ["NAME", "HELP", "EPILOG", "add_arguments", "run", "parse_init", "parse_u_max", "format_result_poles"]

NAME = "optimize"
HELP = ("search for poles that catch the pendulum from farther away (by default gradient ascent through the "
        "simulator, then CMA-ES)")
EPILOG = """examples:
  ripjax optimize --init C2 --u-max none --out runs/caught.json --float32    # the hybrid, 97 evaluations
  ripjax optimize --init C2 --u-max none --steps 80 --seed 0 --out runs/unsat.json --float32
  ripjax optimize --init C2 --u-max 10 --steps 80 --seed 0 --out runs/sat10.json --float32
  ripjax optimize --init "-3,-4,-2+1j,-2-1j" --box -30 -2 20 --arm-limit 6.3 --params my_rig.toml --out runs/mine.json
  ripjax optimize ... --out runs/sat10.json --resume     # continue an interrupted run
  ripjax optimize --init C2 --method cmaes --evaluations 97 --out runs/cmaes.json --float32
  ripjax optimize --rig default --init C2 --method cmaes --evaluations 41 --plants 4 --out runs/rig.json --float32

The default --method hybrid (the ideal loop): 60 Adam steps, each on 64 fresh training states, then
CMA-ES (sigma 0.15) from the best iterate, within --evaluations evaluation equivalents (one = a rollout
of every training state; a gradient rollout counts 4; the gradient phase takes at most half).  Giving
--steps, --lr, --resume, --checkpoint-every or --eval-every without --method selects --method gradient.
Budgets are counts, so a command gives the same result on every machine: --steps Adam steps for
--method gradient, --evaluations scored candidates for hybrid, cmaes and random (the start, then whole
generations of 8).  --budget SECONDS is an optional wall-clock cap on top; it does not count the
first step or evaluation (which compiles), and a run it stops says so.  A result no better than its
start is reported with a warning (and "improved": false in the file).

The objective is "caught" by default: a start counts only if the pendulum is held (MP < pi) and the
loop is back home at t_f (|x1 - x1_ref| <= 0.1, |x2| <= 0.05, |x3|, |x4| <= 0.5).  The progress bar
shows the step count, then surrogate = the smooth training objective (the mean smooth caught or held
indicator over the training states), best train = the best hard training fraction so far and its
step (the iterate the result keeps: chosen by the training score, never by validation), validation
caught (or held) = the hard fraction of the validation states, measured every --eval-every steps, and
the current poles.
<out>.ckpt.json is rewritten atomically every --checkpoint-every steps, so Ctrl-C or kill loses no
finished step; '--poles optimized --optimized FILE' in the other subcommands reads the result.

With --rig: the robust search of ripjax.search.robust on the sampled rig instead: --method cmaes
(default; the hard caught fraction; --evaluations, default 97) or gradient (Adam on the smooth caught
indicator, straight-through quantiser, gradients from the first third of the training states; --steps,
default 60), from --init (C1, C2
or four poles), on --plants training plants (--plant-seed, default 100; default 48) x --n-train Sobol
states (seed 1, default 128), designed on the linearisation of --params (Table 1 by default; the plants are drawn
around it within the rig profile's tolerances).  The objective is half the mean caught fraction over
the training plants plus half the mean over their worst quarter (ripjax.search.robust.DEFAULT_AGGREGATE).
The result (poles, K, u_max, the rig profile) gets robust_measures on held-out plants (--validation-plants, seed 0) and
states (--n-validation, default 4096, seed 0).  --resume, --checkpoint-every, --box, --objective,
--arm-limit, --eval-every, --seed, --init random and --method random do not apply and are
refused."""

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


def parse_box(values) -> tuple:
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


def add_arguments(p) -> None:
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


def check_out_file(text) -> Path:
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


def check_start_placement(poles, params) -> None:
    """The start placed on the plant's float64 linearisation, checked (``ripjax.place``), before any work: a
    plant on which it cannot be placed (nearly uncontrollable, say) is one line saying so, not a search that
    ends in "K must be finite".  ``poles``: a pole string or array, or None (a random start: the plant only)."""
    from ..place import place, plant_matrices
    from ..poles import parse_poles

    with as_input_error():
        A, B = plant_matrices(params)
        if poles is not None:
            place(A, B, parse_poles(poles) if isinstance(poles, str) else poles)


def format_result_poles(poles_re_im) -> str:
    """``[[-4.75, 0], [-2, 3], [-2, -3], ...]`` -> ``-4.75, -2±3j, ...`` (as the other commands print poles)."""
    import numpy as np

    from ..poles import format_poles

    return format_poles(np.array([complex(re, im) for re, im in poles_re_im]), compact=True)


RIG_ONLY = ("plants", "plant_seed", "validation_plants", "tolerance")
NOT_WITH_RIG = (("resume", "--resume"), ("checkpoint_every", "--checkpoint-every"), ("box", "--box"),
                ("objective", "--objective"), ("arm_limit", "--arm-limit"),
                ("eval_every", "--eval-every"), ("seed", "--seed"))
DEFAULT_STEPS, DEFAULT_RIG_STEPS, DEFAULT_EVALUATIONS = 120, 60, 97
HYBRID = "hybrid"
"""The default method on the ideal loop (issue 22; the comparison: results/search/gradient_vs_cma.md)."""
POPSIZE = 8


def resolve_budget(args, rig: bool) -> None:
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
VALIDATION_PLANT_SEED = 0
"""The held-out plants of the result's robust_measures (rig_measures' default, as in docs/rig.md)."""


def run(args) -> int:
    if getattr(args, "rig", None) is not None:
        return _run_rig(args)
    refuse_without_rig(args, *RIG_ONLY)
    resolve_budget(args, rig=False)  # these checks come before JAX's import
    out = check_out_file(args.out)

    from ..search.gradient import SearchSettings, checkpoint_path

    ckpt = checkpoint_path(out)
    if args.method != "gradient":
        for dest, opt in (("resume", "--resume"), ("checkpoint_every", "--checkpoint-every"),
                          ("eval_every", "--eval-every")):
            if given(args, dest) or (dest == "resume" and args.resume):
                raise CLIError(f"{opt} applies to --method gradient (the {args.method} search keeps no checkpoint)")
    from ..search.space import DEFAULT_BOX

    box = DEFAULT_BOX if args.box is None else parse_box(args.box)
    params = load_params(args)
    args.dt = 1e-3
    check_steps(args)
    check_runs(f"--n-train {args.n_train}", args.n_train)
    check_runs(f"--n-validation {args.n_validation}", args.n_validation)
    with as_input_error():
        settings = SearchSettings(init=args.init, objective=args.objective, u_max=args.u_max,
                                  steps=args.steps if args.method == "gradient" else DEFAULT_STEPS,
                                  seed=args.seed, lr=args.lr, n_train=args.n_train, n_validation=args.n_validation,
                                  eval_every=args.eval_every, box=box, params=params, t_final=args.t_final,
                                  arm_limit=args.arm_limit)
    check_start_placement(None if settings.init == "random" else settings.init, params)
    created = make_parents(out)
    try:
        result = _locked_run(args, settings, out, ckpt)
    except BaseException:
        remove_empty(created)
        raise
    budget_text = (f"{result['steps']} steps" if args.method == "gradient" else f"{result['evals']:.0f} evaluations")
    warn_not_improved(result, settings.init, budget_text)
    if not args.quiet:
        m = result.get("measures", {})
        print(f"chosen: {_chosen_text(result, settings.objective)}")
        print(f"poles: {format_result_poles(result['poles'])}")
        print(f"K: {[round(k, 4) for k in result['K']]}")
        if m:
            from ..search.problem import format_reach

            print(f"validation: held {m['held']:.3f}, caught {m['caught']:.3f}; x2 reach held "
                  f"{format_reach(m['reach_x2_held'], m['reach_limit_x2'])} / caught "
                  f"{format_reach(m['reach_x2_caught'], m['reach_limit_x2'])} rad, x1 reach held "
                  f"{format_reach(m['reach_x1_held'], m['reach_limit_x1'])} / caught "
                  f"{format_reach(m['reach_x1_caught'], m['reach_limit_x1'])} rad")
        print(f"wrote {out}; use it with --poles optimized --optimized {out}")
    return 0


def _chosen_text(result: dict, objective: str) -> str:
    """Which iterate the result is and by which score (the progress bar shows the same)."""
    if "best_step" in result:
        where = f"step {result['best_step']} of {result['steps']}"
    elif "gradient_share" in result:
        where = (f"the best of {result['gradient_steps']} gradient steps then CMA-ES, {result['evals']:.0f} "
                 f"evaluation equivalents (the gradient phase reached {result['gradient_train_hard']:.3f})")
    else:
        where = f"the best of {result['evals']} evaluations"
    return (f"{where}, by training {objective} {result['train_hard']:.3f} (start "
            f"{result['start_train_hard']:.3f}); the validation line below is measured on other states")


def _locked_run(args, settings, out: Path, ckpt: Path) -> dict:
    from ..search.checkpoint import read_checkpoint
    from ..search.gradient import run_search

    if args.method != "gradient":
        return _locked_baseline(args, settings, out)
    with FileLock(Path(f"{out}.lock"), out):
        if args.resume:
            with as_input_error():
                data = read_checkpoint(ckpt)
            if data.get("fingerprint") != settings.fingerprint():
                raise CLIError(f"the checkpoint {ckpt} belongs to different settings; resume with the same options "
                               "(and precision), or pass --force without --resume to start over")
        elif not args.force:
            if out.exists():
                raise CLIError(f"{out} already exists; pass --force to overwrite it")
            if ckpt.exists():
                raise CLIError(f"an unfinished run's checkpoint exists at {ckpt}; pass --resume to continue it "
                               "or --force to start over")
        if enabled(args):
            cap = f", capped at {args.budget:g} s" if args.budget is not None else ""
            print(f"optimize: {settings.steps} steps{cap} from {settings.init}, objective {settings.objective}. "
                  f"Progress bar: surrogate = the smooth training objective; best train {settings.objective} = the "
                  f"hard fraction of the {settings.n_train} training starts of the best step so far (the result "
                  f"keeps that step); validation {settings.objective} = the current step's hard fraction of the "
                  f"{settings.n_validation} validation starts (every {settings.eval_every} steps). The first step "
                  "compiles (several seconds)", file=sys.stderr)
        try:
            return run_search(settings, out, resume=args.resume, checkpoint_every=args.checkpoint_every,
                              progress=enabled(args), budget_s=args.budget)
        except OSError as exc:
            if exc.filename is not None:
                raise
            raise WriteError(f"cannot write {out} or its checkpoint {ckpt}: {exc.strerror or exc}") from exc
        except KeyboardInterrupt:
            raise CLIInterrupt(f"interrupted; {ckpt} holds the finished steps (continue with --resume)") from None


def _locked_baseline(args, settings, out: Path) -> dict:
    """``--method hybrid|cmaes|random`` on the ideal loop: ripjax.search.hybrid.run_hybrid or
    ripjax.search.baselines.run_baseline, no checkpoint."""
    from ..search.baselines import run_baseline
    from ..search.checkpoint import write_json_atomic
    from ..search.hybrid import run_hybrid
    from .output import command_line, precision

    with FileLock(Path(f"{out}.lock"), out):
        if out.exists() and not args.force:
            raise CLIError(f"{out} already exists; pass --force to overwrite it")
        if enabled(args):
            cap = f", capped at {args.budget:g} s" if args.budget is not None else ""
            print(f"optimize: {args.method}, at most {args.evaluations} evaluations{cap}, from {settings.init}, "
                  f"objective {settings.objective}; each line: the best training {settings.objective} so far "
                  f"(the result is chosen by it) and that set's validation {settings.objective}", file=sys.stderr)
        try:
            if args.method == HYBRID:
                with as_input_error():
                    result = run_hybrid(settings, evaluations=args.evaluations, budget_s=args.budget,
                                        progress=enabled(args))
            else:
                result = run_baseline(args.method, settings, args.budget, evaluations=args.evaluations,
                                      popsize=POPSIZE, progress=enabled(args))
        except KeyboardInterrupt:
            raise CLIInterrupt(f"interrupted; nothing was written to {out}") from None
        result = json_safe({**result, "settings": settings.to_dict(), "complete": True,
                            "precision": precision(), "command": command_line(args)})
        try:
            write_json_atomic(out, result)
        except OSError as exc:
            raise WriteError(f"cannot write {out}: {exc.strerror or exc}") from exc
        return result


# ----------------------------------------------------------------------------------------------
# optimize --rig


def _check_rig_options(args):
    for dest, opt in NOT_WITH_RIG:
        v = getattr(args, dest, None)
        if given(args, dest) or (dest in ("resume", "box", "arm_limit") and v not in (None, False)):
            why = ("the robust search keeps no checkpoints"
                   if dest in ("resume", "checkpoint_every", "eval_every") else
                   "the robust search uses the default design box, the caught objective and no arm limit")
            raise CLIError(f"{opt} does not apply with --rig ({why})")
    if args.init == "random":
        raise CLIError("--init random does not apply with --rig; give C1, C2 or four poles")
    if args.plant_seed == VALIDATION_PLANT_SEED:
        raise CLIError(f"--plant-seed {args.plant_seed} is the seed of the held-out plants of the result's "
                       "robust_measures; train on other plants (default 100)")


def _run_rig(args) -> int:
    out = check_out_file(args.out)
    _check_rig_options(args)
    resolve_budget(args, rig=True)  # these checks come before JAX's import

    import numpy as np

    from ..poles import resolve_poles
    from ..search.space import poles_to_theta

    args.dt = 1e-3
    check_steps(args)
    rig = load_rig_option(args)
    if args.tolerance is not None:  # the identified plant's tolerances (ripjax.identify.tolerance)
        from ..identify.tolerance import load_tolerance

        with as_input_error():
            rig = rig.replace(tolerance=load_tolerance(args.tolerance), tolerances=())
    load_params(args)  # a bad --params is one line before any work
    n_train = args.n_train if given(args, "n_train") else 128
    n_validation = args.n_validation if given(args, "n_validation") else 4096
    check_runs(f"--plants {args.plants} x --n-train {n_train}", args.plants * n_train)
    check_runs(f"--validation-plants {args.validation_plants} x --n-validation {n_validation}",
               args.validation_plants * n_validation)
    with as_input_error():
        init = resolve_poles(args.init)
        theta0 = poles_to_theta(init.poles)
    check_start_placement(init.poles, load_params(args))
    if out.exists() and not args.force:
        raise CLIError(f"{out} already exists; pass --force to overwrite it")
    created = make_parents(out)
    try:
        with FileLock(Path(f"{out}.lock"), out):
            result = _rig_search(args, rig, np.asarray(theta0, float), init, n_train, n_validation, out)
    except BaseException:
        remove_empty(created)
        raise
    found = result["search"]
    budget_text = (f"{found['steps']} steps" if args.method == "gradient" else f"{found['evals']} evaluations")
    warn_not_improved(found, init.label, budget_text)
    if not args.quiet:
        m = result["robust_measures"]
        where = (f"step {found['best_step']} of {found['steps']}" if args.method == "gradient"
                 else f"the best of {found['evals']} evaluations")
        print(f"chosen: {where}, by the training objective {found['best_train_hard']:.3f} (start "
              f"{found['start_train_hard']:.3f}); the held-out line below is measured on other plants and states")
        print(f"poles: {format_result_poles(result['poles'])}")
        print(f"K: {[round(k, 4) for k in result['K']]}")
        print(f"held-out ({m['M']} plants, seed {m['seed']}, {m['n_states']} states): caught mean "
              f"{m['caught_mean']:.3f}, worst plant {m['caught_worst']:.3f}, 10 % quantile {m['caught_q10']:.3f}; "
              f"nominal plant {m['caught_nominal_rig']:.3f}; ideal loop {m['caught_ideal']:.3f}")
        print(f"wrote {out}; use it with --poles optimized --optimized {out}")
    return 0


def _rig_search(args, rig, theta0, init, n_train, n_validation, out: Path) -> dict:
    import jax
    import numpy as np

    from ..rig import rig_measures, sample_plants
    from ..search.checkpoint import write_json_atomic
    from ..search.robust import run_robust_cmaes, run_robust_gradient
    from ..search.space import theta_to_poles
    from ..states import sobol_states
    from .output import command_line, precision

    X = sobol_states(n_train, seed=1)
    nominal = load_params(args)  # the plant K is designed on; the training plants are drawn around it
    plants = sample_plants(args.plants, rig.tolerance_map(), seed=args.plant_seed, nominal=nominal)
    if enabled(args):
        budget = f"{args.steps} steps" if args.method == "gradient" else f"at most {args.evaluations} evaluations"
        cap = f", capped at {args.budget:g} s" if args.budget is not None else ""
        print(f"optimize --rig: {args.method}, {budget}{cap}, from {init.label} on {args.plants} plants "
              f"(seed {args.plant_seed}) x {len(X)} states; scoring the start first (it compiles)", file=sys.stderr)
    common = dict(t_final=args.t_final, dt=args.dt, progress=enabled(args), nominal=nominal)
    try:
        if args.method == "gradient":
            found = run_robust_gradient(theta0, X, plants, args.budget, rig, steps=args.steps, lr=args.lr,
                                        X_grad=X[: max(1, len(X) // 3)], **common)
        else:
            found = run_robust_cmaes(theta0, X, plants, args.budget, rig, evaluations=args.evaluations,
                                     popsize=POPSIZE, **common)
    except KeyboardInterrupt:
        raise CLIInterrupt(f"interrupted; nothing was written to {out}") from None
    theta = np.asarray(found["theta"], float)
    poles = theta_to_poles(theta)
    K = np.asarray(found["K"], float)
    with stage(args, f"optimize --rig: held-out measures of the result on {args.validation_plants} plants x "
                     f"{n_validation} states (compiles first)"):
        m = rig_measures(K, rig, M=args.validation_plants, seed=VALIDATION_PLANT_SEED, n_states=n_validation,
                         t_final=args.t_final, dt=args.dt, params=nominal)
    search = {k: v for k, v in found.items() if k not in ("theta", "K")}
    result = json_safe({
        "poles": [[float(z.real), float(z.imag)] for z in poles],
        "K": K.tolist(),
        "u_max": rig_u_max(rig),
        "objective": "caught on the rig: 0.5 mean + 0.5 mean of the worst quarter of the training plants",
        "rig": rig_record(rig),
        "params": nominal.to_dict(),
        "robust_measures": {**m, "rig": rig_record(rig)},
        "method": found.get("method", args.method),
        "init": init.label,
        "theta": theta.tolist(),
        "training": {"plants": args.plants, "plant_seed": args.plant_seed, "n_states": int(len(X)), "states_seed": 1,
                     "steps": args.steps if args.method == "gradient" else None,
                     "evaluations": args.evaluations if args.method != "gradient" else None,
                     "budget_s": args.budget, "t_final": args.t_final, "dt": args.dt},
        "search": search,
        "precision": precision(),
        "jax_version": jax.__version__,
        "command": command_line(args),
        "complete": True,
    })
    try:
        write_json_atomic(out, result)
    except OSError as exc:
        raise WriteError(f"cannot write {out}: {exc.strerror or exc}") from exc
    return result
