"""The ``ripjax`` command as a user drives it: sweep, simulate, animate, parameter files, bad input
(one line on stderr naming the subcommand, exit code 2, nothing written), the wiring of ``optimize``
and ``design``, and a second writer and a SIGKILL on a real ``--out`` folder."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import weakref

import numpy as np
import pytest
from conftest import T_FALL, WIRING_T, reference_run, rows, run_captured, run_here, wait_for_pause
from PIL import Image

import ripjax
from ripjax.cli import build_parser
from ripjax.cli.options import normalise_argv
from ripjax.cli.output import FileLock, OutputFolder
from ripjax.errors import InputError
from ripjax.metrics import verdicts
from ripjax.params import params_to_toml

C1_SLUG = "-1_-5_-1pm3j_eqC1"  # the file/column name of the label "-1, -5, -1±3j (= C1)"


def run(*args, cwd=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "ripjax.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


def one_line(stderr, command, message):
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and lines[0].startswith(f"ripjax {command}: error: "), lines


def siblings(folder):
    return sorted(p.name for p in folder.parent.iterdir() if p.name.startswith(folder.name))


@pytest.fixture(scope="module")
def sweep1(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "s1"
    res = run_captured(["sweep", "--poles", "-1,-5,-1+3j,-1-3j", "--poles", "C2", "--axis", "x2", "--range", "-0.9",
                        "0.9", "--points", "7", "--t-final", T_FALL, "--u-max", "10", "--out", out])
    # the suite's fall horizon, and the 10 V limit of the simulate test: one compiled verdict program for the
    # file (the library's verdicts there, every sweep here; issue 18)
    assert res.returncode == 0, res.stderr
    return out, res


def test_sweep_1d_writes_csv_figure_and_record(sweep1, gains):
    out, res = sweep1
    assert {p.name for p in out.iterdir()} == {"sweep.csv", "sweep.png", "run.json", "params.toml"}
    assert siblings(out) == ["s1"]  # no lock, no temporary folder left beside it
    table = rows(out / "sweep.csv")
    assert list(table[0]) == ["x2_rad", f"MP_{C1_SLUG}_rad", f"{C1_SLUG}_fell", f"{C1_SLUG}_caught",
                              f"{C1_SLUG}_fell_at_s", f"{C1_SLUG}_status", "MP_C2_rad", "C2_fell", "C2_caught",
                              "C2_fell_at_s", "C2_status"]
    d = np.array([float(r["x2_rad"]) for r in table])
    np.testing.assert_allclose(d, np.linspace(-0.9, 0.9, 7), atol=1e-12)
    for name, col in (("C1", C1_SLUG), ("C2", "C2")):
        mp = np.array([float(r[f"MP_{col}_rad"]) for r in table])
        assert all(int(r[f"{col}_fell"]) == (m >= np.pi) for r, m in zip(table, mp, strict=True))
        # the 10 V limit reaches the verdicts: the fallen starts' MP (the whirl) is the library's under the limit
        lib = verdicts(gains[name], np.column_stack([0 * d, d, 0 * d, 0 * d]), t_final=T_FALL, u_max=10.0)
        np.testing.assert_allclose(mp, lib.mp, atol=1e-6)
        # an independent reference: scipy DOP853 at 1e-12 for the start x2 = 0.6
        _, x = reference_run(gains[name], [0, 0.6, 0, 0], t_final=T_FALL, u_max=10.0, n_eval=2001)
        assert abs(mp[5] - min(np.abs(x[:, 1]).max(), 2 * np.pi)) < 1e-6
    record = json.loads((out / "run.json").read_text())
    assert record["precision"] == "float64" and record["params"] == ripjax.PAPER_PARAMS.to_dict()
    assert record["settings"]["t_final"] == T_FALL and record["settings"]["points"] == [7]
    assert record["settings"]["u_max"] == 10.0
    c1 = record["controllers"][0]
    # one name per controller: the label printed, its slug in the columns
    assert c1["label"] == "-1, -5, -1±3j (= C1)" and c1["slug"] == C1_SLUG and c1["source"] == "-1,-5,-1+3j,-1-3j"
    np.testing.assert_allclose(c1["K"], gains["C1"], rtol=1e-10)
    np.testing.assert_array_equal(ripjax.parse_poles(c1["poles"]), ripjax.C1)
    assert ripjax.load_params(out / "params.toml") == ripjax.PAPER_PARAMS
    assert "-1, -5, -1±3j (= C1): held 5/7 starts, caught " in res.stdout and "held interval around 0" in res.stdout
    png = Image.open(out / "sweep.png")
    png.load()
    assert png.info["Source"].startswith("ripjax sweep") and json.loads(png.info["Comment"])["points"] == [7]


def test_existing_results_are_kept_without_force(sweep1, here, capsys):
    out, _ = sweep1
    before = (out / "sweep.csv").read_bytes()
    assert run_here(["sweep", "--poles", "C1", "--out", out]) == 2
    err = capsys.readouterr().err
    one_line(err, "sweep", "--force")
    assert (out / "sweep.csv").read_bytes() == before and siblings(out) == ["s1"]


def test_sweep_2d_with_a_parameter_file_and_force(tmp_path, here, capsys):
    plant = ripjax.PAPER_PARAMS.replace(m=0.2)
    pfile = tmp_path / "heavy.toml"
    pfile.write_text(params_to_toml(plant))
    out = tmp_path / "grid"
    out.mkdir()
    (out / "old.txt").write_text("a previous result")
    (out / "run.json").write_text('{"command": "ripjax sweep", "ripjax_version": "0"}')  # --force: ripjax's own
    args = ["sweep", "--poles", "C2", "--axis", "x1", "x2", "--range", "-1", "1", "-1.2", "1.2", "--points", "4", "3",
            "--t-final", "0.5", "--u-max", "10", "--params", pfile, "--out", out, "--quiet"]  # sweep1's program
    assert run_here(args) == 2
    one_line(capsys.readouterr().err, "sweep", "pass --force to replace them")
    res = run_captured([*args, "--force"])
    assert res.returncode == 0, res.stderr
    # --force replaces the folder as a whole: the old file is gone, nothing is left beside it
    assert {p.name for p in out.iterdir()} == {"sweep.csv", "sweep.png", "run.json", "params.toml"}
    assert siblings(out) == ["grid"]
    table = rows(out / "sweep.csv")
    assert len(table) == 12 and list(table[0]) == ["x1_rad", "x2_rad", "MP_C2_rad", "C2_fell", "C2_caught",
                                                 "C2_fell_at_s", "C2_status"]
    assert sorted({float(r["x1_rad"]) for r in table}) == pytest.approx(np.linspace(-1, 1, 4))
    assert {float(r["x2_rad"]) for r in table} == {-1.2, 0.0, 1.2}
    record = json.loads((out / "run.json").read_text())
    assert record["params"]["m"] == 0.2 and record["params_file"] == str(pfile)
    assert ripjax.load_params(out / "params.toml") == plant
    A, B, _, _ = ripjax.linearize(plant)
    np.testing.assert_allclose(record["controllers"][0]["K"], ripjax.place(A, B, ripjax.C2), rtol=1e-10)
    assert Image.open(out / "sweep.png").size[0] > 500


def test_simulate_writes_trajectories_statuses_and_verdicts(tmp_path, gains):
    out = tmp_path / "sim"
    starts = ["0,0.5,0,0", "0,0.7,0,0", "0,0.3,0,1e5"]
    res = run_captured(["simulate", "--poles", "C2", "--poles", "C1", *[a for s in starts for a in ("--x0", s)],
                        "--u-max", "10", "--t-final", T_FALL, "--out", out])  # C1 drops the 0.7 rad start by 2 s
    assert res.returncode == 0, res.stderr
    names = {f"trajectory_{c}_x0-{k}.csv" for c in ("C2", "C1") for k in (1, 2, 3)}
    assert {p.name for p in out.iterdir()} == names | {"response.png", "run.json", "params.toml"}
    columns = ["t_s", "x1_rad", "x2_rad", "x3_rad_per_s", "x4_rad_per_s", "u_V", "status"]

    table = rows(out / "trajectory_C2_x0-1.csv")
    assert list(table[0]) == columns and len(table) == 2001 and {r["status"] for r in table} == {"held"}
    data = np.array([[float(r[c]) for c in columns[:-1]] for r in table])
    _, x_ref = reference_run(gains["C2"], [0, 0.5, 0, 0], t_final=T_FALL, u_max=10.0, n_eval=2001)
    np.testing.assert_allclose(data[:, 1:5], x_ref, atol=1e-6)
    np.testing.assert_allclose(data[:, 5], np.clip(-(x_ref @ np.asarray(gains["C2"])), -10, 10), atol=1e-5)
    settle = verdicts(gains["C2"], [0, 0.5, 0, 0], t_final=T_FALL, u_max=10.0).settling_time
    assert 1.0 < settle < T_FALL  # the settled branch of the summary (the library's own settling time)
    assert ("C2 from [0.0, 0.5, 0.0, 0.0]: MP = 0.5000 rad, peak |u| = 3.29 V, held, caught, "
            f"2 % settling time {float(settle):.2f} s\n") in res.stdout
    assert ("C1 from [0.0, 0.5, 0.0, 0.0]: MP = 0.5000 rad, peak |u| = 1.62 V, held, not caught (not home by "
            "t_f = 2 s), 2 % settling time: not reached by t_f = 2 s\n") in res.stdout

    # C1 lets the pendulum fall from 0.7 rad: the rows from the library's fall time on are "fell"
    v = verdicts(gains["C1"], [0, 0.7, 0, 0], t_final=T_FALL, u_max=10.0)
    assert int(v.verdict) == 1
    table = rows(out / "trajectory_C1_x0-2.csv")
    t = np.array([float(r["t_s"]) for r in table])
    status = np.array([r["status"] for r in table])
    assert set(status[t < v.event_time]) == {"held"} and set(status[t >= v.event_time]) == {"fell"}
    assert f"fell at t = {float(v.event_time):.3g} s" in res.stdout

    # a start that blows up numerically: "blew up at t = 0.001 s", never "held"
    for c in ("C2", "C1"):
        status = [r["status"] for r in rows(out / f"trajectory_{c}_x0-3.csv")]
        assert status[0] == "held" and set(status[1:]) == {"blew_up"}
    line = next(s for s in res.stdout.splitlines() if s.startswith("C2 from [0.0, 0.3, 0.0, 100000.0]"))
    assert line.endswith("blew up at t = 0.001 s") and "held" not in line

    record = json.loads((out / "run.json").read_text())["results"]
    assert record["trajectory_C2_x0-1.csv"]["verdict"] == "held" and record["trajectory_C2_x0-1.csv"]["fell"] is False
    fell = record["trajectory_C1_x0-2.csv"]
    assert fell["verdict"] == "fell" and fell["event_time_s"] == pytest.approx(float(v.event_time))
    assert fell["MP_rad"] == pytest.approx(float(v.mp), abs=1e-9) and fell["settling_time_2pct_s"] is None
    assert record["trajectory_C2_x0-3.csv"]["verdict"] == "blew up"


def test_animate_two_pole_strings(tmp_path):
    out = tmp_path / "anim"
    res = run_captured(["animate", "--x0", "0,0.7,0,0", "--poles", "C2", "--compare", "-1,-5,-1+3i,-1-3i",
                        "--t-final", WIRING_T, "--fps", "5", "--dpi", "40", "--out", out])
    assert res.returncode == 0, res.stderr
    gif = Image.open(out / "animation.gif")
    assert gif.n_frames == 3 and gif.size == (400, 256)
    record = json.loads((out / "run.json").read_text())
    assert [c["label"] for c in record["controllers"]] == ["C2", "-1, -5, -1±3j (= C1)"]
    assert record["results"]["C2"]["verdict"] == "held"
    assert f"wrote {out / 'animation.gif'} (" in res.stdout and "C2: held (MP 0.700 rad, not caught)" in res.stdout


def paused_cli(*args, point, cwd=None):
    """A real ``ripjax`` process that stops at the test hook ``point`` (``ripjax._testhook``): the test
    signals it at that known moment instead of sizing a run to outlast a loaded machine."""
    env = {**os.environ, "RIPJAX_TEST_PAUSE": point, "RIPJAX_TEST_PAUSE_S": "120"}
    # a suite started in the background runs with SIGINT ignored and children inherit that: give the
    # child SIGINT's default disposition, as a terminal does
    proc = subprocess.Popen([sys.executable, "-m", "ripjax.cli", *map(str, args)], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    wait_for_pause(proc, point.split(":")[0])  # blocks until the child reaches the pause point (or exits)
    return proc


@pytest.mark.slow
def test_second_writer_is_refused_and_sigkill_keeps_the_old_folder(sweep1, tmp_path):
    """A real ``sweep --force`` is paused once its temporary folder exists (it holds the lock); a second
    real ``sweep`` on the same --out is refused naming the first one's pid; then the first is killed
    with SIGKILL."""
    s = tmp_path / "s"
    shutil.copytree(sweep1[0], s)
    before = {p.name: p.read_bytes() for p in s.iterdir()}
    first = paused_cli("sweep", "--poles", "C2", "--points", "5", "--t-final", "0.5", "--out", s, "--force",
                       "--quiet", point="output-tmp", cwd=tmp_path)
    try:
        assert (tmp_path / f"s.tmp-{first.pid}").is_dir()
        # the second writer in this process (issue 18): the lock is the first process's, the refusal the same
        # code path; only the holder must be another process
        second = run_captured(["sweep", "--poles", "C2", "--points", "5", "--t-final", "0.5", "--out", "s",
                               "--force"], cwd=tmp_path)
        assert second.returncode == 2
        one_line(second.stderr, "sweep", f"another ripjax command is writing to s (lock s.lock held by pid {first.pid})"
                 )
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=60)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert {p.name: p.read_bytes() for p in s.iterdir()} == before  # killed before the swap: the old folder whole
    assert siblings(s) == ["s", "s.lock", f"s.tmp-{first.pid}"]
    # the next writer removes the stale temporary folder
    with OutputFolder(s, force=True) as folder:
        folder.path("new.txt").write_text("x")
    assert siblings(s) == ["s"] and {p.name for p in s.iterdir()} == {"new.txt"}


@pytest.mark.slow
def test_sigterm_removes_the_partial_output(tmp_path):
    s = tmp_path / "runs" / "s"
    proc = paused_cli("sweep", "--poles", "C2", "--points", "5", "--t-final", "0.5", "--out", s, point="output-tmp")
    assert (s.parent / f"s.tmp-{proc.pid}").is_dir()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1].startswith("ripjax sweep: terminated (SIGTERM); nothing of this run was kept")
    assert os.listdir(tmp_path) == []  # not even the folder it made for --out


# One case of the brief in its own process, as a user meets it (exit code and stderr of a real process) ...
BAD = [
    (["sweep", "--poles", "-1,-5,-1+3j"], "expected 4 poles, got 3"),
]
# ... and the rest in this process (the same code path, without a new interpreter each).
BAD_IN_PROCESS = [
    (["simulate", "--x0", "0,0.5"], "--x0 needs 4"),
    (["sweep", "--range", "1", "-1"], "empty or reversed"),
    (["sweep", "--params", "{tmp}/missing.toml"], "missing.toml not found"),
    (["sweep", "--bogus"], "unrecognized arguments: --bogus"),
    (["sweep", "--poles", "-1,-5,-1+3j,-1-2j"], "conjugate pairs"),
    (["sweep", "--poles", "-1,-5,x,-2"], "cannot read 'x'"),
    (["sweep", "--poles", "C3"], "unknown pole set 'C3'"),
    (["sweep", "--poles", "C2", "--poles", "c2"], "given twice"),
    (["simulate", "--params", "{tmp}/broken.toml"], "not valid TOML"),
    (["animate", "--x0", "0,0.5,0,zero"], "--x0 needs 4"),
    (["animate", "--poles", "C1", "--compare", "C2", "--compare", "C1"], "given twice"),
    (["animate", "--x0", "0,0.1,0,0", "--x0", "0,0.2,0,0"], "animate draws one start, got 2 --x0 values"),
    (["animate", "--dpi", "0"], "--dpi must be >= 10, got 0"),
    (["animate", "--fps", "500"], "over 1000 frames"),
    (["sweep", "--axis", "x5"], "unknown axis 'x5'"),
    (["sweep", "--axis", "x1", "x1"], "two different axes"),
    (["sweep", "--axis", "x1", "x2", "x3"], "one or two state axes"),
    (["sweep", "--range", "0.5", "0.5"], "empty or reversed"),
    (["sweep", "--range", "-1", "1", "2"], "--range needs 2 numbers"),
    (["sweep", "--range", "-inf", "inf"], "--range for x2 must be finite, got -inf inf"),
    (["sweep", "--points", "1"], "--points must be >= 2, got 1"),
    (["sweep", "--axis", "x1", "x2", "--points", "5", "1"], "--points must be >= 2"),
    (["sweep", "--points", "ten"], "--points must be a whole number, got 'ten'"),
    (["sweep", "--u-max", "-5"], "--u-max must be 'none' or a positive number of volts"),
    (["sweep", "--t-final", "0.0005"], "not a whole number of steps of --dt"),
    (["sweep", "--t-final", "1e6"], "--t-final 1e+06 s at --dt 0.001 s is 1e+09 steps, over the limit"),
    (["simulate", "--dt", "nan"], "--dt must be a positive finite number"),
    (["sweep", "--params", "{tmp}/partial.toml"], "missing key(s)"),
    (["sweep", "--params", "{tmp}"], "is not a file"),
    (["simulate", "--poles", "optimized:nosuch"], "has no entry 'nosuch'"),
    (["simulate", "--poles", "optimized:caught", "--optimized", "{tmp}/none.json"], "write one with 'ripjax optimize"),
    (["simulate", "--bogus", "1"], "unrecognized arguments: --bogus 1"),
    (["report", "--from", "{tmp}"], "not a reproduction folder"),
    (["report", "--gif", "{tmp}/picture.gif"], "is not a GIF image"),
    (["report", "--gif", "{tmp}/none.gif"], "--gif {tmp}/none.gif not found"),
    (["optimize", "--lr", "inf"], "--lr must be a positive finite number, got 'inf'"),
    (["optimize", "--lr", "nan"], "--lr must be a positive finite number"),
    (["optimize", "--lr", "0"], "--lr must be a positive finite number"),
    (["optimize", "--n-validation", "0"], "--n-validation must be >= 1, got 0"),
    (["optimize", "--seed", "-1"], "--seed must be >= 0, got -1"),
    (["optimize", "--steps", "0"], "--steps must be >= 1, got 0"),
    (["optimize", "--init", "C7"], "--init must be C1, C2, random or four poles, got 'C7'"),
]


def _bad_files(tmp_path):
    (tmp_path / "broken.toml").write_text("m = = 0.1\n")
    (tmp_path / "partial.toml").write_text("m = 0.1\nr = 0.2\n")
    Image.new("RGB", (4, 4)).save(tmp_path / "picture.gif", format="PNG")  # a PNG by another name
    return tmp_path / "out"


@pytest.mark.parametrize("args, message", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, args, message):
    out = _bad_files(tmp_path)
    before = sorted(tmp_path.iterdir())
    res = run(*[a.format(tmp=tmp_path) for a in args], "--out", out, cwd=tmp_path)
    assert res.returncode == 2
    one_line(res.stderr, args[0], message)
    assert sorted(tmp_path.iterdir()) == before


@pytest.mark.parametrize("args, message", BAD_IN_PROCESS, ids=[" ".join(a) for a, _ in BAD_IN_PROCESS])
def test_more_bad_input(here, capsys, args, message):
    out = _bad_files(here)
    before = sorted(here.iterdir())
    suffix = ".json" if args[0] == "optimize" else ""
    assert run_here([*[a.format(tmp=here) for a in args], "--out", f"{out}{suffix}"]) == 2
    one_line(capsys.readouterr().err, args[0], message.format(tmp=here))
    assert sorted(here.iterdir()) == before


@pytest.mark.parametrize("argv, message", [
    (["sweep", "--out", ""], "--out must name a folder, got ''"),
    (["sweep", "--out", "f.txt/s"], "--out f.txt/s: f.txt is a file, not a folder"),
    (["optimize", "--out", "f.txt/r.json"], "--out f.txt/r.json: f.txt is a file, not a folder"),
    (["optimize", "--out", "d.json", "--force"], "--out d.json is a folder; give a .json file name"),
    (["optimize", "--out", "r.txt"], "--out must be a .json file"),
    (["sweep", "--out", ".", "--force"], "is the current folder or one above it"),
])
def test_bad_out(here, capsys, argv, message):
    (here / "f.txt").write_text("a file")
    (here / "d.json").mkdir()
    before = sorted(here.iterdir())
    assert run_here(argv) == 2
    one_line(capsys.readouterr().err, argv[0], message)
    assert sorted(here.iterdir()) == before


@pytest.mark.parametrize("command", sorted(build_parser().commands))
def test_unknown_options_name_the_subcommand(command, capsys):
    out = {"design": [], "optimize": ["--out", "r.json"]}.get(command, ["--out", "s"])
    assert run_here([command, "--bogus", *out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"ripjax {command}: error: unrecognized arguments: --bogus")


def test_version_and_bare_command(capsys):
    assert run_here(["--version"]) == 0 and capsys.readouterr().out.strip() == f"ripjax {ripjax.__version__}"
    assert run_here([]) == 2
    text = capsys.readouterr().out
    assert all(c in text for c in ("reproduce", "sweep", "simulate", "optimize", "animate", "report"))


@pytest.mark.parametrize("command", sorted(build_parser().commands))
def test_help_has_a_worked_example(command, capsys):
    assert run_here([command, "--help"]) == 0
    text = capsys.readouterr().out
    assert "example" in text and f"ripjax {command} " in text.split("example")[1]
    assert "--out" in text or command == "design"


def test_pole_strings_and_numbers_may_start_with_a_minus(here, capsys):
    assert normalise_argv(["sweep", "--poles", "-1,-5,-1+3j,-1-3j", "--x0", "-0.5,0,0,0", "--range", "-1", "1"]) \
        == ["sweep", "--poles=-1,-5,-1+3j,-1-3j", "--x0=-0.5,0,0,0", "--range", "-1", "1"]
    assert normalise_argv(["sweep", "--poles", "--out", "x"]) == ["sweep", "--poles", "--out", "x"]
    args = build_parser().parse_args(["sweep", "--range", "-1e-3", "-inf", "--u-max", "10", "--out", "s"])
    assert args.range[0] == -1e-3 and args.range[1] == -np.inf and args.u_max == 10.0


def _fake_search(seen):
    def run_search(settings, out, *, resume, checkpoint_every, progress, **kw):
        import jax

        from ripjax.search.checkpoint import write_json_atomic

        with pytest.raises(InputError, match="another ripjax command is writing to"):
            FileLock(f"{out}.lock", out).acquire()  # the CLI holds the lock while the search runs
        seen.update(settings=settings, resume=resume, every=checkpoint_every, progress=progress,
                    x64=jax.config.jax_enable_x64)
        result = {"poles": [[-4.75, 0.0], [-5.1, 0.0], [-2.0, 3.0], [-2.0, -3.0]], "K": [1.0, 2.0, 3.0, 4.0],
                  "u_max": settings.u_max, "steps": settings.steps, "complete": True, "best_step": 4,
                  "train_hard": 0.625, "start_train_hard": 0.5, "improved": True}
        write_json_atomic(out, result)
        return result

    return run_search


def test_optimize_is_a_normal_subcommand(here, monkeypatch, capsys):
    import ripjax.search.gradient as gradient

    seen = {}
    monkeypatch.setattr(gradient, "run_search", _fake_search(seen))
    argv = ["optimize", "--init", "c2", "--u-max", "10", "--steps", "5", "--seed", "3", "--lr", "0.05",
            "--n-validation", "64", "--out", "runs/r.json", "--checkpoint-every", "2", "--progress"]
    assert run_here(argv) == 0
    s = seen["settings"]
    assert (s.init, s.u_max, s.steps, s.seed, s.lr, s.n_validation) == ("C2", 10.0, 5, 3, 0.05, 64)
    # stderr is not a terminal here: --progress asks for the bar and its legend anyway
    assert seen["every"] == 2 and seen["resume"] is False and seen["progress"] is True and seen["x64"] is True
    out = capsys.readouterr()
    assert "poles: -4.75, -5.1, -2±3j" in out.out and "+0.000j" not in out.out
    assert "chosen: step 4 of 5, by training caught 0.625 (start 0.500)" in out.out
    assert "surrogate = the smooth training objective" in out.err
    assert "validation caught = the current step's hard fraction" in out.err
    assert sorted(p.name for p in (here / "runs").iterdir()) == ["r.json"]  # no lock left
    # the same --out again: refused before the search
    seen.clear()
    assert run_here(argv) == 2 and not seen
    one_line(capsys.readouterr().err, "optimize", "already exists; pass --force")
    # Ctrl-C is not needed to check --resume: a missing checkpoint is refused up front
    assert run_here([*argv, "--resume"]) == 2 and not seen
    one_line(capsys.readouterr().err, "optimize", "no checkpoint to resume")


def test_quiet_keeps_the_voltage_limit_warning(here, capsys):
    (here / "opt.json").write_text(json.dumps({"poles": [[-5, 0], [-4.1, 0], [-5, 3], [-5, -3]], "u_max": 10.0}))
    assert run_here(["simulate", "--poles", "optimized", "--optimized", "opt.json", "--x0", "0,0.1,0,0",
                     "--t-final", WIRING_T, "--out", "s", "--quiet"]) == 0  # animate's compiled loop above
    out = capsys.readouterr()
    assert out.out == ""
    assert "warning: optimized was optimised for |u| <= 10 V and runs here with no limit" in out.err


def test_report_names_the_final_folder_and_stamps_its_figures(here, monkeypatch, capsys):
    import ripjax.cli.report as cli_report

    def make_report(out_dir, **kw):  # what the command writes when it runs the reproduction itself
        rep = out_dir / "reproduction"
        rep.mkdir()
        (rep / "summary.json").write_text(json.dumps({"params": ripjax.PAPER_PARAMS.to_dict()}))
        Image.new("RGB", (2, 2)).save(rep / "fig11_mp_arm.png")
        (out_dir / "report.html").write_text(f"Reproduction folder: <code>{rep}</code>")
        return out_dir / "report.html"

    monkeypatch.setattr(cli_report, "make_report", make_report)
    assert run_here(["report", "--out", "rr"]) == 0
    assert (here / "rr" / "report.html").read_text() == "Reproduction folder: <code>rr/reproduction</code>"
    png = Image.open(here / "rr" / "reproduction" / "fig11_mp_arm.png")
    png.load()
    assert png.info["Source"] == "ripjax report --out rr"
    assert sorted(p.name for p in here.iterdir()) == ["rr"]
    assert "wrote rr/report.html" in capsys.readouterr().out


def test_design_without_bokeh_says_how_to_install(here, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "bokeh", None)  # as if the extra were not installed
    assert run_here(["design", "--no-browser", "--port", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'pip install "ripjax[design]"' in err[0]


@pytest.mark.parametrize("where", ["__del__", "gc callback", "weakref callback"])
def test_an_interrupt_inside_a_gc_callback_or_del_is_sent_again_not_lost(here, monkeypatch, capsys, where):
    """Python drops an exception raised inside a gc callback, a ``__del__`` or a weakref callback
    ("Exception ignored"), so a SIGTERM that lands there must be sent again a moment later: the command
    then ends as terminated (143), not as if nothing happened (0).  The weakref case was lost until this
    round (the full file failed on it once in two runs, through a WeakSet callback inside a collection)."""
    import gc

    from ripjax.cli import app

    class Dying:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGTERM)  # the handler runs here, inside __del__

    sent = []

    def callback(phase, info):
        if phase == "start" and not sent:
            sent.append(phase)
            os.kill(os.getpid(), signal.SIGTERM)  # the handler runs inside the gc callback

    def work(args):
        if where == "__del__":
            dying = Dying()
            del dying
        elif where == "weakref callback":  # as the collector runs them (JAX's WeakSets): no frame tells
            obj = type("Plain", (), {})()
            ref = weakref.ref(obj, lambda r: os.kill(os.getpid(), signal.SIGTERM))
            del obj
            assert ref() is None
        else:
            gc.callbacks.append(callback)
            try:
                gc.collect()
            finally:
                gc.callbacks.remove(callback)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:  # ordinary code: the re-sent signal raises here
            time.sleep(0.01)
        return 0

    monkeypatch.setattr(app.sweep, "run", work)
    assert run_here(["sweep", "--out", "s"]) == 143
    err = capsys.readouterr().err
    assert "terminated (SIGTERM)" in err and "Exception ignored" not in err
