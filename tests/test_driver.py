"""The one search driver (ripjax.search.driver) on a toy problem: its budgets, scoring rule, checkpoint hook
and resume, without any closed-loop simulation (the searches built on it are tested in test_search.py,
test_robust.py, test_checkpoint.py and test_budgets.py)."""

import jax.numpy as jnp
import numpy as np
import optax
import pytest

from ripjax.errors import InputError
from ripjax.search.driver import CMASampler, RandomSampler, SearchState, ZerothState, run_gradient, run_zeroth_order

TARGET = np.array([0.3, -0.2, 0.1, 0.4])


class Toy:
    """Maximise ``-|theta - TARGET|^2 / temperature``; the hard score is ``1 / (1 + |theta - TARGET|^2)``."""

    def __init__(self):
        self.scored = []

    def temperatures(self, k, fraction):
        return 1.0 + (0.0 if fraction is None else fraction)

    def value_and_grad(self, theta, temperature):
        d = theta - TARGET
        return -2.0 * d / temperature, -jnp.sum(d * d) / temperature

    def score(self, theta):
        self.scored.append(np.asarray(theta).tolist())
        return float(1.0 / (1.0 + np.sum((np.asarray(theta) - TARGET) ** 2))), {"n": len(self.scored)}


def _start(opt):
    theta = jnp.zeros(4)
    return SearchState(theta, opt.init(theta), 0, 0.0, {"step": 0, "train_hard": 0.5, "theta": [0.0] * 4}, [])


def _record(step):
    return {"step": step.step, "value": float(step.value), "scored": None if step.scored is None else step.scored[0]}


def test_steps_scoring_and_the_best_iterate():
    opt = optax.adam(0.05)
    state, why = run_gradient(Toy(), opt, _start(opt), steps=7, score_every=3, record=_record)
    assert why == "steps" and state.step == 7 and [h["step"] for h in state.history] == list(range(1, 8))
    # the new iterate is scored when its index is a multiple of 3, and at the last step
    assert [h["step"] for h in state.history if h["scored"] is not None] == [3, 6, 7]
    assert state.best["step"] == 7 and state.best["theta"] == np.asarray(state.theta).tolist()


def test_score_before_scores_the_iterate_a_step_leaves():
    opt = optax.adam(0.05)
    theta = jnp.zeros(4)
    toy = Toy()
    state, _ = run_gradient(toy, opt, SearchState(theta, opt.init(theta), 0, 0.0, None, []), steps=5, score_every=2,
                            score_before=True, record=_record)
    assert [h["step"] - 1 for h in state.history if h["scored"] is not None] == [0, 2, 4]  # and the last, 4
    assert state.best["step"] == 4 and len(toy.scored) == 3


def test_a_checkpoint_resumes_bit_for_bit():
    opt = optax.adam(0.05)
    whole, _ = run_gradient(Toy(), opt, _start(opt), steps=6, record=_record)
    saved = []
    part, why = run_gradient(Toy(), opt, _start(opt), steps=6, stop_after=4, record=_record,
                             checkpoint=lambda s: saved.append(s.to_checkpoint()), checkpoint_every=3)
    assert why == "stop_after" and [c["step"] for c in saved] == [3, 4]  # every 3 steps and at the early stop
    rest, why = run_gradient(Toy(), opt, SearchState.from_checkpoint(saved[-1], opt, whole.theta.dtype), steps=6,
                             record=_record)
    assert why == "steps" and rest.history == whole.history and rest.best == whole.best
    assert np.array_equal(np.asarray(rest.theta), np.asarray(whole.theta))
    with pytest.raises(InputError, match="cannot restore the optimiser state"):
        broken = {**saved[-1], "state": {"theta": [0.0] * 4, "opt_leaves": []}}
        SearchState.from_checkpoint(broken, opt, whole.theta.dtype)


def test_the_wall_clock_cap_does_not_count_the_first_step():
    opt = optax.adam(0.05)
    state, why = run_gradient(Toy(), opt, _start(opt), steps=5, budget_s=1e-12)
    assert why == "budget_s" and state.step == 2  # the first (compiling) step is free, the second spends the cap


def test_should_stop_and_hyperparameters():
    opt = optax.inject_hyperparams(optax.adam)(learning_rate=0.1)
    seen = []
    state, why = run_gradient(Toy(), opt, _start(opt), should_stop=lambda: len(seen) >= 3,
                              hyperparams=lambda k, f: {"learning_rate": jnp.asarray(0.1 / (k + 1))},
                              progress=lambda step: seen.append(step.state.step))
    assert why == "stopped" and seen == [1, 2, 3]
    assert float(state.opt_state.hyperparams["learning_rate"]) == pytest.approx(1 / 30)  # set before step k = 2


