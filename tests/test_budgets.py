"""Search budgets in steps / evaluations: deterministic on every machine; wall-clock only as a cap that does
not count compilation; a result no better than its start says so (issue 23, item 1)."""

import json

import pytest
from conftest import run_here

from ripjax.search.baselines import run_baseline
from ripjax.search.gradient import SearchSettings, run_search

TINY = ["--n-train", "16", "--n-validation", "16", "--t-final", "0.5"]
"""test_search's tiny search on the command line (float64 as the suite, 16 + 16 states: one padded batch, so
the CMA-ES runs and the gradient run below share their compiled verdict programs; issue 18)."""


def _strip(res: dict) -> dict:
    """The result without what depends on the machine (wall-clock times, the command line)."""
    drop = {"wall_s", "command"}
    out = {k: v for k, v in res.items() if k not in drop}
    out["history"] = [{k: v for k, v in h.items() if k != "wall_s"} for h in res.get("history", [])]
    return out


def test_optimize_with_an_evaluation_budget_is_the_same_on_two_runs(here, capsys):
    argv = ["optimize", "--method", "cmaes", "--evaluations", "9", "--init", "C1", *TINY]
    assert run_here([*argv, "--out", "a.json"]) == 0
    first = capsys.readouterr()
    assert run_here([*argv, "--out", "b.json"]) == 0
    second = capsys.readouterr()
    a, b = (json.loads((here / f).read_text()) for f in ("a.json", "b.json"))
    assert _strip(a) == _strip(b)
    assert a["evals"] == 9 and a["stopped_by"] == "evaluations" and a["history"][-1]["evals"] == 9
    assert first.out.replace("a.json", "X") == second.out.replace("b.json", "X")  # the printed summary too
    assert "chosen: the best of 9 evaluations, by training caught" in first.out
    # the file drives the other subcommands
    assert run_here(["simulate", "--poles", "optimized", "--optimized", "a.json", "--t-final", "0.5",
                     "--out", "sim", "--quiet"]) == 0


def test_the_gradient_cap_does_not_count_compilation_and_the_bar_names_the_kept_step(tmp_path, capsys):
    s = SearchSettings(n_train=16, n_validation=16, eval_every=1, t_final=0.5, steps=3, lr=0.1)
    # a tiny cap: the first step (it compiles) is not counted, so the run gets exactly two steps
    r3 = run_search(s, tmp_path / "c.json", progress=True, final_measures=False, budget_s=1e-9)
    err = capsys.readouterr().err
    # the bar names what the result keeps: the best training score and its step (item 7)
    assert "scoring the start on 16 training and 16 validation states" in err
    assert f"best train caught={r3['train_hard']:.3f} (step {r3['best_step']})" in err
    assert r3["stopped_by"] == "budget_s" and r3["steps"] == 2 and r3["steps_requested"] == 3
    assert r3["complete"] is True and "improved" in r3 and r3["chosen_by"].startswith("training caught")
    # (that the same steps give the same result is tests/test_search.py's determinism test; a second run
    # here would compile again)


def test_no_better_than_the_start_warns_and_says_so_in_the_file(here, capsys):
    assert run_here(["optimize", "--method", "random", "--evaluations", "1", "--init", "C2", *TINY,
                     "--out", "r.json"]) == 0
    err = capsys.readouterr().err
    assert "warning: the search found nothing better than its start C2 in 1 evaluations" in err
    res = json.loads((here / "r.json").read_text())
    assert res["improved"] is False and res["evals"] == 1


def test_library_budgets_are_checked():
    s = SearchSettings(n_train=16, n_validation=16, t_final=0.5)
    with pytest.raises(ValueError, match="give evaluations"):
        run_baseline("cmaes", s)
    with pytest.raises(ValueError, match="evaluations must be a whole number"):
        run_baseline("cmaes", s, evaluations=0)


@pytest.mark.parametrize("args, message", [
    (["--method", "cmaes", "--steps", "5"], "--steps is the budget of --method gradient"),
    (["--method", "gradient", "--evaluations", "5"], "--evaluations is the budget of --method hybrid/cmaes/random"),
    (["--method", "random", "--lr", "0.1"], "--lr applies to --method gradient"),
    (["--method", "cmaes", "--resume"], "--resume applies to --method gradient"),
    (["--rig", "default", "--method", "random"], "--method random does not apply with --rig"),
    (["--budget", "0"], "--budget must be"),
])
def test_budget_options_refused_in_one_line(here, capsys, args, message):
    assert run_here(["optimize", *args, "--out", "r.json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (here / "r.json").exists()
