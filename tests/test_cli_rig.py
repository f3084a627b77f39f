"""``--rig FILE|default`` on simulate, sweep, measure, animate and optimize (issue #12): each subcommand end
to end on tiny problems, its outputs checked against the library (ripjax.rig), a rig file with its own
Ts, the explicit --u-max over the profile's, and bad input as one line with exit code 2 before any work.

Everything runs in this process (``main``), so the compiled rig kernels are shared between the tests."""

import json

import numpy as np
import pytest
from conftest import WIRING_T, rows, run_here
from PIL import Image

import ripjax
from ripjax.rig import DEFAULT_RIG, RigProfile, rig_trace, rig_verdicts
from ripjax.search.rig_measures import rig_measures
from ripjax.search.robust import rig_hard_caught  # noqa: F401  (the robust search must import)

T = WIRING_T  # the simulated horizon of most tests, 0.5 s (a whole number of 1 ms and 2 ms samples)
T_FALL = 2.0  # the robust measures' horizon (test_rig's T_FALL: the same compiled kernels)


def col(table, name):
    return np.array([float(r[name]) for r in table])


def test_simulate_rig_default(here, gains, capsys):
    starts = [[0.0, 0.3, 0.0, 0.0], [0.1, -0.2, 0.0, 0.5]]
    argv = ["simulate", "--poles", "C2", *[a for s in starts for a in ("--x0", ",".join(map(str, s)))], "--rig",
            "default", "--t-final", T, "--out", "sim"]
    assert run_here(argv) == 0
    out = here / "sim"
    names = {"trajectory_C2_x0-1.csv", "trajectory_C2_x0-2.csv", "response.png", "rig_response.png", "run.json",
             "params.toml"}
    assert {p.name for p in out.iterdir()} == names
    K = np.asarray(gains["C2"])
    tr = rig_trace(K, np.array(starts), t_final=T)
    v = rig_verdicts(K, np.array(starts), t_final=T)
    for k in range(2):
        table = rows(out / f"trajectory_C2_x0-{k + 1}.csv")
        assert list(table[0])[-5:] == ["theta1_rad", "theta2_rad", "v1_rad_per_s", "v2_rad_per_s", "u_command_V"]
        assert len(table) == 501
        x = np.column_stack([col(table, c) for c in ("x1_rad", "x2_rad", "x3_rad_per_s", "x4_rad_per_s")])
        np.testing.assert_allclose(x, tr.x[k], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(col(table, "u_V"), tr.u_t[k], rtol=1e-10, atol=1e-12)
        theta = np.column_stack([col(table[:-1], "theta1_rad"), col(table[:-1], "theta2_rad")])
        np.testing.assert_allclose(theta, DEFAULT_RIG.q * np.round(x[:-1, :2] / DEFAULT_RIG.q), rtol=0, atol=1e-11)
        np.testing.assert_allclose(col(table[:-1], "v2_rad_per_s"), tr.v[k, :, 1], rtol=1e-10, atol=1e-12)
        assert table[-1]["theta1_rad"] == ""  # t = t_final is no sample
        assert {r["status"] for r in table} == {"held"} and bool(v.held[k])
    rec = json.loads((out / "run.json").read_text())
    assert rec["settings"]["rig"] == DEFAULT_RIG.to_dict() and rec["settings"]["u_max"] == 10.0
    r1 = rec["results"]["trajectory_C2_x0-2.csv"]
    assert r1["MP_rad"] == pytest.approx(float(v.mp[1]), abs=1e-12) and r1["caught"] == bool(v.caught[1])
    assert r1["peak_abs_u_V"] == pytest.approx(float(v.peak_u[1]), abs=1e-12)
    ideal = ripjax.metrics.verdicts(K, np.array(starts), t_final=T, u_max=10.0)
    assert np.abs(tr.x[:, -1] - ideal.x_final).max() > 1e-4  # the rig, not the ideal loop
    text = capsys.readouterr().out
    assert "C2 from [0.0, 0.3, 0.0, 0.0] on the rig: MP = 0.3000 rad" in text
    w, h = Image.open(out / "rig_response.png").size
    assert w > 1000 and h > 2000  # two blocks of five rows


def test_simulate_rig_file_with_its_own_ts_and_u_max_over_the_profile(here, gains):
    (here / "rig.toml").write_text("Ts = 0.002\ncounts_per_rev = 1024\nomega_c = 30.0\nu_max = 10.0\n")
    argv = ["simulate", "--poles", "C2", "--x0", "0,0.6,0,0", "--rig", "rig.toml", "--u-max", "1.5",
            "--t-final", T, "--out", "sim", "--quiet"]
    assert run_here(argv) == 0
    R = RigProfile(Ts=0.002, counts_per_rev=1024, omega_c=30.0, u_max=1.5)
    rec = json.loads((here / "sim" / "run.json").read_text())
    assert rec["settings"]["rig"] == R.to_dict()
    table = rows(here / "sim" / "trajectory_C2.csv")
    u = col(table, "u_V")
    assert np.abs(u).max() == pytest.approx(1.5)  # the explicit --u-max, not the file's 10 V
    assert [r["theta2_rad"] != "" for r in table[:6]] == [True, False] * 3  # samples every 2 ms = 2 steps
    tr = rig_trace(np.asarray(gains["C2"]), [0, 0.6, 0, 0], rig=R, t_final=T)
    np.testing.assert_allclose(col(table, "x2_rad"), tr.x[:, 1], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(u, tr.u_t, rtol=1e-10, atol=1e-12)


def test_sweep_rig_verdicts(here, gains, capsys):
    argv = ["sweep", "--poles", "C2", "--axis", "x1", "--range", "-1", "1", "--points", "5", "--rig", "default",
            "--t-final", T, "--out", "sw"]
    assert run_here(argv) == 0
    table = rows(here / "sw" / "sweep.csv")
    assert list(table[0]) == ["x1_rad", "MP_C2_rad", "C2_fell", "C2_caught", "C2_fell_at_s", "C2_status"]
    x0 = np.zeros((5, 4))
    x0[:, 0] = np.linspace(-1, 1, 5)
    v = rig_verdicts(np.asarray(gains["C2"]), x0, t_final=T)
    np.testing.assert_allclose(col(table, "MP_C2_rad"), v.mp, atol=1e-6)
    assert [int(r["C2_fell"]) for r in table] == (~v.held).astype(int).tolist()
    assert [int(r["C2_caught"]) for r in table] == v.caught.astype(int).tolist()
    ideal = ripjax.metrics.verdicts(np.asarray(gains["C2"]), x0, t_final=T, u_max=10.0)
    assert np.abs(ideal.mp - v.mp).max() > 1e-4
    assert "C2 on the rig: held 5/5 starts" in capsys.readouterr().out


def test_measure_rig_equals_rig_measures(here, gains, capsys):
    argv = ["measure", "--poles", "C2", "--rig", "default", "--plants", "2", "--plant-seed", "3",
            "--n-validation", "16", "--t-final", T_FALL, "--out", "m"]
    assert run_here(argv) == 0
    data = json.loads((here / "m" / "measures.json").read_text())["C2"]
    ref = rig_measures(np.asarray(gains["C2"]), DEFAULT_RIG, M=2, seed=3, n_states=16, t_final=T_FALL)
    for key in ("caught_mean", "caught_worst", "caught_q10", "caught_nominal_rig", "caught_ideal", "held_ideal",
                "caught_per_plant", "M", "seed", "n_states"):
        assert data[key] == ref[key], key
    assert ref["held_ideal"] > 0 and max(ref["caught_per_plant"]) > 0  # the numbers compared are not all 0
    table = rows(here / "m" / "measures.csv")
    assert float(table[0]["caught_mean"]) == pytest.approx(ref["caught_mean"], abs=1e-6)
    assert table[0]["plants"] == "2" and table[0]["plant_seed"] == "3"
    settings = json.loads((here / "m" / "run.json").read_text())["settings"]
    assert (settings["plants"], settings["plant_seed"], settings["rig"]) == (2, 3, DEFAULT_RIG.to_dict())
    assert "worst plant" in capsys.readouterr().out


def test_animate_rig(here, gains):
    argv = ["animate", "--x0", "0,0.7,0,0", "--poles", "C2", "--rig", "default", "--t-final", T, "--fps", "5",
            "--dpi", "40", "--out", "an", "--quiet"]
    assert run_here(argv) == 0
    assert Image.open(here / "an" / "animation.gif").n_frames == 3
    rec = json.loads((here / "an" / "run.json").read_text())
    v = rig_verdicts(np.asarray(gains["C2"]), [0, 0.7, 0, 0], t_final=T)
    assert rec["results"]["C2"]["MP_rad"] == pytest.approx(float(v.mp), abs=1e-12)
    assert rec["settings"]["rig"] == DEFAULT_RIG.to_dict()


def test_optimize_rig_writes_a_result_the_other_commands_read(here, capsys):
    # the shapes of test_measure_rig_equals_rig_measures (16 states x 2 plants, 2 s), so the kernels are shared
    argv = ["optimize", "--rig", "default", "--method", "cmaes", "--evaluations", "9", "--plants", "2",
            "--n-train", "16",
            "--n-validation", "16", "--validation-plants", "2", "--t-final", T_FALL, "--out", "o.json"]
    assert run_here(argv) == 0
    res = json.loads((here / "o.json").read_text())
    assert res["rig"] == DEFAULT_RIG.to_dict() and res["u_max"] == 10.0 and res["complete"] is True
    assert res["training"]["plant_seed"] == 100 and res["training"]["plants"] == 2
    poles = np.array([complex(a, b) for a, b in res["poles"]])
    A, B, _, _ = ripjax.linearize()
    np.testing.assert_allclose(res["K"], ripjax.place(A, B, poles), rtol=1e-6)
    ref = rig_measures(np.asarray(res["K"]), DEFAULT_RIG, M=2, seed=0, n_states=16, t_final=T_FALL)
    m = res["robust_measures"]
    assert {k: m[k] for k in ref} == ref
    assert "use it with --poles optimized --optimized o.json" in capsys.readouterr().out
    # the same --out again is refused; the result drives the other subcommands
    assert run_here(argv) == 2
    assert "already exists" in capsys.readouterr().err
    assert run_here(["simulate", "--poles", "optimized", "--optimized", "o.json", "--rig", "default", "--t-final", T,
                     "--x0", "0,0.3,0,0", "--x0", "0.1,-0.2,0,0.5", "--out", "sim", "--quiet"]) == 0
    rec = json.loads((here / "sim" / "run.json").read_text())
    np.testing.assert_allclose(rec["controllers"][0]["K"], res["K"], rtol=1e-6)
    assert "warning" not in capsys.readouterr().err  # optimised for 10 V, run with the rig's 10 V


BAD = [
    (["simulate", "--rig", "{tmp}/unknown.toml"], "unknown key(s) 'sample_rate'"),
    (["simulate", "--rig", "{tmp}/none.toml"], "none.toml not found"),
    (["simulate", "--rig", "{tmp}/odd_ts.toml"], "Ts = 0.0015 s must be a whole multiple of --dt 0.001 s"),
    (["sweep", "--rig", "{tmp}/ts2.toml", "--t-final", "0.501"], "--t-final 0.501 s must be a whole number of rig "
                                                                  "samples Ts = 0.002 s"),
    (["animate", "--rig", "{tmp}/counts.toml"], "counts_per_rev must be a whole number >= 1, got 1.5"),
    (["simulate", "--rig", "{tmp}/tol.toml"], "tolerance must be a fraction in [0, 1), got 1.0"),
    (["measure", "--rig", "default", "--plants", "0"], "--plants must be >= 1, got 0"),
    (["measure", "--rig", "default", "--plants", "two"], "--plants must be a whole number, got 'two'"),
    (["measure", "--plants", "4"], "--plants needs --rig"),
    (["measure", "--rig", "default", "--arm-limit", "3"], "--arm-limit does not apply with --rig"),
    (["optimize", "--plants", "5"], "--plants needs --rig"),
    (["optimize", "--rig", "default", "--resume"], "--resume does not apply with --rig"),
    (["optimize", "--rig", "default", "--steps", "5"], "--steps is the budget of --method gradient"),
    (["optimize", "--rig", "default", "--params", "{tmp}/unknown.toml"], "unknown key(s) 'Ts'"),  # --params is read
    (["optimize", "--rig", "default", "--plant-seed", "0"], "--plant-seed 0 is the seed of the held-out plants"),
    (["optimize", "--rig", "default", "--init", "random"], "--init random does not apply with --rig"),
    (["optimize", "--rig", "{tmp}/odd_ts.toml"], "must be a whole multiple of --dt"),
]


@pytest.mark.parametrize("args, message", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_rig_input_is_one_line_exit_2_and_writes_nothing(here, capsys, args, message):
    (here / "unknown.toml").write_text("Ts = 0.001\nsample_rate = 5\n")
    (here / "odd_ts.toml").write_text("Ts = 0.0015\n")
    (here / "ts2.toml").write_text("Ts = 0.002\n")
    (here / "counts.toml").write_text("counts_per_rev = 1.5\n")
    (here / "tol.toml").write_text("tolerance = 1.0\n")
    before = sorted(here.iterdir())
    out = "o.json" if args[0] == "optimize" else "out"
    assert run_here([*[a.format(tmp=here) for a in args], "--out", out]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"ripjax {args[0]}: error: ") and message in lines[0], lines
    assert sorted(here.iterdir()) == before
