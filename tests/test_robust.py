"""The robust search on the rig (ripjax.search.robust): the plant aggregate, its gradient against finite
differences, the hard scores against rig_verdicts, and the searches' bookkeeping on a tiny problem."""

import jax
import numpy as np
import pytest

import ripjax
from ripjax.errors import InputError
from ripjax.rig import DEFAULT_RIG, RigProfile, rig_verdicts, sample_plants
from ripjax.search.robust import (
    DEFAULT_AGGREGATE,
    PlantAggregate,
    make_rig_value_and_grad,
    rig_caught_per_plant,
    run_robust_cmaes,
    run_robust_gradient,
)
from ripjax.search.space import poles_to_theta

# One tiny problem for the tests below, so that the gradient and the verdicts compile once (3 starts: the
# padded bucket of 16 rows, 2 plants and T_FALL = 2 s: the batched rig kernel of test_rig and test_cli_rig).
X3 = np.array([[0.0, 0.2, 0.0, 0.0], [0.3, -0.1, 0.5, 0.0], [-0.2, 0.4, 0.0, 1.0]])
AGG = PlantAggregate(0.5, 0.34)  # round(0.34 M) = 1 of the 2 plants is "the worst"
T_FALL = 2.0  # test_rig's horizon for falls and settling (the same compiled rig kernels)


@pytest.fixture(scope="module")
def plants2():
    return sample_plants(2, 0.1, seed=4)  # two plants, as test_rig and test_cli_rig: one compiled kernel


def test_aggregate_is_mean_blended_with_the_worst_share():
    c = np.array([0.7, 0.2, 0.9, 0.5, 0.6, 0.1, 0.8, 0.4])
    agg = PlantAggregate(worst_weight=0.5, worst_fraction=0.25)  # the worst 2 of 8: 0.1, 0.2
    assert float(agg(c)) == pytest.approx(0.5 * c.mean() + 0.5 * 0.15)
    w = np.asarray(agg.weights(c))
    assert w.sum() == pytest.approx(1.0)
    assert w[5] == w[1] > w[0] == w[2]
    assert float(PlantAggregate(worst_weight=0.0)(c)) == pytest.approx(c.mean())
    assert float(PlantAggregate(worst_weight=1.0, worst_fraction=1e-3)(c)) == pytest.approx(0.1)  # the worst plant
    assert DEFAULT_AGGREGATE.to_dict() == {"worst_weight": 0.5, "worst_fraction": 0.25}


@pytest.mark.parametrize("kwargs, words", [
    ({"worst_weight": -0.1}, "worst_weight must be in [0, 1]"),
    ({"worst_weight": 1.5}, "worst_weight must be in [0, 1]"),
    ({"worst_fraction": 0.0}, "worst_fraction must be in (0, 1]"),
    ({"worst_fraction": "a"}, "worst_fraction must be a number"),
])
def test_aggregate_errors(kwargs, words):
    with pytest.raises(InputError, match=words.replace("[", r"\[").replace("(", r"\(")):
        PlantAggregate(**kwargs)


def test_blended_gradient_matches_finite_differences_with_a_fine_encoder(plants2):
    """The worst-plant weights are constant between switches, so away from one the estimate is the exact
    derivative of the blended surrogate (with a fine encoder and no clipping)."""
    import jax.numpy as jnp

    theta = jnp.asarray(poles_to_theta(ripjax.C2))
    fine = RigProfile(counts_per_rev=2**40)
    f = make_rig_value_and_grad(X3, plants2, fine, t_final=T_FALL, grad_clip_quantile=None, aggregate=AGG)
    g, s = f(theta)
    h = 1e-5
    for i in range(4):
        e = jnp.zeros(4).at[i].set(h)
        fd = (float(f(theta + e)[1]) - float(f(theta - e)[1])) / (2 * h)
        assert abs(float(g[i]) - fd) <= 1e-3 * abs(fd) + 1e-5, (i, float(g[i]), fd)
    assert 0 < float(s) < 1
    g2, s2 = make_rig_value_and_grad(X3, plants2, DEFAULT_RIG, t_final=T_FALL, aggregate=AGG)(theta)
    assert np.all(np.isfinite(np.asarray(g2))) and np.abs(np.asarray(g2)).max() > 0  # default encoder: finite


def test_hard_scores_are_rig_verdicts_per_plant(gains, plants2):
    X = np.array([[0.0, 0.2, 0.0, 0.0], [0.0, 0.9, 0.0, 0.0], [1.0, -0.3, 0.0, 2.0], [0.0, 0.05, 0.0, 0.0]])
    c = rig_caught_per_plant(gains["C2"], X, plants2, t_final=T_FALL)
    v = rig_verdicts(gains["C2"], X, params=plants2, t_final=T_FALL)
    np.testing.assert_array_equal(c, v.caught.mean(axis=1))
    with pytest.raises(InputError, match="batch from ripjax.rig.sample_plants"):
        rig_caught_per_plant(gains["C2"], X, ripjax.PAPER_PARAMS)


