"""Issue 24: the defects a hostile tester found in round two, one group per item, each reproducing it.

Small on purpose (``--t-final 0.5``, a few points): the in-process CLI (``run_here``) everywhere except
where the process itself is the subject (the signal test, marked slow).
"""

import json
import math
import os
import signal
import time

import jax
import numpy as np
import pytest
from conftest import WIRING_T, run_here

import ripjax
import ripjax.cli.output as output
from ripjax.errors import InputError

# JAX's backend starts here, as it does when any library test runs first: otherwise, when this file runs first,
# its in-process CLI runs (an entry point: use_all_cpu_cores) give the rest of the session one device per core,
# and tests that compare batches of different sizes bit for bit (test_design) see 1-ulp differences
jax.devices()


def one_line(capsys, command, *words):
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"ripjax {command}: error: "), err
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def ripjax_output(folder, *extra):
    """A folder as a ripjax command leaves it (its run.json), plus ``extra`` files."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "run.json").write_text(json.dumps({"command": "ripjax sweep", "ripjax_version": "0"}))
    for name in extra:
        (folder / name).write_text("x")
    return folder


SIM = ["simulate", "--poles", "C2", "--t-final", WIRING_T, "--quiet"]  # the suite's wiring horizon (issue 18)


# ---------------------------------------------------------------- 1. --force never replaces home, cwd, the checkout
#                                                                      or a folder that is not a ripjax output

def test_1_force_refuses_a_folder_above_home(tmp_path, here, monkeypatch, capsys):
    homes = tmp_path / "x" / "homes"
    (homes / "u").mkdir(parents=True)
    (homes / "u" / "thesis.tex").write_text("years of work")
    monkeypatch.setenv("HOME", str(homes / "u"))
    monkeypatch.chdir(tmp_path / "x")
    for out in (homes, homes / "u"):
        assert run_here([*SIM, "--force", "--out", out]) == 2
        one_line(capsys, "simulate", "home folder or one above it")
    assert (homes / "u" / "thesis.tex").read_text() == "years of work"


def test_1_force_refuses_the_cwd_the_checkout_and_foreign_folders(tmp_path, here, monkeypatch, capsys):
    work = tmp_path / "work"
    repo = work / "repo"
    (repo / "ripjax").mkdir(parents=True)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.setattr(output, "_checkouts", lambda: [repo])
    monkeypatch.setenv("HOME", str(tmp_path / "nohome"))
    monkeypatch.chdir(elsewhere)
    for out, words in [(work, "the ripjax checkout"), (repo, "the ripjax checkout"),
                       (elsewhere, "the current folder")]:
        (elsewhere / "keep.txt").write_text("mine")
        assert run_here([*SIM, "--force", "--out", out]) == 2
        one_line(capsys, "simulate", words)
    # a folder of someone else's files, even one with a run.json that ripjax did not write
    foreign = tmp_path / "photos"
    foreign.mkdir()
    (foreign / "a.jpg").write_text("x")
    (foreign / "run.json").write_text('{"not": "ripjax"}')
    assert run_here([*SIM, "--force", "--out", foreign]) == 2
    one_line(capsys, "simulate", "not a ripjax output")
    assert sorted(p.name for p in foreign.iterdir()) == ["a.jpg", "run.json"]
    # a ripjax output is replaced; an empty folder is filled
    mine = ripjax_output(tmp_path / "s", "old.csv")
    assert run_here([*SIM, "--force", "--out", mine]) == 0
    assert "old.csv" not in {p.name for p in mine.iterdir()} and output.is_ripjax_output(mine)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert run_here([*SIM, "--out", empty]) == 0 and output.is_ripjax_output(empty)


def test_1_the_checkout_ripjax_runs_from_is_known():
    root = os.path.realpath(os.path.join(os.path.dirname(ripjax.__file__), ".."))
    if os.path.isfile(os.path.join(root, "pyproject.toml")):
        assert any(str(p) == root for p in output._checkouts())


# ---------------------------------------------------------------- 2. rig profiles bounded to what a rig can be;
#                                                                      non-finite measurements are "blew up"

@pytest.mark.parametrize("kwargs, words", [
    (dict(counts_per_rev=1e40), "counts_per_rev must be at most 2**40"),
    (dict(counts_per_rev=2**41), "counts_per_rev must be at most 2**40"),
    (dict(Ts=10.0), "Ts must be a sample period in [1e-06, 1] s"),
    (dict(Ts=1e-9), "Ts must be a sample period"),
    (dict(omega_c=1e9), "omega_c must be a cut-off in"),
    (dict(u_max=1e300), "u_max must be a voltage limit in"),
    (dict(tolerance=float("inf")), "tolerance must be a fraction in [0, 1)"),
])
def test_2_rig_profile_values_are_bounded(kwargs, words, tmp_path):
    from ripjax.rig import RigProfile, load_rig

    with pytest.raises(InputError, match=None) as e:
        RigProfile(**kwargs)
    assert words in str(e.value) and "\n" not in str(e.value)
    f = tmp_path / "r.toml"  # the file loader goes through the same validator
    (k, v), = kwargs.items()
    f.write_text(f"{k} = {v!r}\n".replace("inf", "inf").replace("'", ""))
    with pytest.raises(InputError) as e2:
        load_rig(f)
    assert words in str(e2.value) and "\n" not in str(e2.value)


def test_2_the_absurd_profile_is_refused_by_the_cli_before_any_work(here, capsys):
    (here / "r.toml").write_text("counts_per_rev = 1e40\n")
    assert run_here(["sweep", "--poles", "C2", "--rig", "r.toml", "--float32", "--points", "5", "--t-final", "0.5",
                     "--out", "s"]) == 2
    one_line(capsys, "sweep", "counts_per_rev must be at most 2**40")
    assert not (here / "s").exists()


def test_2_the_rig_loop_turns_non_finite_measurements_into_blew_up(gains):
    import jax
    import jax.numpy as jnp

    from ripjax.closed_loop import BLEW_UP, make_loop
    from ripjax.rig import DEFAULT_RIG, rig_rollout

    loop = make_loop(gains["C2"], u_max=DEFAULT_RIG.u_max)
    x0 = jnp.array([[0, 0.1, 0, 0.0], [0, 0, 0, 0]])
    for delay in (False, True):
        # one compiled rollout per delay (0.1 s); the encoder constants are its arguments (issue 18)
        run = jax.jit(jax.vmap(lambda x, rc, delay=delay: rig_rollout(loop, rc, x, 100, 1, delay), in_axes=(0, None)))
        for q in (0.0, math.nan):  # an encoder step that underflowed: every reading NaN
            rc = (jnp.asarray(DEFAULT_RIG.Ts), jnp.asarray(q), jnp.asarray(DEFAULT_RIG.a))
            out = run(x0, rc)
            assert np.all(np.asarray(out.verdict) == BLEW_UP)


# ---------------------------------------------------------------- 4. the rig profile loader: one line, no traceback

@pytest.mark.parametrize("text, words", [
    ("counts_per_rev = inf\n", "counts_per_rev must be a whole number >= 1, got inf"),
    ("counts_per_rev = nan\n", "counts_per_rev must be a whole number >= 1, got nan"),
    ("counts_per_rev = -inf\n", "counts_per_rev must be a whole number >= 1"),
    ("counts_per_rev = " + "9" * 5000 + "\n", "r.toml"),
    ("Ts = " + "1" * 5000 + "\n", "r.toml"),
    ("".join(f"k{i} = 1\n" for i in range(20000)), "and 19995 more"),
])
def test_4_rig_loader_is_one_line(text, words, here, capsys):
    from ripjax.rig import load_rig

    (here / "r.toml").write_text(text)
    with pytest.raises(InputError) as e:
        load_rig(here / "r.toml")
    assert words in str(e.value) and "\n" not in str(e.value) and len(str(e.value)) < 600
    assert run_here(["simulate", "--poles", "C2", "--rig", "r.toml", "--t-final", "0.1", "--out", "o"]) == 2
    assert len(one_line(capsys, "simulate", words)) < 700
    assert not (here / "o").exists()
    with pytest.raises(InputError) as e:  # the library's constructor: the same validator
        ripjax.rig.RigProfile(counts_per_rev=10**5000)
    assert "counts_per_rev must be at most 2**40" in str(e.value) and len(str(e.value)) < 200


# ---------------------------------------------------------------- 3. one pole-set validation: a near-real pole is real
#                                                                      in the CLI, the library and the designer

NEAR_REAL = "-1+1e-10j,-2,-3,-4"


def test_3_a_near_real_pole_is_real_everywhere(lin, here, capsys):
    from ripjax.design.engine import canonical_order, check_poles, parse_pole_text
    from ripjax.place import check_pole_set
    from ripjax.poles import parse_poles

    want = np.array([-1, -2, -3, -4], dtype=complex)
    lib = parse_poles(NEAR_REAL)
    assert np.array_equal(lib, want) and np.all(lib.imag == 0)
    assert np.array_equal(check_pole_set([-1 + 1e-10j, -2, -3, -4]), want)
    A, B, _, _ = lin
    np.testing.assert_array_equal(ripjax.place(A, B, [-1 + 1e-10j, -2, -3, -4]), ripjax.place(A, B, want))
    des = parse_pole_text(NEAR_REAL)  # the designer: HTTP 500 / "argmin of an empty sequence" before
    assert np.array_equal(np.sort_complex(des), np.sort_complex(want)) and np.all(des.imag == 0)
    assert np.array_equal(check_poles([-1 - 1e-10j, -2, -3, -4]), canonical_order(want))
    # pairs off by rounding are made exact conjugates; a real partner-less complex pole is still refused
    p = check_pole_set([-1 + 3j, -1 - (3 + 1e-12) * 1j, -2, -3])
    assert p[1] == np.conj(p[0])
    with pytest.raises(InputError, match="conjugate pairs"):
        check_pole_set([-1 + 1e-6j, -2, -3, -4])
    # the CLI: the same set, labelled as real poles
    assert run_here(["simulate", "--poles", NEAR_REAL, "--t-final", WIRING_T, "--quiet", "--out", "o"]) == 0
    rec = json.loads((here / "o" / "run.json").read_text())
    assert rec["controllers"][0]["poles"] == "-1.0,-2.0,-3.0,-4.0"


def _api(path, settings=None):
    """``GET path`` on the designer's JSON API, served in this process: ``(status, body text)``."""
    import asyncio

    import tornado.httpclient
    import tornado.web

    from ripjax.design.api import api_routes
    from ripjax.design.engine import DesignSettings, Engine, Worker

    engine = Engine(settings or DesignSettings(t_final=0.5, n_sobol=16))
    worker = Worker()

    class Registry:
        @staticmethod
        def count():
            return 0

    async def get():
        server = tornado.web.Application(api_routes(engine, worker, Registry())).listen(0, address="127.0.0.1")
        port = next(iter(server._sockets.values())).getsockname()[1]
        try:
            r = await tornado.httpclient.AsyncHTTPClient().fetch(f"http://127.0.0.1:{port}{path}", raise_error=False)
        finally:
            server.stop()
        return r.code, r.body.decode()

    try:
        return asyncio.run(get())
    finally:
        worker.stop()


