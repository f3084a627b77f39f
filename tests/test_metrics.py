"""held / caught / verdicts: the definitions of issue #9, checked against an independent reference."""

import math

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import reference_run

import ripjax
from ripjax.closed_loop import BLEW_UP, FELL, HELD
from ripjax.errors import InputError
from ripjax.metrics import SettleTolerance, settling_time, verdicts
from ripjax.search.problem import format_reach, measures

HELD_NOT_CAUGHT = [0.63, -0.686, -0.829, 1.293]  # C1: held, arm still 0.14 rad away at 5 s, home by 10 s


def test_held_but_not_caught_and_caught_only_with_a_longer_horizon(gains):
    v5 = verdicts(gains["C1"], [HELD_NOT_CAUGHT])
    v10 = verdicts(gains["C1"], [HELD_NOT_CAUGHT], t_final=10.0)
    assert v5.held[0] and not v5.caught[0]
    assert abs(v5.x_final[0, 0]) > 0.1  # the arm is the reason
    assert v10.held[0] and v10.caught[0]


@pytest.mark.parametrize("x0", [[0.0, 0.3, 0.0, 0.0], HELD_NOT_CAUGHT, [0.0, 1.2, 0.0, 0.0], [1.0, 0.2, -2.0, 3.0]])
def test_verdicts_agree_with_dop853_and_the_definitions(gains, x0):
    K = gains["C1"]
    t, x = reference_run(K, x0)
    mp = np.abs(x[:, 1]).max()
    held = mp < math.pi
    xf = x[-1]
    settled = abs(xf[0]) <= 0.1 and abs(xf[1]) <= 0.05 and abs(xf[2]) <= 0.5 and abs(xf[3]) <= 0.5
    v = verdicts(K, [x0])
    assert bool(v.held[0]) == held
    assert bool(v.caught[0]) == (held and settled)
    if held:
        assert v.mp[0] == pytest.approx(mp, abs=1e-6)
        np.testing.assert_allclose(v.x_final[0], xf, atol=1e-6)
        assert v.arm_travel[0] == pytest.approx(np.abs(x[:, 0]).max(), abs=1e-6)
        st = settling_time(t, x)
        assert (np.isnan(v.settling_time[0]) and st is None) or v.settling_time[0] == pytest.approx(st, abs=2e-3)
    else:
        assert v.verdict[0] == FELL and v.event_time[0] > 0


def test_one_settling_time_the_trajectory_the_verdicts_and_the_recorded_arrays(gains):
    """Trajectory.settling_time and Verdicts.settling_time come from the run's one reduction; the numpy
    settling_time of the stored t, x (the function for logs) gives the same numbers, None where NaN."""
    from ripjax.metrics import settling_seconds
    from ripjax.search.problem import sobol_states

    # 16 starts (one padded batch for the verdicts), each simulated alone: the programs of the other tests
    # here (a 16-row verdict batch, a one-start trajectory) instead of a 48-row trajectory of its own (issue 18)
    X = np.concatenate([sobol_states(14, seed=4) * 0.4, [[0.0, 0.0, 0.0, 0.0], [0.0, 1.2, 0.0, 0.0]]])
    for name in ("C1", "C2"):
        runs = [ripjax.simulate(gains[name], x) for x in X]
        v = verdicts(gains[name], X)
        t = np.asarray(runs[0].t)
        recorded = [settling_time(t, np.asarray(tr.x)) if bool(v.held[k]) else None for k, tr in enumerate(runs)]
        mine = [settling_seconds(tr.settling_time) for tr in runs]
        assert mine == recorded == [settling_seconds(s) for s in v.settling_time]
        kinds = {None if r is None else ("zero" if r == 0 else "positive") for r in recorded}
        assert kinds == {None, "zero", "positive"}  # never out of the band, settled later, and not settled


def test_arm_limit_and_tolerances(gains):
    x0 = [[0.0, 0.5, 0.0, 0.0]]
    v = verdicts(gains["C2"], x0)
    assert v.caught[0]
    tighter = verdicts(gains["C2"], x0, arm_limit=0.5 * float(v.arm_travel[0]))
    assert tighter.held[0] and not tighter.caught[0]
    loose = verdicts(gains["C1"], [HELD_NOT_CAUGHT], settle=SettleTolerance(x1=0.2))
    assert loose.caught[0]
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(InputError, match="settle tolerance x2"):
            SettleTolerance(x2=bad)
    with pytest.raises(InputError, match="arm_limit"):
        verdicts(gains["C2"], x0, arm_limit=0.0)


