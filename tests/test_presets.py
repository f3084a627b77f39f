"""Presets (the rigs people own), their rig profiles, per-parameter tolerances and the full model on the CLI."""

import json

import numpy as np
import pytest
from conftest import run_here

import ripjax
from ripjax import PAPER_PARAMS
from ripjax.errors import InputError
from ripjax.params import PRESETS_DIR, load_params, preset_names
from ripjax.rig import DEFAULT_RIG, RigProfile, load_rig, rig_names, sample_plants
from ripjax.search.rig_measures import rig_measures

# the published constants, as the data sheets give them (docs/furuta.md), lumped here independently of the files
SRV02 = dict(Rm=2.6, kt=7.68e-3, km=7.68e-3, Kg=70.0, eta_g=0.90, eta_m=0.69)
ROTPEN = dict(mp=0.127, lp=0.156, Lr=0.216, Ja=2.0e-3, Br=2.4e-3, Bp=2.4e-3)
QUBE = dict(Rm=8.4, kt=0.042, km=0.042, Jm=4.0e-6, Jh=0.6e-6, mr=0.095, Lr=0.085, mp=0.024, Lp=0.129,
            Dr=0.00027, Dp=0.00005)


def test_presets_are_the_published_values_lumped():
    assert preset_names() == ["qube-servo-2", "srv02-rotpen"] and rig_names() == preset_names()
    s, r = SRV02, ROTPEN
    p = load_params("srv02-rotpen")
    assert p.model == "furuta" and p.Kf == 0.0
    assert p.Km == pytest.approx(s["eta_g"] * s["eta_m"] * s["kt"] * s["Kg"] / s["Rm"], rel=1e-3)
    back_emf = s["eta_g"] * s["eta_m"] * s["kt"] * s["km"] * s["Kg"] ** 2 / s["Rm"]
    assert p.Be == pytest.approx(r["Br"] + back_emf, rel=1e-3)
    assert (p.m, p.L, p.r, p.Je, p.Bp) == (r["mp"], r["lp"], r["Lr"], r["Ja"], r["Bp"])
    q = QUBE
    p = load_params("qube-servo-2")
    assert p.Km == pytest.approx(q["kt"] / q["Rm"]) and p.Be == pytest.approx(q["Dr"] + q["kt"] * q["km"] / q["Rm"])
    assert p.Je == pytest.approx(q["mr"] * q["Lr"] ** 2 / 3 + q["Jm"] + q["Jh"], rel=1e-3)
    assert (p.m, p.L, p.r, p.Bp) == (q["mp"], q["Lp"] / 2, q["Lr"], q["Dp"])
    for name in preset_names():  # every value in the file has its source or reason on its line
        for line in (PRESETS_DIR / f"{name}.toml").read_text().splitlines():
            if "=" in line and not line.startswith("#") and not line.startswith("model"):
                assert "#" in line, line


def test_table_1_is_the_paper_srv02_and_kf_is_back_emf():
    # Table 1's Kf / Km is the gear ratio times the back-EMF constant of the SRV02 in high gear (docs/reproduction.md)
    assert PAPER_PARAMS.Kf / PAPER_PARAMS.Km == pytest.approx(SRV02["Kg"] * SRV02["km"], rel=0.011)


def test_rig_profiles_of_the_presets():
    srv, qube = load_rig("srv02-rotpen"), load_rig("qube-servo-2")
    assert (srv.Ts, srv.counts_per_rev, srv.u_max) == (0.001, 4096, 10.0)
    assert (qube.Ts, qube.counts_per_rev, qube.u_max) == (0.002, 2048, 10.0)
    assert srv.tolerance == 0.1 and srv.tolerance_of("Bp") == 0.9 and srv.tolerance_of("m") == 0.1
    with pytest.raises(InputError, match="unknown rig profile 'qube'; known: default, qube-servo-2, srv02-rotpen"):
        load_rig("qube")
    with pytest.raises(InputError, match="unknown preset or parameter file 'srv02'; known presets: qube-servo-2, "
                                         "srv02-rotpen"):
        load_params("srv02")


