"""The population search and the hybrid (issue 22): a vmapped population equals independent single searches,
pruning copies the best members, the members' minibatch gradients on disjoint halves average to the library's
full-batch gradient, its direction climbs the hard fraction (central differences on other states), and the new
default of ``ripjax optimize`` (the hybrid) runs within its evaluation budget."""

import json

import jax.numpy as jnp
import numpy as np
import optax
import pytest
from conftest import WIRING_T, run_here

from ripjax.errors import InputError
from ripjax.search.driver import SearchState, run_gradient
from ripjax.search.gradient import IdealProblem, SearchSettings, hard_objective, initial_theta, make_value_and_grad
from ripjax.search.hybrid import HybridConfig, gradient_phase_cost, gradient_steps_within, run_hybrid
from ripjax.search.population import (
    PopulationConfig,
    PopulationProblem,
    member_batches,
    member_starts,
    population_value_and_grad,
    run_members,
)
from ripjax.search.problem import sobol_states

# the held objective: over the wiring horizon some starts fall and none has settled yet
S = SearchSettings(n_train=16, n_validation=32, t_final=WIRING_T, steps=3, lr=0.1, grad_clip_quantile=None,
                   objective="held")


@pytest.fixture(scope="module")
def problem():
    return IdealProblem(S, validate=False)


@pytest.fixture(scope="module")
def vg():
    return population_value_and_grad(S)


def test_a_population_equals_independent_single_searches(problem, vg):
    cfg = PopulationConfig(members=2, batch=8, spread=0.3, prune=0.0, score_every=2, seed=4)
    starts = member_starts(initial_theta("C2", 0), cfg)
    assert np.allclose(starts[0], initial_theta("C2", 0)) and not np.allclose(starts[1], starts[0])
    pop = run_members(problem, starts, cfg, 3, vg=vg)
    # member i's search on its own: its start and its minibatch stream (id i) twice, without the other member
    # (two rows: the population's compiled kernel and optimiser ops; one row compiled a set of its own, issue 18)
    singles = [run_members(problem, starts[[i, i]], cfg, 3, ids=[i, i], vg=vg) for i in range(2)]
    for i, one in enumerate(singles):
        for row in range(2):
            assert np.allclose(pop["thetas"][i], one["thetas"][row], atol=1e-5)
            assert np.allclose(pop["scores"][i], one["scores"][row])
    assert not np.allclose(pop["thetas"][0], starts[0])  # the steps moved
    best = max(singles, key=lambda r: r["best"]["train_hard"])["best"]
    assert pop["best"]["train_hard"] == best["train_hard"]
    assert [h["step"] for h in pop["history"]] == [0, 2, 3]


def test_unpruned_members_are_the_plain_driver_on_their_problem(problem, vg):
    """run_members has no loop of its own: without pruning it is run_gradient (Adam) on PopulationProblem with the
    start scored, bit for bit; its best keeps the winning member's row and id instead of the whole (P, 4) array.
    (Two members, 8 states each: the pruning test's compiled shapes.)"""
    cfg = PopulationConfig(members=2, batch=8, spread=0.8, prune=0.0, score_every=2, seed=1)
    starts = member_starts(initial_theta("C2", 0), cfg)
    pop = run_members(problem, starts, cfg, 3, vg=vg)
    opt = optax.adam(S.lr)
    theta = jnp.asarray(starts, problem.dtype)
    plain, why = run_gradient(PopulationProblem(problem, cfg, [0, 1], vg), opt, SearchState(theta, opt.init(theta), 0,
                              0.0, None, []), steps=3, score_every=cfg.score_every, score_start=True)
    assert why == pop["stopped_by"] == "steps" and pop["steps"] == plain.step == 3
    assert np.array_equal(np.asarray(pop["thetas"]), np.asarray(plain.theta, np.float64))
    b, m = plain.best, pop["best"]["member"]
    assert pop["best"] == {"step": b["step"], "member": m, "train_hard": b["train_hard"], "theta": b["theta"][m]}
    assert [h["step"] for h in pop["history"]] == [0, 2, 3]


def test_pruning_copies_the_best_members_onto_the_worst(problem, vg):
    cfg = PopulationConfig(members=2, batch=8, spread=0.8, prune=0.5, score_every=1, seed=1)
    r = run_members(problem, member_starts(initial_theta("C2", 0), cfg), cfg, 1, vg=vg)
    starts = member_starts(initial_theta("C2", 0), cfg)
    assert not np.allclose(starts[0], starts[1])
    th = np.asarray(r["thetas"])
    assert np.allclose(th[0], th[1])  # the worse member (the later one on a tie) is now a copy of the better one


