"""Checkpoints that parse but are wrong are refused in one line (issue #10, class 3)."""

import json

import pytest

from ripjax.errors import InputError
from ripjax.search.checkpoint import seal
from ripjax.search.gradient import SearchSettings, checkpoint_path, run_search

SETTINGS = SearchSettings(init="C2", steps=4, n_train=16, n_validation=16, eval_every=2, t_final=0.5, lr=0.1)
"""test_search's TINY search (the same compiled programs in a run of the suite; 16 + 16 states: one batch)."""


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    out = tmp_path_factory.mktemp("ckpt") / "run.json"
    res = run_search(SETTINGS, out, progress=False, final_measures=False, stop_after=2)
    assert res["complete"] is False and res["steps"] == 2
    return out, json.loads(checkpoint_path(out).read_text())


def _resume_with(out, data, tmp_path):
    target = tmp_path / out.name
    checkpoint_path(target).write_text(json.dumps(data))
    return run_search(SETTINGS, target, resume=True, progress=False, final_measures=False)


def test_an_intact_checkpoint_resumes_to_the_end(checkpoint, tmp_path):
    out, data = checkpoint
    res = _resume_with(out, data, tmp_path)
    assert res["complete"] and res["steps"] == 4 and [h["step"] for h in res["history"]] == [0, 1, 2, 3, 4]


def test_an_edited_checkpoint_fails_its_checksum(checkpoint, tmp_path):
    out, data = checkpoint
    edited = {**data, "wall_s": data["wall_s"] + 1.0}
    with pytest.raises(InputError, match="checksum mismatch"):
        _resume_with(out, edited, tmp_path)


@pytest.mark.parametrize("change,match", [
    (lambda d: d.pop("history"), "history"),
    (lambda d: d.pop("best"), "best"),
    (lambda d: d.pop("step"), "step"),
    (lambda d: d.update(wall_s=None), "wall_s"),
    (lambda d: d.update(step=100), "step must be a whole number in"),
    (lambda d: d.update(step=-3), "step must be a whole number in"),
    (lambda d: d["best"].update(train_hard=2.0), "best.train_hard"),
    (lambda d: d.update(history="garbage"), "history must list"),
    (lambda d: d["history"][1].update(step=7), "history record 1"),
    (lambda d: d["state"].update(theta=[0.0, 1.0]), "state must hold theta"),
])
def test_a_consistent_but_wrong_checkpoint_is_refused(checkpoint, tmp_path, change, match):
    """Re-sealed after the change, so the checksum passes and the schema check must catch it."""
    out, data = checkpoint
    bad = json.loads(json.dumps(data))
    change(bad)
    with pytest.raises(InputError, match=match) as info:
        _resume_with(out, seal({k: v for k, v in bad.items() if k != "checksum"}), tmp_path)
    assert "\n" not in str(info.value)