def strict_loads(text):
    def refuse(name):
        raise ValueError(f"not strict JSON: {name}")
    return json.loads(text, parse_constant=refuse)


def test_3_the_designer_api_takes_the_near_real_set():
    code, body = _api("/api/response?poles=" + NEAR_REAL.replace("+", "%2B") + "&x0=0,0.1,0,0")
    assert code == 200, body
    assert strict_loads(body)["held"] is True


# ---------------------------------------------------------------- 10. the designer API answers strict JSON

def test_10_designer_api_is_strict_json(monkeypatch):
    from ripjax.design.engine import Engine

    real = Engine.response

    def as_in_float32(self, poles, x0):  # the designer runs float32: there this start's peak |u| is inf
        import dataclasses

        return dataclasses.replace(real(self, poles, x0), peak_u=math.inf)

    monkeypatch.setattr(Engine, "response", as_in_float32)
    code, body = _api("/api/response?poles=C2&x0=0,0.3,0,1e300")
    assert code == 200, body
    r = strict_loads(body)  # a browser's JSON.parse: no Infinity / NaN
    assert r["peak_abs_u"] is None and "peak_abs_u" in r["non_finite"]
    from ripjax.design.api import strict_json

    assert strict_loads(strict_json({"a": [1.0, math.nan], "b": {"c": -math.inf}, "d": np.float32(2)})) == {
        "a": [1.0, None], "b": {"c": None}, "d": 2.0, "non_finite": ["a[1]", "b.c"]}


