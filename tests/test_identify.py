"""ripjax identify, excite and simulate --log (issue 21): the log format, the open-loop model against scipy, the
fit's Jacobian against central differences, the round trip, the outputs and every bad input."""

import gzip
import json
import math

import numpy as np
import pytest
from conftest import numpy_dynamics, run_captured
from scipy.integrate import solve_ivp

from ripjax import PAPER_PARAMS, InputError, load_params
from ripjax.identify import (
    FitSettings,
    Log,
    combinations,
    excitation,
    load_tolerance,
    make_problem,
    normal_equations,
    read_log,
    residuals,
    simulate_open_loop,
    write_log,
)
from ripjax.params import params_to_toml

TRUE = PAPER_PARAMS
OFF = dict(Km=TRUE.Km * 1.1, Be=TRUE.Be * 1.2)  # the template: Km +10 %, Be +20 %


@pytest.fixture(scope="module")
def rt(tmp_path_factory):
    """The round trip: a rig log from `ripjax simulate --log` (C2, Table 1), fitted by `ripjax identify` from a
    template 10-20 % off."""
    d = tmp_path_factory.mktemp("identify")
    sim = run_captured(["simulate", "--poles", "C2", "--x0", "0,0.5,0,0", "--rig", "default", "--t-final", "1",
                        "--log", "--quiet", "--out", d / "sim"])
    assert sim.returncode == 0, sim.stderr
    (d / "template.toml").write_text(params_to_toml(TRUE.replace(**OFF)))
    fit = run_captured(["identify", d / "sim" / "log_C2.csv", "--params", d / "template.toml", "--fit", "Km,Be",
                        "--segment", "0.5", "--out", d / "fit"])
    return d, sim, fit


def test_a_log_written_reads_back_in_radians_counts_and_gzip(tmp_path):
    t = np.array([0.0, 0.001, 0.0025, 0.004])  # non-uniform times
    log = Log(t, np.array([0.5, -1.0, 2.0, 0.0]), np.array([0.0, 0.01, 0.02, 0.03]), np.array([3.1, 3.0, 2.9, 2.8]))
    for name in ("a.csv", "a.csv.gz"):
        write_log(tmp_path / name, log, ["two comment lines", "second"])
        back = read_log(tmp_path / name)
        for a, b in zip(back[:4], log[:4], strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-9)
    assert gzip.decompress((tmp_path / "a.csv.gz").read_bytes()).startswith(b"# two comment lines\n# second\nt,u,x1,x2")
    write_log(tmp_path / "c.csv", log, counts_per_rev=2048)
    assert (tmp_path / "c.csv").read_text().splitlines()[2] == "0.001,-1,3,978"  # round(0.01 * 2048 / 2 pi) = 3
    back = read_log(tmp_path / "c.csv", counts_per_rev=2048)
    np.testing.assert_allclose(back.x2, np.round(log.x2 * 2048 / (2 * np.pi)) * 2 * np.pi / 2048)
    (tmp_path / "o.csv").write_text("# order\nx2,t,x1,u\n3.1,0,0,1\n# mid comment\n3.0,0.1,0,2\n")
    o = read_log(tmp_path / "o.csv")
    assert o.u.tolist() == [1.0, 2.0] and o.x2.tolist() == [3.1, 3.0] and o.t.tolist() == [0.0, 0.1]


BAD_LOGS = {
    "missing": ("t,u,x1\n0,0,0\n", "line 1: missing column(s) x2"),
    "unknown": ("t,u,x1,x2,x3\n0,0,0,0,0\n", "line 1: unknown column 'x3'"),
    "no header": ("# only comments\n", "has no header line"),
    "non-numeric": ("t,u,x1,x2\n0,0,0,3\n0.001,abc,0,3\n", "line 3: u must be a number, got 'abc'"),
    "non-finite": ("t,u,x1,x2\n0,0,0,3\n0.001,0,nan,3\n", "line 3: x1 must be finite, got nan"),
    "inf": ("#c\nt,u,x1,x2\n0,0,0,3\n0.001,0,0,inf\n", "line 4: x2 must be finite, got inf"),
    "time": ("t,u,x1,x2\n0,0,0,3\n0.002,0,0,3\n0.002,0,0,3\n", "line 4: the time t must increase"),
    "fields": ("t,u,x1,x2\n0,0,0\n", "line 2: expected 4 values"),
    "one sample": ("t,u,x1,x2\n0,0,0,3\n", "at least 2 samples, got 1"),
}


@pytest.mark.parametrize("case", sorted(BAD_LOGS))
def test_bad_logs_are_one_line_naming_the_line(tmp_path, case):
    text, expected = BAD_LOGS[case]
    (tmp_path / "bad.csv").write_text(text)
    with pytest.raises(InputError) as err:
        read_log(tmp_path / "bad.csv")
    assert expected in str(err.value) and "\n" not in str(err.value)


