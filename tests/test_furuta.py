"""The full rigid-body (Furuta) model: energy, linearisation, reduction to the paper's model, an independent
NumPy transcription, DOP853 near the caught boundary, and the one closed loop carrying it."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import T_FALL

import ripjax
from ripjax import PAPER_PARAMS
from ripjax.closed_loop import BLEW_UP, FELL
from ripjax.errors import InputError
from ripjax.furuta import FurutaConstants, energy, furuta_constants
from ripjax.model import accelerations, model_constants
from ripjax.paper.printed import CORRECTED_A
from ripjax.params import load_params, params_from_mapping, params_to_toml
from ripjax.search.verify import numpy_furuta_dynamics, numpy_rk4_outcomes, reference_verdict

FULL = PAPER_PARAMS.replace(model="furuta")
TABLE_1 = PAPER_PARAMS.to_dict()


@pytest.fixture
def x64():
    with jax.enable_x64(True):
        yield


def _K(params=PAPER_PARAMS, poles=ripjax.C2):
    A, B, _, _ = ripjax.linearize(params)
    return np.asarray(ripjax.place(A, B, poles), float)


@pytest.mark.parametrize("model", ["furuta", "furuta_point_mass"])
def test_energy_is_conserved_without_friction_and_input(x64, model):
    p = PAPER_PARAMS.replace(model=model, Be=0.0)  # the spring Kf x1 stays: it is conservative
    x0 = np.array([0.4, 2.6, 4.0, -7.0])  # large angles and rates: the pendulum goes over the top
    traj = ripjax.simulate(np.zeros(4), x0, params=p, t_final=10.0, dt=2.5e-4)
    e = np.asarray(energy(jnp.asarray(traj.x), p))
    assert np.abs(traj.x[:, 1]).max() > np.pi  # it swung through large angles
    scale = 0.5 * furuta_constants(p).c * x0[2] ** 2 + furuta_constants(p).mgL  # a typical energy
    assert np.abs(e - e[0]).max() / scale < 1e-8
    # and the energy is not a constant of some other motion: the paper's model does not conserve it (the
    # same steps as above, so the energy's and the trajectory's eager ops run on shapes already compiled)
    paper = ripjax.simulate(np.zeros(4), x0, params=PAPER_PARAMS.replace(Be=0.0), t_final=10.0, dt=2.5e-4)
    e_paper = np.asarray(energy(jnp.asarray(paper.x), p))
    assert np.abs(e_paper - e_paper[0]).max() / scale > 1e-3


def test_linearisation_is_eq_17_at_the_upright(x64):
    A, B, _, _ = ripjax.linearize(FULL)
    A0, B0, _, _ = ripjax.linearize(PAPER_PARAMS)
    np.testing.assert_allclose(np.asarray(A), CORRECTED_A, atol=5e-4)  # the paper's printed digits
    np.testing.assert_allclose(np.asarray(A), np.asarray(A0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.asarray(B), np.asarray(B0), rtol=1e-12)


def test_zeroing_the_lean_inertia_and_couplings_gives_the_paper_model(x64):
    rng = np.random.default_rng(3)
    X = rng.uniform([-3, -3, -8, -12], [3, 3, 8, 12], size=(200, 4))
    U = rng.uniform(-20, 20, 200)
    k = furuta_constants(FULL, b2=0.0)  # b s^2 and the two couplings are the b2 terms
    full = accelerations(*X.T, U, k)
    paper = accelerations(*X.T, U, model_constants(PAPER_PARAMS))
    np.testing.assert_allclose(np.asarray(full), np.asarray(paper), rtol=1e-12, atol=1e-10)
    # with b2 the models differ away from the upright
    assert np.abs(np.asarray(accelerations(*X.T, U, model_constants(FULL))) - np.asarray(paper)).max() > 1.0


@pytest.mark.parametrize("model", ["furuta", "furuta_point_mass"])
def test_independent_numpy_transcription_agrees_on_states_and_trajectories(x64, model):
    p = PAPER_PARAMS.replace(model=model, Bp=0.002, tau_c_arm=0.01, tau_c_pend=0.001, u_deadband=0.2)
    rng = np.random.default_rng(0)
    X = rng.uniform(-4, 4, size=(64, 4))
    U = rng.uniform(-10, 10, 64)
    # one compiled program for the 8 states (eagerly, each of the step's ops compiled on its own: issue 18)
    mine = np.asarray(jax.jit(jax.vmap(ripjax.dynamics, in_axes=(0, 0, None)))(X[:8], U[:8], p))
    np.testing.assert_allclose(mine, numpy_furuta_dynamics(X[:8], U[:8], p, exact_sign=False), rtol=1e-11,
                               atol=1e-11)
    K = _K(p.replace(u_deadband=0.0))  # at u = 0 the dead-band has no slope: place on the plant without it
    X0 = np.array([[0.0, 0.4, 0.0, 0.0], [1.0, -0.3, 2.0, 1.0], [-0.5, 0.2, -1.0, 3.0]])
    traj = ripjax.simulate(K, X0, params=p, t_final=T_FALL, u_max=10.0)
    ref = numpy_rk4_outcomes(K, X0, p, u_max=10.0, t_final=T_FALL, exact_sign=False)
    np.testing.assert_allclose(traj.x[:, -1], ref["x_final"], rtol=1e-9, atol=1e-9)


def test_verdicts_agree_with_the_independent_implementation(x64):
    from ripjax.search.problem import DEFAULT_REGION, sobol_states

    X = sobol_states(64, DEFAULT_REGION, seed=5)  # >= 0.99 of 64: every start agrees
    from ripjax.poles import resolve_poles

    for K in (_K(FULL), _K(FULL, resolve_poles("optimized:caught").poles)):
        v = ripjax.metrics.verdicts(K, X, params=FULL, t_final=5.0)
        ref = numpy_rk4_outcomes(K, X, FULL, t_final=5.0)
        assert 0.1 < ref["caught"].mean() < 0.9  # a mixed set: the check can fail
        assert (v.verdict == BLEW_UP).any() and (v.verdict == FELL).any()  # both ways of not being held
        assert (v.held == ref["held"]).mean() >= 0.99
        assert (v.caught == ref["caught"]).mean() >= 0.99


def test_dop853_agrees_on_verdicts_near_the_caught_boundary(x64):
    """The 3 starts of the pool nearest the caught boundary (a fall and two catches), every one agreeing with
    DOP853 at 1e-10.  Further out come starts whose unsaturated loop runs away (ripjax: blown up), which cost
    DOP853 about 9 CPU-s each to follow to the runaway bound; the blow-up side is checked start by start
    against the NumPy transcription in test_verdicts_agree_with_the_independent_implementation (issue 18)."""
    from ripjax.search.verify import boundary_states

    K = _K(FULL)
    X, ok = boundary_states(K, None, 3, pool=512, criterion="caught", params=FULL)
    assert ok.any() and (~ok).any()  # both sides of the boundary
    agree = [reference_verdict(K, x, None, params=FULL)["caught"] == bool(o) for x, o in zip(X, ok, strict=True)]
    assert all(agree), agree


def test_smooth_coulomb_against_the_exact_sign(x64):
    p = FULL.replace(tau_c_arm=0.01, tau_c_pend=0.001)
    from ripjax.search.problem import DEFAULT_REGION, sobol_states

    X = sobol_states(64, DEFAULT_REGION, seed=6)
    K = _K(p)
    v = ripjax.metrics.verdicts(K, X, params=p, t_final=T_FALL)
    exact = numpy_rk4_outcomes(K, X, p, t_final=T_FALL, exact_sign=True)
    assert (v.held == exact["held"]).mean() >= 0.95


def test_the_models_differ_where_the_pendulum_leans(x64):
    d = np.linspace(-1, 1, 201)
    x0 = np.stack([0 * d, d, 0 * d, 0 * d], axis=1)
    K = _K()
    reach = {}
    for p in (PAPER_PARAMS, FULL):
        mp = np.asarray(ripjax.max_pendulum_angle(K, x0, params=p))
        reach[p.model] = d[mp < np.pi].max()
    assert reach["paper"] == pytest.approx(0.85)  # the README's C2 number, unchanged
    assert reach["furuta"] < reach["paper"] - 0.1


def test_the_paper_branch_is_bit_for_bit_and_its_pytree_unchanged(x64):
    leaves, tree = jax.tree_util.tree_flatten(PAPER_PARAMS)
    assert len(leaves) == 8 and len(jax.tree_util.tree_leaves(FULL)) == 12
    assert isinstance(model_constants(FULL), FurutaConstants) and isinstance(model_constants(PAPER_PARAMS), tuple)
    x = jnp.array([0.1, 0.7, -1.0, 2.0])
    m, L, r = 0.125, 0.1675, 0.215
    D = np.array([[-m * L * r * np.cos(0.7), 4 / 3 * m * L**2], [0.0023 + m * r**2, -m * L * r * np.cos(0.7)]])
    H = np.array([-m * 9.81 * L * np.sin(0.7), m * L * r * 4.0 * np.sin(0.7) + 0.004 * -1.0 + 0.0805 * 0.1])
    np.testing.assert_allclose(np.asarray(ripjax.dynamics(x, 1.0, PAPER_PARAMS))[2:],
                               np.linalg.solve(D, np.array([0, 0.1513]) - H), rtol=1e-12)


def test_vmap_and_grad_over_full_model_plants(x64):
    from ripjax.rig import sample_plants

    plants = sample_plants(4, {"default": 0.1, "Bp": 0.5}, 0, nominal=FULL.replace(Bp=0.002))
    assert plants.model == "furuta" and np.ndim(plants.Bp) == 1
    f = lambda p: ripjax.dynamics(jnp.array([0.1, 0.5, 1.0, -1.0]), 1.0, p)[3]  # noqa: E731
    out = jax.vmap(f)(jax.tree_util.tree_map(jnp.asarray, plants))
    assert out.shape == (4,) and np.all(np.isfinite(out))
    g = jax.grad(f)(FULL.replace(Bp=0.002))
    assert g.model == "furuta" and g.Bp != 0 and np.isfinite(g.m)


# ------------------------------------------------------------------------------------------------
# parameter files and bad input

def _table(**extra):
    return "\n".join([f"{k} = {v}" for k, v in {**TABLE_1, **extra}.items()]) + "\n"


def test_a_file_with_model_furuta_and_table_1_is_the_full_model_at_table_1(tmp_path):
    f = tmp_path / "full.toml"
    f.write_text('model = "furuta"\n' + _table())
    p = load_params(f)
    assert p == FULL and p.model == "furuta" and p.Bp == 0.0
    f.write_text('model = "furuta"\n' + _table(Bp=0.002, tau_c_arm=0.01))
    p = load_params(f)
    assert (p.Bp, p.tau_c_arm, p.tau_c_pend) == (0.002, 0.01, 0.0)
    g = tmp_path / "back.toml"
    g.write_text(params_to_toml(p))  # the round trip keeps the model
    assert load_params(g) == p
    assert ripjax.Params(**p.to_dict()) == p and PAPER_PARAMS.to_dict() == TABLE_1


@pytest.mark.parametrize("body, match", [
    ('model = "furutta"\n' + _table(), "unknown model 'furutta'; expected one of 'paper', 'furuta'"),
    (_table(Bp=0.001), "'Bp' belong to the full model"),
    ('model = "paper"\n' + _table(u_deadband=0.1), "'u_deadband' belong to the full model"),
    ('model = "furuta"\n' + _table(Bp=-0.001), r"Params.Bp \(N m s/rad\) must be >= 0"),
    ('model = "furuta"\n' + _table(tau_c_arm=-1), r"Params.tau_c_arm \(N m\) must be >= 0"),
    ('model = "furuta"\n' + _table(u_deadband=-0.5), r"Params.u_deadband \(V\) must be >= 0"),
    ('model = "furuta"\n' + _table(Jp=0.1), r"unknown key\(s\) 'Jp'"),
    ("model = 3\n" + _table(), "unknown model 3"),
])
def test_bad_model_files_give_one_line_errors(tmp_path, body, match):
    f = tmp_path / "p.toml"
    f.write_text(body)
    with pytest.raises(InputError, match=match) as err:
        load_params(f)
    assert "\n" not in str(err.value) and str(f) in str(err.value)


def test_params_refuses_full_model_terms_under_the_paper_model():
    with pytest.raises(InputError, match="Bp is a parameter of the full model"):
        PAPER_PARAMS.replace(Bp=0.1)
    with pytest.raises(InputError, match="unknown model"):
        PAPER_PARAMS.replace(model="Furuta")
    with pytest.raises(InputError, match="unknown model"):
        params_from_mapping({**TABLE_1, "model": "lagrange"})


def test_zero_coulomb_and_deadband_are_left_out_of_the_step_without_changing_it(x64):
    X = np.random.default_rng(4).uniform(-3, 3, size=(50, 4))
    U = np.linspace(-5, 5, 50)
    k = model_constants(FULL)
    assert k.friction is False and model_constants(FULL.replace(u_deadband=0.1)).friction is True
    kept = accelerations(*X.T, U, k._replace(friction=True))  # the same plant with the terms computed
    np.testing.assert_array_equal(np.asarray(accelerations(*X.T, U, k)), np.asarray(kept))
    # the static data remembers it through transformations; a non-zero torque keeps its derivative
    f = lambda p: ripjax.dynamics(jnp.array([0.1, 0.5, 1.0, -1.0]), 1.0, p)[2]  # noqa: E731
    finite_difference = (float(f(FULL.replace(tau_c_arm=1e-3))) - float(f(FULL))) / 1e-3
    assert float(jax.grad(f)(FULL.replace(tau_c_arm=1e-9)).tau_c_arm) == pytest.approx(finite_difference, rel=1e-3)
    assert finite_difference < -1.0  # friction opposes the arm's motion (x3 = 1 > 0)