# ---------------------------------------------------------------- 5. float32 on a small plant: linearise and place
#                                                                      in float64; say what is wrong

SMALL = "m = 1e-6\nr = 1e-6\nL = 1e-6\ng = 1e-6\nJe = 1e-6\nBe = 0.004\nKm = 0.1513\nKf = 0.0805\n"


def test_5_small_plant_is_linearised_in_float64_and_the_message_is_true(here, capsys):
    from ripjax.params import load_params
    from ripjax.place import plant_matrices

    (here / "small.toml").write_text(SMALL)
    small = load_params(here / "small.toml")
    A, B = plant_matrices(small)
    assert A.dtype == np.float64 and np.all(np.isfinite(A)) and np.all(np.isfinite(B))
    with pytest.raises(ripjax.errors.PlacementError, match="nearly uncontrollable"):
        ripjax.place(A, B, ripjax.C2)  # placeable in exact arithmetic, but not to 1e-6: said so
    K = ripjax.place(A, B, ripjax.C2, rtol=1e-5)
    assert np.all(np.isfinite(K))
    for extra in ([], ["--float32"]):
        assert run_here(["simulate", "--poles", "C2", "--params", "small.toml", "--t-final", "0.05", *extra,
                         "--out", "o"]) == 2
        line = one_line(capsys, "simulate", "nearly uncontrollable")
        assert "not controllable" not in line and "SVD" not in line
    assert not (here / "o").exists()
    for extra in (["--float32"], ["--rig", "default"]):  # the search: said before it starts ("K must be finite")
        assert run_here(["optimize", "--params", "small.toml", *extra, "--out", "o.json"]) == 2
        one_line(capsys, "optimize", "nearly uncontrollable")