def test_the_open_loop_response_matches_dop853_on_both_models():
    """RK4 held per sample (5 ms, non-uniform) against scipy's DOP853 on the NumPy transcriptions of both models."""
    rng = np.random.default_rng(3)
    t = np.cumsum(np.r_[0.0, rng.uniform(0.003, 0.005, 99)])
    u = 2.0 * np.sin(5 * t) + rng.normal(0, 0.5, t.size)
    x0 = np.array([0.1, np.pi - 0.8, 0.5, -1.0])
    for p in (TRUE, load_params("srv02-rotpen")):
        x = simulate_open_loop(p, t, u, x0)
        ref = [x0]
        for k in range(t.size - 1):
            s = solve_ivp(lambda _, y, uk=u[k], p=p: numpy_dynamics(y, uk, p), (t[k], t[k + 1]), ref[-1],
                          method="DOP853", rtol=1e-11, atol=1e-11)
            ref.append(s.y[:, -1])
        assert np.max(np.abs(x - np.array(ref))) < 2e-6, p.model


def test_the_fits_jacobian_equals_central_differences(rt):
    d, _, _ = rt
    log = read_log(d / "sim" / "log_C2.csv")
    problem = make_problem([log], TRUE.replace(**OFF), ["Km", "Be"], FitSettings(segment_s=0.5))
    rng = np.random.default_rng(0)
    z, X0 = rng.normal(0, 0.05, 2), problem.X0 + rng.normal(0, 1e-3, problem.X0.shape)
    cost, A, g = normal_equations(problem, z, X0)

    def r(v):
        ry, rc = residuals(problem, v[:2], v[2:].reshape(-1, 4))
        return np.concatenate([ry.ravel(), rc.ravel()])

    v0 = np.concatenate([z, X0.ravel()])
    J = np.zeros((r(v0).size, v0.size))
    for j in range(v0.size):
        h = 1e-6 * max(1.0, abs(v0[j]))
        e = np.zeros_like(v0)
        e[j] = h
        J[:, j] = (r(v0 + e) - r(v0 - e)) / (2 * h)
    r0 = r(v0)
    assert cost == pytest.approx(r0 @ r0, rel=1e-12)
    np.testing.assert_allclose(A, J.T @ J, rtol=1e-5, atol=1e-8 * np.abs(A).max())
    np.testing.assert_allclose(g, J.T @ r0, rtol=1e-5, atol=1e-8 * np.abs(g).max())


def test_identify_recovers_the_plant_and_writes_what_it_says(rt):
    d, _, fit = rt
    assert fit.returncode == 0, fit.stderr
    # simulate --log: the rig's encoder readings and held voltage at its samples, as the trajectory CSV has them
    log = read_log(d / "sim" / "log_C2.csv")
    rows = [r.split(",") for r in (d / "sim" / "trajectory_C2.csv").read_text().splitlines()]
    head = rows[0]
    rows = [r for r in rows[1:] if r[head.index("theta1_rad")]]  # the sample rows
    for col, got in (("theta1_rad", log.x1), ("theta2_rad", log.x2), ("u_V", log.u), ("t_s", log.t)):
        np.testing.assert_allclose(got, [float(r[head.index(col)]) for r in rows], rtol=1e-9, atol=1e-12)
    out = d / "fit"
    assert sorted(p.name for p in out.iterdir()) == ["fit.json", "fit.png", "params.toml", "run.json",
                                                     "tolerance.toml"]
    rec = json.loads((out / "fit.json").read_text())
    for k in ("Km", "Be"):
        e = rec["estimates"][k]
        true = getattr(TRUE, k)
        assert abs(e["estimate"] - true) / true < 0.01, (k, e)  # from 10-20 % off to within 1 %
        assert abs(e["estimate"] - true) <= 4 * e["se"], (k, e)  # the standard error covers the error
    fitted = load_params(out / "params.toml")  # loads back with --params
    assert fitted.Km == pytest.approx(rec["estimates"]["Km"]["estimate"], rel=1e-12)
    assert fitted.m == TRUE.m and fitted.Kf == TRUE.Kf  # fixed at the template
    assert set(rec["fixed"]) == {"m", "r", "L", "g", "Je", "Kf"}
    corr = np.array(rec["correlation"]["matrix"])
    assert corr.shape == (2, 2) and np.allclose(np.diag(corr), 1) and abs(corr[0, 1]) < 1
    assert rec["converged"] and rec["iterations"] >= 2 and rec["wall_s"] > 0
    assert 0.5e-3 < rec["residual_sigma_rad"] < 1.2e-3  # about the quantisation's q / sqrt(12) = 0.89 mrad
    assert rec["rms_per_log"][0]["samples"] == 1000
    tol = load_tolerance(out / "tolerance.toml")
    assert tol["m"] == 0 and tol["Kf"] == 0 and 0.005 <= tol["Km"] < 0.01  # 3 sigma, at least the floor
    assert tol["Km"] == pytest.approx(max(3 * rec["raw_se"]["Km"] / fitted.Km, 0.005))
    run = json.loads((out / "run.json").read_text())
    assert run["params"]["Km"] == fitted.Km and "fit.png" in run["files"]
    assert (out / "fit.png").read_bytes()[:4] == b"\x89PNG"