def test_per_parameter_tolerances_in_sample_plants():
    nominal = load_params("srv02-rotpen")
    plants = sample_plants(400, {"default": 0.1, "Bp": 0.9, "Be": 0.5}, seed=3, nominal=nominal)
    ratio = {k: np.asarray(getattr(plants, k)) / getattr(nominal, k) for k in ("m", "Be", "Bp", "Km")}
    for k, tol in (("m", 0.1), ("Be", 0.5), ("Bp", 0.9), ("Km", 0.1)):
        assert ratio[k].min() >= 1 - tol and ratio[k].max() <= 1 + tol
        assert ratio[k].min() < 1 - 0.8 * tol and ratio[k].max() > 1 + 0.8 * tol  # the whole range is used
    assert np.all(np.asarray(plants.g) == 9.81) and plants.model == "furuta"
    # under the paper's model and one tolerance the draws are those of before (one (M, 7) uniform array)
    old = np.random.default_rng(5).uniform(0.9, 1.1, size=(6, 7))
    p = sample_plants(6, 0.1, seed=5)
    np.testing.assert_array_equal(np.asarray(p.Kf), PAPER_PARAMS.Kf * old[:, 6])
    np.testing.assert_array_equal(np.asarray(p.m), PAPER_PARAMS.m * old[:, 0])


@pytest.mark.parametrize("tolerance, match", [
    ({"Be": 1.0}, r"tolerance.Be must be a fraction in \[0, 1\), got 1.0"),
    ({"Be": -0.1}, r"tolerance.Be must be a fraction in \[0, 1\)"),
    ({"Jp": 0.2}, "unknown parameter.*'Jp'"),
    ({"g": 0.2}, "unknown parameter.*'g'"),
])
def test_bad_tolerances_are_one_line(tolerance, match):
    with pytest.raises(InputError, match=match) as err:
        RigProfile(tolerance=tolerance)
    assert "\n" not in str(err.value)


def test_a_full_model_tolerance_on_a_paper_plant_is_refused():
    with pytest.raises(InputError, match="'Bp': not a parameter of the 'paper' model"):
        sample_plants(2, {"Bp": 0.5}, nominal=PAPER_PARAMS)


def test_bad_rig_file_tolerance_table(tmp_path):
    f = tmp_path / "rig.toml"
    f.write_text("Ts = 0.001\n[tolerance]\ndefault = 0.1\nBx = 0.5\n")
    with pytest.raises(InputError, match="unknown parameter.*'Bx'") as err:
        load_rig(f)
    assert str(f) in str(err.value)
    f.write_text("[tolerance]\ndefault = 0.2\nBe = 0.6\n")
    r = load_rig(f)
    assert r.tolerance == 0.2 and r.tolerance_of("Be") == 0.6 and r.to_dict()["tolerance"] == {"default": 0.2,
                                                                                                   "Be": 0.6}


def test_simulate_a_preset_on_its_rig(here):
    argv = ["simulate", "--poles", "C2", "--x0", "0,0.2,0,0", "--params", "srv02-rotpen", "--rig", "srv02-rotpen",
            "--t-final", "0.5", "--out", "sim", "--quiet"]
    assert run_here(argv) == 0
    rec = json.loads((here / "sim" / "run.json").read_text())
    assert rec["params"]["model"] == "furuta" and rec["params"]["Be"] == 0.07143
    p = load_params("srv02-rotpen")
    A, B, _, _ = ripjax.linearize(p)
    np.testing.assert_allclose(rec["controllers"][0]["K"], ripjax.place(A, B, ripjax.C2), rtol=1e-6)


def test_optimize_rig_designs_around_the_given_plant(here, tmp_path):
    f = tmp_path / "full.toml"
    f.write_text('model = "furuta"\n' + "\n".join(f"{k} = {v}" for k, v in PAPER_PARAMS.to_dict().items()) + "\n")
    argv = ["optimize", "--rig", "default", "--params", str(f), "--method", "cmaes", "--evaluations", "1",
            "--plants", "2", "--n-train", "16", "--n-validation", "16", "--validation-plants", "2", "--t-final", "2",
            "--out", "o.json", "--quiet"]
    assert run_here(argv) == 0
    res = json.loads((here / "o.json").read_text())
    assert res["params"]["model"] == "furuta"
    full = load_params(f)
    ref = rig_measures(np.asarray(res["K"]), DEFAULT_RIG, M=2, seed=0, n_states=16, t_final=2.0, params=full)
    paper = rig_measures(np.asarray(res["K"]), DEFAULT_RIG, M=2, seed=0, n_states=16, t_final=2.0)
    m = res["robust_measures"]
    assert m["caught_per_plant"] == ref["caught_per_plant"]  # the held-out plants are drawn around the full model
    assert ref["caught_per_plant"] != paper["caught_per_plant"] or ref["caught_ideal"] != paper["caught_ideal"]