# ---------------------------------------------------------------- 6. a start beyond float32's range: one line first

def test_6_x0_beyond_float32_is_one_line_before_any_work(here, capsys):
    for cmd in (["simulate"], ["animate"]):
        assert run_here([*cmd, "--poles", "C2", "--float32", "--x0", "1e39,0,0,0", "--t-final", "0.05",
                         "--out", "o"]) == 2
        one_line(capsys, cmd[0], "beyond float32's range")
    assert not (here / "o").exists()
    assert run_here(["sweep", "--poles", "C2", "--float32", "--axis", "x4", "--range", "-1e39", "1e39", "--out",
                     "o"]) == 2
    one_line(capsys, "sweep", "beyond float32's range")
    with pytest.raises(InputError, match="float32's range"):  # the library says so too
        ripjax._checks.states("x0", [1e39, 0, 0, 0], np.float32)


# ---------------------------------------------------------------- 8. a non-stabilising LQR gain is refused

def test_8_a_non_stabilising_lqr_gain_is_refused(here, capsys):
    spec = "lqr:Q=diag(0,0,0,0),R=1e-300"
    with pytest.raises(InputError, match="no stabilising solution"):
        ripjax.lqr(np.zeros((4, 4)), 1e-300)
    with pytest.raises(InputError, match="no stabilising solution"):
        ripjax.parse_poles(spec)
    assert run_here(["simulate", "--poles", spec, "--t-final", "0.05", "--out", "o"]) == 2
    one_line(capsys, "simulate", "no stabilising solution")
    assert not (here / "o").exists()
    K, poles = ripjax.lqr(np.zeros((4, 4)), 1.0)  # Q = 0 with a sane R: the stable mirror image, accepted
    assert np.all(poles.real < 0)