def test_one_verdict_everywhere(gains):
    K = gains["C1"]
    x0 = [0.0, 1.2, 0.0, 0.0]  # C1 lets this one fall
    # the file's horizon (5 s): the one-start trajectory and MP programs of the other tests here (issue 18)
    tr = ripjax.simulate(K, x0)
    mp = float(ripjax.max_pendulum_angle(K, x0))
    v = verdicts(K, [x0])
    assert int(tr.verdict) == FELL == int(v.verdict[0])
    assert float(tr.mp) == pytest.approx(mp, rel=1e-12) == pytest.approx(float(v.mp[0]), rel=1e-12)
    # the fall time is the first sample with |x2| >= pi
    first = int(np.argmax(np.abs(np.asarray(tr.x[:, 1])) >= math.pi))
    assert float(tr.event_time) == pytest.approx(float(tr.t[first]))
    assert float(v.event_time[0]) == pytest.approx(float(tr.t[first]))
    assert float(tr.t[first]) <= float(tr.event_time) < float(tr.t[first + 1])  # the run ends at the fall


def test_a_run_that_blows_up_at_once_is_not_held(gains):
    x0 = [0.0, 0.3, 0.0, 1e5]  # issue #10: the first RK4 step blows up
    tr = ripjax.simulate(gains["C2"], x0)
    assert int(tr.verdict) == BLEW_UP and float(tr.event_time) == pytest.approx(1e-3)
    assert float(ripjax.max_pendulum_angle(gains["C2"], x0)) >= 2 * math.pi
    v = verdicts(gains["C2"], [x0])
    assert v.verdict[0] == BLEW_UP and not v.held[0] and not v.caught[0]
    huge = ripjax.place(*ripjax.linearize()[:2], [-1e2, -1.1e2, -1.2e2, -1.3e2])
    tr = ripjax.simulate(huge * 1e3, [0.0, 0.1, 0.0, 0.0])
    assert int(tr.verdict) == BLEW_UP


def test_held_runs_are_held_everywhere(gains):
    tr = ripjax.simulate(gains["C2"], [0.0, 0.3, 0.0, 0.0])
    assert int(tr.verdict) == HELD and np.isnan(float(tr.event_time))


def test_measures_of_c2(gains):
    m = measures(gains["C2"], n_validation=256, reach_resolution=0.05)
    from ripjax.search.problem import DEFAULT_REGION, sobol_states

    v = verdicts(gains["C2"], sobol_states(256, DEFAULT_REGION, seed=0))  # the validation states, one by one
    assert (m["held"], m["caught"]) == (float(v.held.mean()), float(v.caught.mean()))
    assert abs(m["caught"] - 0.501) < 0.08  # C2 catches 0.501 of 2^14 states of the box (README)
    # C2 holds what it catches, so held and caught are also told apart on C1, which holds more than it catches
    m1 = measures(gains["C1"], n_validation=256, reach_resolution=0.05)
    v1 = verdicts(gains["C1"], sobol_states(256, DEFAULT_REGION, seed=0))
    assert (m1["held"], m1["caught"]) == (float(v1.held.mean()), float(v1.caught.mean()))
    assert m1["held"] > m1["caught"]
    assert m["reach_x2_caught"] <= m["reach_x2_held"] <= m["reach_limit_x2"]
    assert m["reach_x1_held"] == pytest.approx(m["reach_limit_x1"])  # C2 holds every arm start up to pi
    assert format_reach(m["reach_x1_held"], m["reach_limit_x1"]).endswith("(the searched limit)")
    assert format_reach(0.85, m["reach_limit_x2"]) == "0.850"
    assert m["peak_u_V"]["p50"] <= m["peak_u_V"]["p90"] <= m["peak_u_V"]["max"]
    assert m["settling_time_s"]["max"] <= 5.0


def test_gains_in_python_control_shapes_and_bad_inputs(gains):
    K = np.asarray(gains["C2"])
    x0 = [0.0, 0.3, 0.0, 0.0]
    ref = float(ripjax.max_pendulum_angle(K, x0))
    assert float(ripjax.max_pendulum_angle(K[None, :], x0)) == ref
    assert float(ripjax.max_pendulum_angle(K[:, None], x0)) == ref
    with pytest.raises(InputError, match="K must be real"):
        ripjax.max_pendulum_angle(ripjax.C2, x0)  # poles passed where a gain belongs
    with pytest.raises(InputError, match="x0 must be real"):
        ripjax.max_pendulum_angle(K, np.array(x0) + 0j)
    with pytest.raises(InputError, match=r"x0 must have shape \(4,\)"):
        ripjax.simulate(K, [0.0, 0.3, 0.0])
    with pytest.raises(InputError, match="t_final"):
        ripjax.simulate(K, x0, t_final=True)
    with pytest.raises(InputError, match="over the limit"):
        ripjax.max_pendulum_angle(K, x0, t_final=1e6, dt=1e-3)
    with pytest.raises(InputError, match="K must have shape"):
        ripjax.simulate(jnp.zeros(5), x0)


def test_the_boundary_check_agrees_with_dop853_for_the_caught_criterion(gains):
    from ripjax.search.verify import verify_boundary

    r = verify_boundary(np.asarray(gains["C1"]), None, n=4, criterion="caught")
    assert r["criterion"] == "caught" and r["n"] == 4
    assert r["agree"] == 4, r["cases"]
