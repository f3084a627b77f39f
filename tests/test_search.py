"""The optimiser: determinism, checkpoint + resume, bad input (library and CLI), baselines."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import run_captured, wait_for_pause

from ripjax.cli.optimize import parse_u_max
from ripjax.search.baselines import run_baseline
from ripjax.search.checkpoint import read_checkpoint, write_json_atomic
from ripjax.search.gradient import SearchSettings, checkpoint_path, run_search
from ripjax.search.space import DesignBox

TINY = dict(n_train=16, n_validation=16, eval_every=2, t_final=0.5, steps=4, lr=0.1)
"""The suite's one tiny search (test_checkpoint, test_budgets and the Ctrl-C test below use the same
settings): 16 training and 16 validation states are one padded batch (one compiled verdict program), and
every test of the same settings reuses the compiled gradient (issue 18)."""


def _run(tmp_path, name, **kw):
    s = SearchSettings(**{**TINY, **kw})
    return run_search(s, tmp_path / name, progress=False, final_measures=False)


def test_deterministic_and_resume_equals_uninterrupted(tmp_path):
    full = _run(tmp_path, "full.json")
    again = _run(tmp_path, "again.json")
    assert full["theta"] == again["theta"] and full["history"][-1]["poles"] == again["history"][-1]["poles"]
    s = SearchSettings(**TINY)
    part = run_search(s, tmp_path / "part.json", progress=False, final_measures=False, stop_after=2)
    assert part["complete"] is False and part["steps"] == 2
    ckpt = read_checkpoint(checkpoint_path(tmp_path / "part.json"))
    assert ckpt["step"] == 2
    rest = run_search(s, tmp_path / "part.json", resume=True, progress=False, final_measures=False)
    assert rest["steps"] == 4 and rest["complete"]
    assert [h["poles"] for h in rest["history"]] == [h["poles"] for h in full["history"]]
    assert rest["theta"] == full["theta"]
    saved = json.loads((tmp_path / "part.json").read_text())
    assert saved["steps"] == 4 and len(saved["poles"]) == 4 and len(saved["K"]) == 4


def test_refuses_checkpoint_of_other_settings_and_corrupt_ones(tmp_path):
    s = SearchSettings(**TINY)
    run_search(s, tmp_path / "a.json", progress=False, final_measures=False, stop_after=1)
    other = SearchSettings(**{**TINY, "u_max": 10.0})
    with pytest.raises(ValueError, match="different settings.*u_max"):
        run_search(other, tmp_path / "a.json", resume=True, progress=False)
    ck = checkpoint_path(tmp_path / "a.json")
    ck.write_text(ck.read_text()[:50])
    with pytest.raises(ValueError, match="corrupt or truncated"):
        run_search(s, tmp_path / "a.json", resume=True, progress=False)
    ck.write_text(json.dumps({"settings": {}, "state": {"theta": [1, 2]}, "fingerprint": s.fingerprint(),
                              "step": 1, "history": [], "best": {}, "wall_s": 0}))
    with pytest.raises(ValueError, match="corrupt"):
        run_search(s, tmp_path / "a.json", resume=True, progress=False)
    with pytest.raises(ValueError, match="no checkpoint"):
        run_search(s, tmp_path / "missing.json", resume=True, progress=False)


def test_atomic_write_leaves_no_temporaries(tmp_path):
    write_json_atomic(tmp_path / "x.json", {"a": 1})
    write_json_atomic(tmp_path / "x.json", {"a": 2})
    assert json.loads((tmp_path / "x.json").read_text()) == {"a": 2}
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]


@pytest.mark.parametrize("kw,match", [({"init": "C3"}, "init must be one of"), ({"u_max": 0.0}, "u_max"),
                                      ({"u_max": -10.0}, "u_max"), ({"steps": 0}, "steps"), ({"lr": 0.0}, "lr")])
def test_bad_settings(kw, match):
    with pytest.raises(ValueError, match=match):
        SearchSettings(**kw)


def test_parse_u_max():
    assert parse_u_max("none") is None and parse_u_max("10") == 10.0
    for bad in ("0", "-3", "abc", "nan"):
        with pytest.raises(ValueError, match="--u-max"):
            parse_u_max(bad)


def test_baselines_spend_their_evaluation_budget_and_report_what_they_found(tmp_path):
    """An evaluation budget is spent exactly (the start, then whole generations), the result is the same
    on a second run, and its reported training score is what the library's verdicts give for its poles."""
    import ripjax
    from ripjax.search.gradient import hard_objective
    from ripjax.search.problem import sobol_states

    s = SearchSettings(**TINY)
    X = sobol_states(s.n_train, s.region, seed=s.train_seed)
    A, B, _, _ = ripjax.linearize()
    start = hard_objective(ripjax.place(A, B, ripjax.C2), X, s)
    for method in ("random", "cmaes"):
        r = run_baseline(method, s, evaluations=9, popsize=4, final_measures=False)
        assert r["evals"] == 9  # 1 + 2 generations of 4
        again = run_baseline(method, s, evaluations=9, popsize=4, final_measures=False)
        assert again["poles"] == r["poles"] and again["train_hard"] == r["train_hard"]
        poles = np.array([complex(a, b) for a, b in r["poles"]])
        assert DesignBox().contains(poles)
        assert r["train_hard"] == hard_objective(ripjax.place(A, B, poles), X, s)  # recomputed independently
        assert r["start_train_hard"] == start and r["train_hard"] >= start
        assert r["improved"] == (r["train_hard"] > start)
    with pytest.raises(ValueError, match="method"):
        run_baseline("grid", s, evaluations=1)