@pytest.mark.parametrize("args, message", [
    (["simulate", "--params", "srv-02"], "unknown preset or parameter file 'srv-02'; known presets: qube-servo-2, "
                                         "srv02-rotpen"),
    (["simulate", "--rig", "qube2"], "unknown rig profile 'qube2'; known: default, qube-servo-2, srv02-rotpen"),
    (["sweep", "--params", "{tmp}/paper_bp.toml"], "'Bp' belong to the full model"),
    (["measure", "--params", "{tmp}/lagrange.toml"], "unknown model 'lagrange'"),
    (["simulate", "--rig", "{tmp}/tol.toml"], "tolerance.Bp must be a fraction in [0, 1), got 1.2"),
])
def test_bad_full_model_input_is_one_line_exit_2_and_writes_nothing(here, capsys, args, message):
    table = "\n".join(f"{k} = {v}" for k, v in PAPER_PARAMS.to_dict().items()) + "\n"
    (here / "paper_bp.toml").write_text(table + "Bp = 0.001\n")
    (here / "lagrange.toml").write_text('model = "lagrange"\n' + table)
    (here / "tol.toml").write_text("[tolerance]\nBp = 1.2\n")
    argv = [a.replace("{tmp}", str(here)) for a in args] + ["--out", "out"]
    assert run_here(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (here / "out").exists()


def test_the_gradient_search_runs_on_the_full_model(here, tmp_path):
    f = tmp_path / "full.toml"
    f.write_text('model = "furuta"\n' + "\n".join(f"{k} = {v}" for k, v in PAPER_PARAMS.to_dict().items()) + "\n")
    argv = ["optimize", "--params", str(f), "--steps", "2", "--n-train", "16", "--n-validation", "16",
            "--t-final", "0.5", "--u-max", "10", "--out", "g.json", "--quiet"]  # the rig's 10 V: the verdicts
    # kernel (full model, 16 rows, clipped) of the rig optimize above and the designer below
    assert run_here(argv) == 0
    res = json.loads((here / "g.json").read_text())
    assert res["settings"]["params"]["model"] == "furuta"
    sur = [h["surrogate"] for h in res["history"] if h.get("surrogate") is not None]
    assert sur and all(np.isfinite(sur))
    assert res["history"][1]["poles"] != res["history"][0]["poles"]  # a finite, non-zero gradient moved them


def test_the_designer_runs_on_a_preset():
    """The designer's engine on the QUBE-Servo 2 preset (the full model): its response and verdicts are the
    library's on that plant, with K placed on that plant's linearisation.  Over 2 s with the rigs' 10 V (the
    second start falls, the first settles; the verdicts kernel of the full-model optimizes above: 16 rows,
    clipped)."""
    from ripjax.design.engine import DesignSettings, Engine

    plant = ripjax.load_params("qube-servo-2")
    engine = Engine(DesignSettings(n_sobol=16, params=plant, t_final=2.0, u_max=10.0))
    A, B, _, _ = ripjax.linearize(plant)
    np.testing.assert_allclose(engine.gain(ripjax.C2), ripjax.place(A, B, ripjax.C2), rtol=1e-9)
    X = [[0.0, 0.2, 0.0, 0.0], [0.0, 1.2, 0.0, 0.0]]
    v = ripjax.metrics.verdicts(engine.gain(ripjax.C2), X, params=plant, t_final=2.0, u_max=10.0)
    got = [engine.response(ripjax.C2, x) for x in X]
    assert [r.held for r in got] == v.held.tolist() == [True, False]
    assert [r.caught for r in got] == v.caught.tolist() == [True, False]
    # and the 10 V is the one applied: the falling start's input sits on the clip, never past it
    assert np.abs(got[1].u).max() == pytest.approx(10.0, abs=1e-12) and got[1].peak_u == pytest.approx(10.0)