def test_searches_keep_their_best_iterate_and_history(plants2):
    X, plants = X3, plants2
    theta0 = poles_to_theta(ripjax.C2)
    # step and evaluation budgets (the same runs on every machine) instead of a 0.5 s wall-clock cap each
    g = run_robust_gradient(theta0, X, plants, steps=2, t_final=T_FALL, eval_every=1, aggregate=AGG)
    hard = [h["train_hard"] for h in g["history"] if "train_hard" in h]
    assert g["steps"] >= 1 and g["best_train_hard"] == max(hard)
    assert g["history"][0]["step"] == 0 and "surrogate" in g["history"][0]
    K = np.asarray(g["K"])
    assert float(AGG(rig_caught_per_plant(K, X, plants, t_final=T_FALL))) == pytest.approx(g["best_train_hard"])
    # CMA-ES from C1, which catches none of these starts: its best is not its start, so the K check below
    # compares the kept iterate, not the start (from C2 every iterate scored 1.0)
    c = run_robust_cmaes(poles_to_theta(ripjax.C1), X, plants, evaluations=9, t_final=T_FALL, popsize=4, aggregate=AGG)
    assert c["evals"] == 9 and c["history"][-1]["train_hard"] == c["best_train_hard"]
    assert c["best_train_hard"] > c["history"][0]["train_hard"]
    assert [h["train_hard"] for h in c["history"]] == sorted(h["train_hard"] for h in c["history"])
    assert float(AGG(rig_caught_per_plant(np.asarray(c["K"]), X, plants, DEFAULT_RIG, T_FALL))) == \
        pytest.approx(c["best_train_hard"])


def test_sensitivity_is_one_parameter_at_a_time(gains):
    """Each entry equals rig_verdicts on the plant with that one parameter moved to the tolerance's end, for every
    field.  Over T_FALL: all four starts are caught on the nominal plant and some ends lose some of them (over
    1 s nothing had settled, so every entry but one was 0 and the comparison had nothing to compare)."""
    from ripjax.rig import TOLERANT_FIELDS
    from ripjax.search.rig_measures import rig_sensitivity

    X = np.array([[0.0, 0.2, 0.0, 0.0], [0.0, 0.75, 0.0, 0.0], [1.0, -0.3, 0.0, 2.0], [0.0, 0.8, 0.0, -1.0]])
    rig = DEFAULT_RIG.replace(tolerance=0.3)
    s = rig_sensitivity(gains["C2"], rig, x0=X, t_final=T_FALL)
    assert set(s["fields"]) == set(TOLERANT_FIELDS) and s["tolerance"] == 0.3
    nom = ripjax.PAPER_PARAMS.to_dict()

    def caught(*plants):  # rig_verdicts on each plant, as a batch of two (test_hard_scores' compiled kernel)
        batch = jax.tree_util.tree_map(lambda *v: np.array(v), *plants)
        return rig_verdicts(gains["C2"], X, rig=rig, params=batch, t_final=T_FALL).caught.mean(axis=1)

    for k in TOLERANT_FIELDS:
        low, high = caught(*(ripjax.PAPER_PARAMS.replace(**{k: nom[k] * f}) for f in (0.7, 1.3)))
        assert (s["fields"][k]["low"], s["fields"][k]["high"]) == (low, high), k
    assert np.all(s["nominal"] == caught(ripjax.PAPER_PARAMS, ripjax.PAPER_PARAMS))
    ends = {s["fields"][k][end] for k in TOLERANT_FIELDS for end in ("low", "high")}
    assert len(ends) >= 3 and ends != {s["nominal"]}  # the ends differ from the nominal and from each other
    drops = [s["fields"][k]["drop"] for k in s["ranking"]]
    assert drops == sorted(drops, reverse=True)
    km = s["fields"]["Km"]
    assert km["drop"] == pytest.approx(s["nominal"] - min(km["low"], km["high"]))


def test_the_committed_rig_robust_entries_are_consistent():
    """``results/optimized_poles.json``'s rig entries: K places the stated poles on Table 1, the package
    ships the same entries, and the robust measures are of held-out plants (seed 0), not training ones."""
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    results = json.loads((root / "results" / "optimized_poles.json").read_text())
    shipped = json.loads((root / "ripjax" / "data" / "optimized_poles.json").read_text())
    A, B, _, _ = ripjax.linearize()
    for name in ("rig_robust", "rig_robust_gradient"):
        e = results[name]
        assert shipped[name] == e
        poles = np.array([complex(re, im) for re, im in e["poles"]])
        np.testing.assert_allclose(np.asarray(ripjax.place(A, B, poles)).ravel(), e["K"], rtol=1e-4, atol=1e-5)
        m = e["robust_measures"]
        assert m["seed"] == 0 and e["training"]["plant_seed"] != 0 and m["M"] == 16
        assert m["caught_worst"] == min(m["caught_per_plant"])
        assert m["caught_mean"] == pytest.approx(np.mean(m["caught_per_plant"]))
        assert e["rig"] == DEFAULT_RIG.to_dict()
        from ripjax.poles import resolve_poles

        assert sorted(resolve_poles(f"optimized:{name}").poles.tolist(), key=lambda z: (z.real, z.imag)) == \
            pytest.approx(sorted(poles.tolist(), key=lambda z: (z.real, z.imag)))