def _toy_zeroth(sampler, **kw):
    toy = Toy()
    state = ZerothState.start(np.zeros(4), toy.score(np.zeros(4)), 0.0)
    state = state._replace(history=[{"evals": 1}])
    return run_zeroth_order(toy, sampler, state, record=lambda s: {"evals": s.evals, "best": s.score}, **kw)


@pytest.mark.parametrize("make", [lambda: RandomSampler(4, seed=0), lambda: CMASampler(np.zeros(4), 0.3, 4, seed=1)])
def test_zeroth_order_stops_before_a_generation_past_the_evaluations(make):
    state, why = _toy_zeroth(make(), evaluations=11, record_every=2)
    assert why == "evaluations" and state.evals == 9 and state.generation == 2
    assert [h["evals"] for h in state.history] == [1, 9]  # generation 2 (a multiple of 2, and the last)
    again, _ = _toy_zeroth(make(), evaluations=11, record_every=2)
    assert again.history == state.history and np.array_equal(again.theta, state.theta)  # seeded
    assert state.score >= state.start_score and [h["best"] for h in state.history[1:]] == [state.score]
    exact, _ = _toy_zeroth(make(), evaluations=9)
    assert exact.evals == 9  # a generation that lands exactly on the budget still runs


def test_zeroth_order_wall_clock_cap():
    state, why = _toy_zeroth(RandomSampler(4, seed=0), budget_s=1e-12)
    assert why == "budget_s" and state.evals == 5  # one generation: the start's evaluation is not counted


def test_score_start_and_best_of():
    opt = optax.adam(0.05)
    toy = Toy()
    theta = jnp.zeros(4)
    state, _ = run_gradient(toy, opt, SearchState(theta, opt.init(theta), 0, 0.0, None, []), steps=3, score_every=10,
                            score_start=True, best_of=lambda th, scored: {"n": scored[1]["n"]})
    assert toy.scored[0] == [0.0] * 4 and len(toy.scored) == 2  # the start, then the last step's iterate
    assert state.best == {"step": 3, "train_hard": state.best["train_hard"], "n": 2}  # no "theta": best_of's keys
    plain = Toy()
    run_gradient(plain, opt, SearchState(theta, opt.init(theta), 0, 0.0, None, []), steps=3, score_every=10)
    assert len(plain.scored) == 1  # without score_start the start is not scored


def test_after_score_may_replace_the_state():
    opt = optax.adam(0.05)
    calls = []

    def jump(step):
        calls.append((step.scored_step, step.state.step, step.state.best["step"]))
        return step.state._replace(theta=jnp.asarray(TARGET)) if step.scored_step == 1 else None

    toy, plain = Toy(), Toy()
    state, _ = run_gradient(toy, opt, _start(opt), steps=2, after_score=jump)
    unchanged, _ = run_gradient(plain, opt, _start(opt), steps=2, after_score=lambda step: None)
    assert calls == [(1, 1, 1), (2, 2, 2)]  # after every scoring, with the committed state
    assert toy.scored[0] == plain.scored[0] and toy.scored[1] != plain.scored[1]  # step 2 went on from TARGET
    assert np.allclose(toy.scored[1], TARGET, atol=0.06)
    whole, _ = run_gradient(Toy(), opt, _start(opt), steps=2)
    assert np.array_equal(np.asarray(unchanged.theta), np.asarray(whole.theta)) and unchanged.best == whole.best


def test_score_on_stop_scores_the_last_iterate_of_an_early_stop():
    opt = optax.adam(0.05)
    toy, seen, saved = Toy(), [], []
    state, why = run_gradient(toy, opt, _start(opt), steps=5, budget_s=1e-12, score_every=10, score_on_stop=True,
                              after_score=lambda step: seen.append((step.scored_step, step.value)),
                              checkpoint=lambda s: saved.append(s.to_checkpoint()), checkpoint_every=10)
    assert why == "budget_s" and state.step == 2 and len(toy.scored) == 1 and seen == [(2, None)]
    assert state.best["step"] == 2 and saved[-1]["best"] == state.best  # the checkpoint holds the new best
    plain, _ = run_gradient(Toy(), opt, _start(opt), steps=5, budget_s=1e-12, score_every=10)
    assert plain.best["step"] == 0  # without it the stop leaves the start as the best