def test_the_minibatch_gradients_average_to_the_library_full_batch_gradient(problem, vg):
    theta = jnp.asarray(initial_theta("C2", 0), problem.dtype)
    temps = np.asarray(S.schedule(0), float)
    # two members on the two disjoint halves of the training states
    idx = np.arange(16)[::-1].reshape(2, 8)
    g, sur = vg(jnp.tile(theta, (2, 1)), jnp.asarray(np.tile(temps, (2, 1)), problem.dtype), jnp.asarray(idx),
                problem.X)
    full, (full_sur, _) = make_value_and_grad(S, problem.X)(theta, *(jnp.asarray(t, problem.dtype) for t in temps))
    assert not np.allclose(g[0], g[1])
    assert np.allclose(np.mean(np.asarray(g), axis=0), full, rtol=1e-4, atol=1e-7)
    assert np.isclose(float(np.mean(sur)), float(full_sur), rtol=1e-5)
    assert float(np.linalg.norm(full)) > 1e-6


def test_member_batches_are_draws_without_replacement_per_member_and_step():
    a = member_batches(100, 10, 3, [0, 1], 5)
    assert a.shape == (2, 10) and all(len(set(r)) == 10 for r in a) and not np.array_equal(a[0], a[1])
    assert np.array_equal(a[1], member_batches(100, 10, 3, [1], 5)[0])  # a member's stream is its own
    assert np.array_equal(member_batches(8, 64, 3, [0], 0)[0], np.arange(8))  # a batch >= the states: all


def test_the_gradient_direction_climbs_the_hard_fraction(problem, vg):
    """Central differences of the hard held fraction on 2048 other states along the estimated gradient
    (the mean of two members' minibatch gradients: all 16 training states) at C2 and at a slower design:
    uphill, as the estimate says, and downhill against it.  (Near the optimum of the caught objective over
    5 s they disagree: results/search/gradient_estimators.json.)"""
    V = sobol_states(2048, S.region, seed=0)
    temps = jnp.asarray(np.tile(S.schedule(S.steps - 1), (2, 1)), problem.dtype)
    for th in (initial_theta("C2", 0), initial_theta("-2,-3,-1.5+1j,-1.5-1j", 0)):
        g, _ = vg(jnp.tile(jnp.asarray(th, problem.dtype), (2, 1)), temps, jnp.arange(16).reshape(2, 8), problem.X)
        u = np.mean(np.asarray(g, float), axis=0)
        u /= np.linalg.norm(u)
        h = 0.1
        up, mid, down = (hard_objective(problem.gain(th + a * h * u), V, S) for a in (1.0, 0.0, -1.0))
        assert up > mid > down, (up, mid, down)


def test_hybrid_budget_and_its_checks():
    cfg = HybridConfig()
    assert gradient_phase_cost(cfg, 1024) == pytest.approx(4.0 * 60 * 64 / 1024 + 7)
    assert gradient_steps_within(cfg, 1024, 97) == 60
    assert gradient_steps_within(cfg, 16, 97) == 11  # 4 equivalents a step (the whole batch) and the scorings
    with pytest.raises(InputError, match="too few for the hybrid search"):
        run_hybrid(S, evaluations=3)
    with pytest.raises(InputError, match="prune must be in"):
        PopulationConfig(prune=1.0)


def test_optimize_defaults_to_the_hybrid_within_its_evaluations(here, capsys):
    # float64 (the command's default) and 16 + 16 states at WIRING_T, as test_search.TINY: the programs this
    # file and the other search tests compile, not a float32 set of its own
    argv = ["optimize", "--init", "C2", "--evaluations", "33", "--n-train", "16", "--n-validation", "16",
            "--t-final", str(WIRING_T), "--out", "h.json"]
    assert run_here(argv) == 0
    out = capsys.readouterr().out
    r = json.loads((here / "h.json").read_text())
    assert r["method"].startswith("hybrid") and r["evals"] <= 33 and r["gradient_steps"] == 3
    assert r["train_hard"] >= r["gradient_train_hard"] >= r["start_train_hard"]
    assert "chosen: the best of 3 gradient steps then CMA-ES" in out


@pytest.mark.parametrize("argv, method", [([], "hybrid"), (["--steps", "2"], "gradient"), (["--lr", "0.1"], "gradient"),
                                          (["--resume"], "gradient"), (["--method", "cmaes"], "cmaes"),
                                          (["--rig", "default"], "cmaes")])
def test_the_default_method_and_the_gradients_own_options(argv, method):
    import argparse

    from ripjax.cli.optimize import add_arguments, resolve_budget

    p = argparse.ArgumentParser()
    add_arguments(p)
    args = p.parse_args([*argv, "--out", "r.json"])
    resolve_budget(args, rig=args.rig is not None)
    assert args.method == method
