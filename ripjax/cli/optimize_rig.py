"""``ripjax optimize --rig``: the robust search of :mod:`ripjax.search.robust` on the sampled rig, from the
command line (the ideal loop's path is :mod:`ripjax.cli.optimize`; the shared options and checks are
:mod:`ripjax.cli.optimize_options`).

The training plants are drawn around ``--params`` within the rig profile's tolerances (or ``--tolerance``'s);
the result gets ``robust_measures`` on held-out plants (seed :data:`VALIDATION_PLANT_SEED`) and states.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import CLIError, CLIInterrupt, as_input_error
from .feedback import enabled, stage
from .optimize_options import (
    POPSIZE,
    check_out_file,
    check_start_placement,
    format_result_poles,
    resolve_budget,
    warn_not_improved,
)
from .options import check_runs, check_steps, given, json_safe, load_params, load_rig_option, rig_record, rig_u_max
from .output import FileLock, WriteError, make_parents, remove_empty

if TYPE_CHECKING:
    import argparse


__all__ = ["run_rig", "NOT_WITH_RIG", "VALIDATION_PLANT_SEED"]

NOT_WITH_RIG = (("resume", "--resume"), ("checkpoint_every", "--checkpoint-every"), ("box", "--box"),
                ("objective", "--objective"), ("arm_limit", "--arm-limit"),
                ("eval_every", "--eval-every"), ("seed", "--seed"))
VALIDATION_PLANT_SEED = 0
"""The held-out plants of the result's robust_measures (rig_measures' default, as in docs/rig.md)."""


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


def run_rig(args: argparse.Namespace) -> int:
    """``ripjax optimize --rig ...``: the checks (before JAX), the robust search, its held-out measures, the file."""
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

    from ..rig import sample_plants
    from ..search.checkpoint import write_json_atomic
    from ..search.rig_measures import rig_measures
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