# ---------------------------------------------------------------- 9. SIGTERM during optimize exits 143, as elsewhere

@pytest.mark.parametrize("where, argv", [
    ("ripjax.search.hybrid.run_hybrid", []),
    ("ripjax.search.gradient.run_search", ["--method", "gradient"]),
    ("ripjax.search.baselines.run_baseline", ["--method", "cmaes"]),
    ("ripjax.search.robust.run_robust_gradient", ["--rig", "default", "--method", "gradient"]),
    ("ripjax.search.robust.run_robust_cmaes", ["--rig", "default", "--method", "cmaes"]),
], ids=["ideal", "ideal-gradient", "ideal-cmaes", "rig-gradient", "rig-cmaes"])
def test_9_sigterm_during_optimize_exits_143(where, argv, here, capsys, monkeypatch):
    """A real SIGTERM, delivered while the search runs (the search itself replaced by a wait for it)."""
    import importlib

    module, name = where.rsplit(".", 1)

    def searching(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(30)
        raise AssertionError("SIGTERM was not delivered")

    monkeypatch.setattr(importlib.import_module(module), name, searching)
    if "--rig" in argv:  # stop before the (slow) preparation of the rig search's plants and states
        import ripjax.search.robust as robust

        monkeypatch.setattr(robust, "run_robust_gradient" if "gradient" in argv else "run_robust_cmaes", searching)
    before = signal.getsignal(signal.SIGTERM)
    rc = run_here(["optimize", *argv, "--out", "o.json", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 143, err
    assert err.strip().splitlines()[-1].startswith("ripjax optimize: ")
    assert not (here / "o.json").exists() and signal.getsignal(signal.SIGTERM) is before


# ---------------------------------------------------------------- 11. the checkpoint reader: bounded, fields ranged

def _valid_checkpoint(n_steps=4):
    from ripjax.search.checkpoint import seal

    return seal({"step": 1, "wall_s": 1.0,
                 "history": [{"step": i, "wall_s": float(i), "train_hard": 0.5, "validation": None, "surrogate": 0.4}
                             for i in range(2)],
                 "best": {"step": 1, "train_hard": 0.5, "theta": [0.0, 0.1, 0.2, 0.3]},
                 "settings": {}, "state": {"theta": [0.0, 0.1, 0.2, 0.3],
                                           "opt_leaves": [1, [0.1, 0.0, 0.0, 0.0], [0.01, 0.0, 0.0, 0.0]]}})


@pytest.mark.parametrize("change, words", [
    (lambda d: d["state"].update(opt_leaves=[1e300, [0.0] * 4, [0.0] * 4]), "opt_leaves[0]"),
    (lambda d: d["state"].update(opt_leaves=[10**400, [0.0] * 4, [0.0] * 4]), "an integer of over 30 digits"),
    (lambda d: d["state"].update(opt_leaves=[1, [1e300] * 4, [0.0] * 4]), "opt_leaves[1]"),
    (lambda d: d["state"].update(opt_leaves=[99, [0.0] * 4, [0.0] * 4]), "step count) must be a whole number"),
    (lambda d: d["state"].update(opt_leaves=1e300), "opt_leaves (a list)"),
    (lambda d: d["state"].update(theta=[1e300, 0.0, 0.0, 0.0]), "state must hold theta"),
    (lambda d: d["best"].update(theta=[0.0, 0.0, 0.0, 1e39]), "best.theta"),
    (lambda d: d.update(wall_s=1e300), "wall_s must be a number of seconds"),
    (lambda d: d["history"][1].update(wall_s=1e300), "history record 1 has a wall_s"),
    (lambda d: d["history"][0].update(surrogate=1e300), "history record 0 has a surrogate"),
])
def test_11_every_checkpoint_field_is_ranged(change, words):
    from ripjax.search.checkpoint import seal, validate_checkpoint

    validate_checkpoint(_valid_checkpoint(), "c.ckpt.json", n_steps=4)  # the template itself passes
    bad = json.loads(json.dumps(_valid_checkpoint()))
    change(bad)
    with pytest.raises(InputError) as e:
        validate_checkpoint(seal({k: v for k, v in bad.items() if k != "checksum"}), "c.ckpt.json", n_steps=4)
    assert words in str(e.value) and "\n" not in str(e.value) and len(str(e.value)) < 400


def test_11_a_checkpoint_is_read_with_a_bound(here, capsys, monkeypatch):
    import ripjax.search.checkpoint as ck

    (here / "o.ckpt.json").symlink_to("/dev/zero")  # read without limit before: memory ran out
    with pytest.raises(InputError, match="not a regular file"):
        ck.read_checkpoint(here / "o.ckpt.json")
    assert run_here(["optimize", "--resume", "--out", "o.json", "--quiet"]) == 2
    one_line(capsys, "optimize", "not a regular file")
    big = here / "big.ckpt.json"
    big.write_text("[" + "0," * 600 + "0]")
    with monkeypatch.context() as m:
        m.setattr(ck, "MAX_CHECKPOINT_BYTES", 1000)
        with pytest.raises(InputError, match="larger than"):
            ck.read_checkpoint(big)
    (here / "deep.ckpt.json").write_text('{"settings": ' + "[" * 100000 + "]" * 100000 + "}")
    with pytest.raises(InputError, match="corrupt"):
        ck.read_checkpoint(here / "deep.ckpt.json")


# ---------------------------------------------------------------- 7. sample sizes checked against memory, before work

@pytest.mark.parametrize("argv, words", [
    (["measure", "--n-validation", "10000000000"], "--n-validation 10000000000 gives 10,000,000,000 closed-loop runs"),
    (["measure", "--rig", "default", "--plants", "1000000000"], "--plants 1000000000 x --n-validation"),
    (["optimize", "--n-train", "10000000000"], "--n-train 10000000000"),
    (["optimize", "--n-validation", "10000000000"], "--n-validation 10000000000"),
    (["optimize", "--rig", "default", "--n-train", "10000000000"], "--plants 48 x --n-train 10000000000"),
    (["optimize", "--rig", "default", "--validation-plants", "10000000000"], "--validation-plants 10000000000 x"),
    (["optimize", "--rig", "default", "--n-validation", "10000000000"], "x --n-validation 10000000000"),
])
def test_7_sample_sizes_are_capped_before_any_work(argv, words, here, capsys, monkeypatch):
    import ripjax.cli.controllers as controllers
    import ripjax.search.gradient as gradient
    import ripjax.search.robust as robust

    def no_work(*a, **k):
        raise AssertionError("work started before the sample size was checked")

    for mod, name in ((controllers, "gains"), (gradient, "run_search"), (robust, "run_robust_gradient"),
                      (robust, "run_robust_cmaes")):
        monkeypatch.setattr(mod, name, no_work)
    out = "o.json" if argv[0] == "optimize" else "o"
    assert run_here([*argv, "--out", out, "--quiet"]) == 2
    line = one_line(capsys, argv[0], words, "GiB of available memory holds at most")
    assert len(line) < 400
    assert not (here / out).exists()


# ---------------------------------------------------------------- decided: optimize --out through a symlink writes the
#                                                                      target (locked there); the link stays a link

def test_decided_optimize_out_through_a_symlink_keeps_the_link(here, monkeypatch):
    import ripjax.search.baselines as baselines

    seen = {}

    def tiny(method, settings, budget, **kw):
        seen["lock"] = sorted(p.name for p in (here / "store").iterdir())
        return {"poles": [[-5.0, 3.0], [-5.0, -3.0], [-5.0, 0.0], [-4.1, 0.0]], "K": [0.0] * 4, "u_max": None,
                "evals": 1, "train_hard": 0.5, "start_train_hard": 0.5, "measures": {}, "improved": False}

    monkeypatch.setattr(baselines, "run_baseline", tiny)
    (here / "store").mkdir()
    (here / "r.json").symlink_to(here / "store" / "result.json")
    rc = run_here(["optimize", "--method", "cmaes", "--out", "r.json", "--quiet"])
    assert (here / "r.json").is_symlink() and (here / "store" / "result.json").is_file(), rc
    assert seen["lock"] == ["result.json.lock"]  # the target is locked, beside it
    assert json.loads((here / "r.json").read_text())["complete"] is True


# ---------------------------------------------------------------- decided: sweep.csv and the summary tell "blew up"
#                                                                      from "fell" (a status column, counts of each)

def test_decided_sweep_tells_blew_up_from_fell(here, capsys):
    # from x4(0) = 1e150 the first step is not finite: blew up, not a fall; x2(0) = 2.5 falls
    assert run_here(["sweep", "--poles", "C2", "--axis", "x4", "--range", "-1e150", "1e150", "--points", "3",
                     "--t-final", "0.5", "--out", "s"]) == 0
    out = capsys.readouterr().out
    from conftest import rows

    table = rows(here / "s" / "sweep.csv")
    assert [r["C2_status"] for r in table] == ["blew_up", "held", "blew_up"]
    assert [r["C2_fell_at_s"] for r in table] == ["", "", ""]
    assert "0 fell, 2 blew up numerically" in out
    rec = json.loads((here / "s" / "run.json").read_text())["results"]["C2"]
    assert (rec["held_starts"], rec["fell_starts"], rec["blew_up_starts"]) == (1, 0, 2)
    assert run_here(["sweep", "--poles", "C2", "--axis", "x2", "--range", "-2.5", "2.5", "--points", "3",
                     "--t-final", "0.5", "--out", "f"]) == 0
    table = rows(here / "f" / "sweep.csv")
    assert [r["C2_status"] for r in table] == ["fell", "held", "fell"] and table[0]["C2_fell_at_s"] != ""
    assert "blew up" not in capsys.readouterr().out


# ---------------------------------------------------------------- decided: --lr 1e300 names --lr (not "K must be
#                                                                      finite"), and an error quotes at most 200 chars

def test_decided_lr_error_names_what_was_given(here, capsys):
    from ripjax.search.gradient import SearchSettings

    for argv in (["optimize"], ["optimize", "--rig", "default"]):
        assert run_here([*argv, "--lr", "1e300", "--out", "o.json"]) == 2
        line = one_line(capsys, "optimize", "--lr must be at most 100", "1e300")
        assert "K must be finite" not in line
    with pytest.raises(InputError, match="lr must be at most 100"):
        SearchSettings(lr=1e300)


def test_decided_error_messages_quote_at_most_200_characters(here, capsys):
    from ripjax.errors import quoted

    q = quoted("x" * 60000)
    assert q.endswith("... (60000 characters)") and len(q) < 240 and quoted("-1,-5") == "'-1,-5'"
    from ripjax.cli.options import first_line

    assert len(first_line(InputError("y" * 10**6))) < 1100  # the CLI's last guard on any message
    long_poles = "-1," * 20000 + "-2"
    assert run_here(["simulate", "--poles", long_poles, "--t-final", "0.05", "--out", "o"]) == 2
    line = one_line(capsys, "simulate", "(60002 characters)")
    assert len(line) < 600
    assert run_here(["simulate", "--x0", "1," * 30000, "--t-final", "0.05", "--out", "o"]) == 2
    assert len(one_line(capsys, "simulate", "characters)")) < 600
    (here / "r.toml").write_text("".join(f"key_{'k' * 50}_{i} = 1\n" for i in range(2000)))
    assert run_here(["simulate", "--rig", "r.toml", "--t-final", "0.05", "--out", "o"]) == 2
    assert len(one_line(capsys, "simulate", "and 1995 more")) < 700


@pytest.mark.parametrize("text, words", [
    ("m = " + "9" * 5000 + "\n", "cannot be read"),
    ("m = inf\n", "must be finite"),
])
def test_4_parameter_file_loader_is_one_line(text, words, here, capsys):
    base = ripjax.params.params_to_toml(ripjax.PAPER_PARAMS).splitlines()
    (here / "p.toml").write_text("\n".join(line for line in base if not line.startswith("m ")) + "\n" + text)
    with pytest.raises(InputError) as e:
        ripjax.load_params(here / "p.toml")
    assert words in str(e.value) and len(str(e.value)) < 400
    assert run_here(["simulate", "--params", "p.toml", "--t-final", "0.05", "--out", "o"]) == 2
    one_line(capsys, "simulate", words)
    with pytest.raises(InputError, match="over 3900 digits"):  # the library's Params: the same field check
        ripjax.PAPER_PARAMS.replace(m=10**5000)
    (here / "z.toml").symlink_to("/dev/zero")
    with pytest.raises(InputError, match="not a file"):
        ripjax.load_params(here / "z.toml")


def test_5_the_designer_says_why_a_small_plant_cannot_start(here):
    from ripjax.design import serve
    from ripjax.params import load_params

    (here / "small.toml").write_text(SMALL)
    said = []
    assert serve("C2", params=load_params(here / "small.toml"), open_browser=False, port=0, log=said.append) == 2
    assert len(said) == 1 and said[0].startswith("ripjax design: error: cannot place the poles")
    assert "nearly uncontrollable" in said[0]


def test_3_the_designer_page_takes_the_near_real_set_from_the_link_and_the_box(monkeypatch):
    """The ``?poles=`` link (a 500 page before) and the pole box (no message before), in one page (its maps and
    responses, computed by the engine as tested above, are not requested here)."""
    from types import SimpleNamespace

    from bokeh.document import Document

    from ripjax.design.app import DesignPage, Registry
    from ripjax.design.engine import DesignSettings, Engine, Worker

    for name in ("_request_map", "_request_traj", "_request_all"):
        monkeypatch.setattr(DesignPage, name, lambda self, *a, **k: None)
    doc = Document()
    link = SimpleNamespace(request=SimpleNamespace(arguments={"poles": [NEAR_REAL.encode()]}))
    doc._session_context = lambda: link
    worker = Worker()
    try:
        page = DesignPage(doc, Engine(DesignSettings(t_final=0.5, n_sobol=16)), worker, Registry(),
                          {"poles": ripjax.C2, "grid": 5})
        assert page._url_errors == [] and np.array_equal(np.sort(page.poles.real), [-4, -3, -2, -1])
        assert np.all(page.poles.imag == 0) and page.pole_input.value == "-1, -2, -3, -4"
        page._set_poles_from_text("-1-1e-10j,-2,-3,-5")
        assert page.pole_error.text == "" and np.array_equal(np.sort(page.poles.real), [-5, -3, -2, -1])
        page._set_poles_from_text("-1+1e-6j,-2,-3,-5")  # not near-real: a message, the set unchanged
        assert "conjugate pairs" in page.pole_error.text and np.array_equal(np.sort(page.poles.real), [-5, -3, -2, -1])
    finally:
        deadline = time.monotonic() + 120
        while (worker.pending() or worker.busy) and time.monotonic() < deadline:
            time.sleep(0.05)
        worker.stop()


@pytest.mark.slow
def test_9_a_real_optimize_process_exits_143_on_sigterm(tmp_path):
    """The process itself (``--rig``; the in-process test above covers all four searches): SIGTERM once the
    search is under way (its first progress line on stderr)."""
    argv = ["--rig", "default", "--method", "cmaes", "--evaluations", "400", "--plants", "2", "--n-train", "16",
            "--n-validation", "16", "--validation-plants", "2"]
    import subprocess
    import sys

    env = dict(os.environ, RIPJAX_CACHE_DIR="off", PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "ripjax.cli", "optimize", *argv, "--t-final", "0.5", "--float32",
                             "--progress", "--out", "o.json"], cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        seen = ""
        while time.monotonic() < deadline and proc.poll() is None:
            seen += proc.stderr.read(1)
            if "optimize" in seen and ("\r" in seen or "\n" in seen.split("optimize", 1)[1]):
                break
        time.sleep(0.3)  # into the search (compiling or stepping: either way the handler must give 143)
        proc.send_signal(signal.SIGTERM)
        rest = proc.communicate(timeout=120)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, seen + rest
    assert not (tmp_path / "o.json").exists()
