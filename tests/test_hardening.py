"""Issue 24: the defects a hostile tester found in round two, one group per item, each reproducing it.

Small on purpose (``--t-final 0.5``, a few points): the in-process CLI (``run_here``) everywhere except
where the process itself is the subject (the signal test, marked slow).
"""

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import ripjax
import ripjax.cli.output as output
from ripjax.errors import InputError

from conftest import run_here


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


SIM = ["simulate", "--poles", "C2", "--t-final", "0.05", "--quiet"]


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
