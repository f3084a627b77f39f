"""``ripjax optimize``: the pole search from the command line (see :mod:`ripjax.search`; by default the hybrid of
:mod:`ripjax.search.hybrid`).

The result file ``--out FILE.json`` and its checkpoint ``FILE.ckpt.json`` have one writer at a time
(the lock ``FILE.json.lock``); both are written atomically (write, then rename).

The options and the checks before any work are :mod:`ripjax.cli.optimize_options`; ``--rig`` runs
:mod:`ripjax.cli.optimize_rig`.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import CLIError, CLIInterrupt, as_input_error
from .feedback import enabled
from .optimize_options import (
    DEFAULT_STEPS,
    HYBRID,
    POPSIZE,
    RIG_ONLY,
    add_arguments,
    check_out_file,
    check_start_placement,
    format_result_poles,
    parse_box,
    parse_init,
    resolve_budget,
    warn_not_improved,
)
from .optimize_rig import run_rig
from .options import check_runs, check_steps, given, json_safe, load_params, parse_u_max, refuse_without_rig
from .output import FileLock, WriteError, make_parents, remove_empty

if TYPE_CHECKING:
    import argparse


__all__ = ["NAME", "HELP", "EPILOG", "add_arguments", "run", "parse_init", "parse_u_max", "format_result_poles",
           "resolve_budget"]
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



def run(args: argparse.Namespace) -> int:
    if getattr(args, "rig", None) is not None:
        return run_rig(args)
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