def test_combinations_and_the_scale_that_the_logs_cannot_see():
    """a, b, c, mgL of the issue's notation; scaling every torque constant leaves the response unchanged (why m
    is fixed)."""
    c = combinations(TRUE)
    assert c["a"] == pytest.approx(TRUE.m * TRUE.L * TRUE.r) and c["b"] == pytest.approx(4 / 3 * TRUE.m * TRUE.L**2)
    assert c["c"] == pytest.approx(TRUE.Je + TRUE.m * TRUE.r**2) and c["mgL"] == pytest.approx(TRUE.m * TRUE.g * TRUE.L)
    e = excitation(TRUE, t_chirp=1.0, t_pump=0.2, t_free=0.3)
    lam = 1.37
    scaled = TRUE.replace(m=TRUE.m * lam, Je=TRUE.Je * lam, Km=TRUE.Km * lam, Be=TRUE.Be * lam, Kf=TRUE.Kf * lam)
    x0 = [0.0, math.pi - 0.3, 0.0, 0.0]
    np.testing.assert_allclose(simulate_open_loop(scaled, e.t, e.u, x0), simulate_open_loop(TRUE, e.t, e.u, x0),
                               atol=1e-9)


def _identify(d, log_text, *extra, name="bad.csv"):
    (d / name).write_text(log_text)
    r = run_captured(["identify", d / name, "--out", d / "out", *extra])
    return r