def _cli(*args):
    return run_captured(["optimize", *args])


@pytest.mark.parametrize("args,match", [(["--init", "C7"], "--init must be C1, C2, random or four poles"),
                                        (["--u-max", "-1"], "--u-max"),
                                        (["--u-max", "0"], "--u-max")])
def test_cli_bad_input(tmp_path, args, match):
    res = _cli("--out", str(tmp_path / "r.json"), "--steps", "1", *args)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and match in lines[0]
    assert not (tmp_path / "r.json").exists()


def test_cli_refuses_foreign_checkpoint(tmp_path):
    s = SearchSettings(**TINY)
    run_search(s, tmp_path / "r.json", progress=False, final_measures=False, stop_after=1)
    res = _cli("--out", str(tmp_path / "r.json"), "--steps", "4", "--resume", "--quiet")
    assert res.returncode == 2 and "different settings" in res.stderr
    res = _cli("--out", str(tmp_path / "r.json"), "--steps", "4", "--quiet")
    assert res.returncode == 2 and "--resume" in res.stderr


@pytest.mark.slow
def test_cli_ctrl_c_then_resume_loses_nothing(tmp_path):
    """Interrupt a real `ripjax optimize` run with SIGINT right after its second checkpoint (the test hook
    of ``ripjax._testhook`` pauses it there), then finish it with --resume: every step exactly once (the
    library's resume is compared bit for bit with an uninterrupted run above); the resume runs in this process,
    on TINY's settings, so it reuses the compiled programs of the tests above."""
    import signal

    out = tmp_path / "run.json"
    args = [sys.executable, "-m", "ripjax.cli", "optimize", "--steps", "4", "--n-train", "16", "--n-validation", "16",
            "--eval-every", "2", "--t-final", "0.5", "--lr", "0.1", "--quiet"]
    # a suite started in the background (`cmd &` in a script) runs with SIGINT ignored and its children
    # inherit that (ripjax, like Python, then leaves Ctrl-C ignored, as a background job should): give the
    # child the default disposition, as a terminal does.
    env = {**os.environ, "RIPJAX_TEST_PAUSE": "checkpoint:2", "RIPJAX_TEST_PAUSE_S": "120"}
    proc = subprocess.Popen(args + ["--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    wait_for_pause(proc, "checkpoint")
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    ckpt = checkpoint_path(out)
    assert read_checkpoint(ckpt)["step"] == 2 and not out.exists()
    # the resume in this process: the interrupted process is the subject, the resume reads what it left
    done = run_captured(args[3:] + ["--out", str(out), "--resume"])
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    assert result["steps"] == 4 and result["complete"]
    assert result["settings"] == SearchSettings(**TINY).to_dict()  # the CLI's run is TINY's
    steps = [h["step"] for h in result["history"]]
    assert steps == list(range(5))  # every step exactly once: nothing lost, nothing repeated