def test_bad_input_on_the_command_line_is_one_line_exit_2_and_nothing_written(tmp_path, rt):
    d, _, _ = rt
    cases = [
        (BAD_LOGS["missing"][0], (), "missing column(s) x2"),
        (BAD_LOGS["non-numeric"][0], (), "line 3: u must be a number"),
        (BAD_LOGS["non-finite"][0], (), "line 3: x1 must be finite"),
        (BAD_LOGS["time"][0], (), "line 4: the time t must increase"),
        ("t,u,x1,x2\n0,0,0,3\n0.001,1,0,3\n0.002,1,0.1,3\n", (), "the pendulum angle x2 never changes"),
        ("t,u,x1,x2\n0,0,0,3\n0.001,1,0,3.01\n0.002,1,0.1,3\n", (), "fewer samples than parameters"),
        ("t,u,x1,x2\n0,0,0,3\n0.001,1,0,3.01\n", ("--fit", "Km,Jm"), "unknown fit key 'Jm'"),
        ("t,u,x1,x2\n0,0,0,3\n0.001,1,0,3.01\n", ("--fit", "g"), "g cannot be fitted"),
        ("t,u,x1,x2\n0,0,0,3\n0.001,1,0,3.01\n", ("--fit", "Bp"), "unknown fit key 'Bp' for the 'paper' model"),
    ]
    for text, extra, expected in cases:
        r = _identify(tmp_path, text, *extra)
        assert r.returncode == 2, (expected, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("ripjax identify: error: ") and expected in lines[0], r.stderr
        assert not (tmp_path / "out").exists()
    # a fit that does not converge (two iterations): said so, nothing kept
    r = run_captured(["identify", d / "sim" / "log_C2.csv", "--params", d / "template.toml", "--fit", "Km,Be",
                      "--segment", "0.5", "--max-iter", "2", "--out", tmp_path / "out"])
    assert r.returncode == 2 and "did not converge in 2 iterations" in r.stderr and len(r.stderr.splitlines()) == 1
    assert not (tmp_path / "out").exists() and not list(tmp_path.glob("out*"))


def test_excite_writes_the_sequence_and_a_synthetic_log_the_fit_reads(tmp_path):
    r = run_captured(["excite", "--params", "qube-servo-2", "--t-chirp", "0.4", "--t-pump", "0.1", "--t-free", "0.1",
                      "--out", tmp_path / "seq.csv"])
    assert r.returncode == 0, r.stderr
    lines = (tmp_path / "seq.csv").read_text().splitlines()
    assert lines[0].startswith("# ripjax excite") and "t,u" in lines and len([x for x in lines if x[0] != "#"]) == 601
    e = excitation(load_params("qube-servo-2"), t_chirp=0.4, t_pump=0.1, t_free=0.1)
    data = np.array([[float(v) for v in x.split(",")] for x in lines if x[0] != "#" and x != "t,u"])
    np.testing.assert_allclose(data[:, 1], e.u, rtol=1e-9, atol=1e-12)
    assert np.all(e.u[e.t >= 0.5] == 0)  # the free swing
    r = run_captured(["excite", "--out", tmp_path / "seq.csv"])
    assert r.returncode == 2 and "already exists" in r.stderr
    # the same sequence applied to another plant (what a rig does with the file)
    r = run_captured(["excite", "--sequence", tmp_path / "seq.csv", "--params", "srv02-rotpen", "--simulate",
                      "--out", tmp_path / "other.csv.gz"])
    assert r.returncode == 0, r.stderr
    assert gzip.decompress((tmp_path / "other.csv.gz").read_bytes()).startswith(b"# ripjax excite --simulate")
    other = read_log(tmp_path / "other.csv.gz")
    q = 2 * np.pi / 2048
    np.testing.assert_allclose(other.u, e.u, rtol=1e-9, atol=1e-12)
    x = simulate_open_loop(load_params("srv02-rotpen"), e.t, e.u, [0.0, np.pi, 0.0, 0.0])
    np.testing.assert_allclose(other.x2, np.round(x[:, 1] / q) * q, atol=1e-9)  # default rig: 2048 counts
    r = run_captured(["excite", "--sequence", tmp_path / "seq.csv", "--out", tmp_path / "x.csv"])
    assert r.returncode == 2 and "--sequence needs --simulate" in r.stderr and not (tmp_path / "x.csv").exists()


def test_optimize_takes_the_tolerance_only_with_the_rig(tmp_path):
    (tmp_path / "tol.toml").write_text("[tolerance]\ndefault = 0.0\nKm = 0.02\nBe = 0.3\n")
    assert load_tolerance(tmp_path / "tol.toml") == {"default": 0.0, "Be": 0.3, "Km": 0.02}
    r = run_captured(["optimize", "--tolerance", tmp_path / "tol.toml", "--out", tmp_path / "o.json"])
    assert r.returncode == 2 and "--tolerance needs --rig" in r.stderr
    (tmp_path / "bad.toml").write_text("[tolerance]\nKm = 1.5\n")
    r = run_captured(["optimize", "--rig", "default", "--tolerance", tmp_path / "bad.toml", "--out",
                      tmp_path / "o.json"])
    assert r.returncode == 2 and "tolerance.Km must be a fraction in [0, 1)" in r.stderr
    assert not (tmp_path / "o.json").exists()


def test_several_logs_are_cut_into_segments_that_never_join_across_logs():
    t1, t2 = np.arange(0, 2.5, 0.01), np.arange(0, 1.0, 0.005)  # two experiments, two sample rates
    logs = [Log(t, np.sin(t), 0.1 * t, np.pi - 0.2 * np.cos(3 * t), name=f"log{i}") for i, t in enumerate((t1, t2))]
    problem = make_problem(logs, TRUE, ["Km", "Be"], FitSettings(segment_s=1.0))
    # log 0: 250 samples in segments of 100 (the last 50 join as a whole half); log 1: 200 samples, one segment
    assert problem.seg_log.tolist() == [0, 0, 0, 1] and problem.seg_start.tolist() == [0, 100, 200, 0]
    assert problem.W.sum(axis=1).tolist() == [100, 100, 50, 200]
    assert problem.pairs.tolist() == [[0, 1], [1, 2]]  # continuity within a log only
    assert problem.H[0, 99] == pytest.approx(0.01) and problem.H[2, 49] == 0 and problem.H[3, 0] == pytest.approx(0.005)
    assert problem.n_unknowns == 2 + 4 * 4 and problem.n_residuals == 2 * 450


def test_the_fit_refuses_float32():
    import jax

    log = Log(np.arange(0, 1, 0.01), np.zeros(100), np.zeros(100), np.linspace(3.0, 3.1, 100))
    with jax.enable_x64(False), pytest.raises(InputError, match="the fit needs float64"):
        make_problem([log], TRUE)


def test_the_committed_worked_example_is_consistent():
    """examples/identify: the fitted plant loads, equals its fit.json, and is within 0.1 % of the true plant (which
    identify never read); the tolerance file loads."""
    from pathlib import Path

    d = Path(__file__).resolve().parent.parent / "examples" / "identify"
    rec = json.loads((d / "fit" / "fit.json").read_text())
    fitted, true = load_params(d / "fit" / "params.toml"), load_params(d / "true_plant.toml")
    assert fitted.Km == pytest.approx(rec["estimates"]["Km"]["estimate"], rel=1e-12)
    for k, v in combinations(fitted).items():
        t = combinations(true)[k]
        if t:
            assert abs(v - t) / t < 1e-3, k
    assert load_tolerance(d / "fit" / "tolerance.toml")["Km"] == 0.005
    assert read_log(d / "srv02_log.csv.gz", counts_per_rev=4096).n == 30000
