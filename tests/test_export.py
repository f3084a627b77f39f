"""ripjax export (issue 21): the exported controllers compute ripjax's own rig controller's voltages.

The reference is :func:`ripjax.rig.rig_trace` (what ripjax's sampled loop measured and commanded at every
sample) on the full model's QUBE-Servo 2 preset, with a tight voltage limit (the clip acts), a reference
off zero and encoder counts with an offset.  The C export is compiled with the system compiler (with no
C library at all), loaded with ctypes and checked twice: sample by sample on ripjax's measured counts,
and as the controller of a closed loop whose plant is stepped by an independent NumPy transcription of the
model (``ripjax.search.verify``).  The Python module and (where Octave is installed) the MATLAB function
run the same sequence; JSON goes there and back; the linear model of the sampled loop is checked against
the rig loop itself.
"""

from __future__ import annotations

import ctypes
import importlib.util
import json
import math
import re
import shutil
import subprocess

import numpy as np
import pytest
from conftest import WIRING_T, numpy_dynamics, run_captured

from ripjax.export import (
    FORMATS,
    design_controller,
    export_files,
    sampled_loop_matrix,
    spec_from_json,
    spec_to_json,
    spectral_radius,
)
from ripjax.params import load_params
from ripjax.place import place, plant_matrices
from ripjax.rig import RigProfile, load_rig, rig_trace

DT = 1e-3
RIG = load_rig("qube-servo-2").replace(u_max=0.6)  # Ts = 2 ms, 2048 counts/rev; a limit the start reaches
X_REF = (0.1, 0.0, 0.0, 0.0)
ZERO = (100, -1024)  # the arm counter reads 100 at x1 = 0, the pendulum counter -1024 upright
STARTS = ((0.05, 0.06, 0.0, -0.5), (-0.05, -0.06, 0.0, 0.5))  # held; the clip acts at -0.6 V, then at +0.6 V
TOL_V = 1e-14
"""|u| differences allowed against ripjax (V): float64 rounding, ~100 ulps of the 0.6 V output (measured: 2e-16)."""


@pytest.fixture(scope="module")
def plant():
    return load_params("qube-servo-2")


@pytest.fixture(scope="module")
def spec(plant):
    return design_controller("C2", plant, RIG, x_ref=X_REF, counts_at_zero=ZERO, plant_source="qube-servo-2",
                             rig_source="qube-servo-2 at 0.6 V")


@pytest.fixture(scope="module")
def trace(spec, plant):
    """ripjax's rig loop with this gain and reference: the measured angles and the commanded voltages."""
    return rig_trace(np.array(spec.K), np.array(STARTS), rig=RIG, params=plant, t_final=WIRING_T, dt=DT,
                     x_ref=X_REF)


@pytest.fixture(scope="module")
def counts(trace, spec):
    """The encoder counts behind ripjax's measured angles, as the rig's counters would read them: (starts, S, 2)."""
    c = np.rint(trace.theta / spec.q).astype(np.int64) + np.array(ZERO)
    assert np.abs((c - np.array(ZERO)) * spec.q - trace.theta).max() <= 1e-15  # they give the measured angles
    return c


def test_the_sequences_exercise_both_clips_and_the_filter(trace):
    u = trace.u_command
    assert np.sum(u == RIG.u_max) >= 5 and np.sum(u == -RIG.u_max) >= 5 and np.sum(np.abs(u) < RIG.u_max) >= 100
    assert np.abs(trace.v).max() > 0.1 and np.all(trace.v[:, 0] == 0) and np.abs(trace.x[..., 1]).max() < 0.1


# ----------------------------------------------------------------------------------------------
# C


def _compiler():
    return shutil.which("gcc") or shutil.which("cc")


def compile_c(spec, folder, name="rip"):
    """The exported C of ``spec`` built as a shared library and loaded (ctypes), or the test skipped."""
    cc = _compiler()
    if cc is None:
        pytest.skip("no C compiler (gcc or cc) on PATH: the compiled-C checks need one")
    for fname, text in export_files(spec, "c", name).items():
        (folder / fname).write_text(text)
    so = folder / f"lib{name}.so"
    # C99, every warning an error, and no C library at all (no allocation, no libm): an undefined
    # symbol would fail the link
    cmd = [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-ffp-contract=off", "-fPIC",
           "-shared", "-nostdlib", "-Wl,--no-undefined", "-o", str(so), str(folder / f"{name}.c")]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    lib = ctypes.CDLL(str(so))
    step, step_counts, init = (getattr(lib, f"{name}_{f}") for f in ("step", "step_counts", "init"))
    step.restype = step_counts.restype = ctypes.c_double
    step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double]
    step_counts.argtypes = [ctypes.c_void_p, ctypes.c_int64, ctypes.c_int64]
    init.argtypes = [ctypes.c_void_p]
    return lib


@pytest.fixture(scope="module")
def c_lib(spec, tmp_path_factory):
    return compile_c(spec, tmp_path_factory.mktemp("c_export"))


class _CState(ctypes.Structure):
    _fields_ = [("theta_prev", ctypes.c_double * 2), ("v", ctypes.c_double * 2), ("started", ctypes.c_int)]


class CController:
    """The compiled C controller behind the exported Python class's face."""

    def __init__(self, lib):
        self.lib, self.state = lib, _CState()
        lib.rip_init(ctypes.byref(self.state))

    def step(self, th1, th2):
        return self.lib.rip_step(ctypes.byref(self.state), float(th1), float(th2))

    def step_counts(self, c1, c2):
        return self.lib.rip_step_counts(ctypes.byref(self.state), int(c1), int(c2))


def _run_counts(make, counts):
    """The voltages of a fresh controller ``make()`` on each start's counts: (starts, S)."""
    out = []
    for run in counts:
        ctrl = make()
        out.append([ctrl.step_counts(c1, c2) for c1, c2 in run])
    return np.array(out)


def test_the_compiled_c_gives_ripjaxs_voltages_on_ripjaxs_counts(c_lib, trace, counts):
    u = _run_counts(lambda: CController(c_lib), counts)
    assert np.abs(u - trace.u_command).max() <= TOL_V
    for run, theta in zip(trace.u_command, trace.theta, strict=True):  # from angles: the same
        ctrl = CController(c_lib)
        assert np.abs(np.array([ctrl.step(a, b) for a, b in theta]) - run).max() <= TOL_V


def test_init_starts_the_rate_filter_again_from_rest(c_lib, counts):
    ctrl = CController(c_lib)
    first = _run_counts(lambda: ctrl, counts[:1, :20])
    c_lib.rip_init(ctypes.byref(ctrl.state))
    assert np.array_equal(_run_counts(lambda: ctrl, counts[:1, :20]), first)


def test_the_compiled_c_runs_the_rig_loop(c_lib, spec, plant, trace):
    """The C controller in the loop: counts from the true angles, its voltage held over each sample, the plant
    stepped by RK4 at ``dt`` on the NumPy transcription of the full model; it follows ripjax's rig loop."""
    n_sub = RIG.substeps(DT)
    f = lambda y, u: numpy_dynamics(y, u, plant)  # noqa: E731
    for x0, u_rig, x_rig in zip(STARTS, trace.u_command, trace.x, strict=True):
        ctrl = CController(c_lib)
        x = np.array(x0, float)
        xs, us = [], []
        for _ in range(trace.t_k.size):
            xs.append(x.copy())
            c = np.rint(x[:2] / spec.q).astype(np.int64) + np.array(ZERO)
            u = ctrl.step_counts(*c)
            us.append(u)
            for _ in range(n_sub):
                k1 = f(x, u)
                k2 = f(x + 0.5 * DT * k1, u)
                k3 = f(x + 0.5 * DT * k2, u)
                k4 = f(x + DT * k3, u)
                x = x + DT / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        assert np.abs(np.array(us) - u_rig).max() <= TOL_V  # measured: 2e-16 V and 1.5e-14 in the state
        assert np.abs(np.array(xs) - x_rig[::n_sub][: len(xs)]).max() <= 1e-12


# ----------------------------------------------------------------------------------------------
# Python, MATLAB, JSON


@pytest.fixture(scope="module")
def py_module(spec, tmp_path_factory):
    return _load_python(spec, tmp_path_factory.mktemp("py_export"), "rip_py")


def test_the_python_module_gives_the_same_voltages(py_module, spec, trace, counts):
    u = _run_counts(py_module.Controller, counts)
    assert np.abs(u - trace.u_command).max() <= TOL_V
    assert py_module.K == spec.K and py_module.TS == RIG.Ts and py_module.U_MAX == RIG.u_max
    assert py_module.Q == RIG.q and py_module.A == RIG.a and py_module.COUNTS_AT_ZERO == ZERO


def _load_python(spec, folder, name):
    path = folder / f"{name}.py"
    path.write_text(export_files(spec, "python", name)[f"{name}.py"])
    module_spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(module)
    return module


NO_LIMIT = RIG.replace(u_max=math.inf, delay=True)
RANDOM_COUNTS = np.random.default_rng(0).integers(-300, 300, size=(1, 200, 2))  # up to 0.9 rad: tens of volts


def test_without_a_voltage_limit_nothing_is_clipped(tmp_path):
    spec = design_controller("C2", rig=NO_LIMIT)
    assert spec.u_max is None and spec.delay
    py = _load_python(spec, tmp_path, "rip_py")
    code = re.sub(r"/\*.*?\*/", "", "".join(export_files(spec, "c").values()), flags=re.DOTALL)
    assert py.U_MAX is None and "U_MAX" not in code
    assert np.abs(_run_counts(py.Controller, RANDOM_COUNTS)).max() > 20
    assert json.loads(spec_to_json(spec))["u_max"] is None and spec_from_json(spec_to_json(spec)) == spec


def test_without_a_voltage_limit_the_c_compiles_and_gives_the_pythons_bits(tmp_path):
    spec = design_controller("C2", rig=NO_LIMIT)
    lib = compile_c(spec, tmp_path)  # -Werror: no unused limit left behind
    py = _load_python(spec, tmp_path, "rip_py")
    u_c = _run_counts(lambda: CController(lib), RANDOM_COUNTS)
    assert np.array_equal(_run_counts(py.Controller, RANDOM_COUNTS), u_c)


def test_the_python_module_and_the_c_give_the_same_bits(py_module, c_lib, counts):
    assert np.array_equal(_run_counts(py_module.Controller, counts), _run_counts(lambda: CController(c_lib), counts))


def test_the_python_module_imports_nothing(spec):
    text = export_files(spec, "python")["ripjax_controller.py"]
    assert not re.search(r"^\s*(import|from)\s", text, re.MULTILINE)


def _matlab_number(text, name):
    return float(re.search(rf"^{name} = ([^;]+);$", text, re.MULTILINE).group(1))


def test_the_matlab_function_has_the_numbers_and_a_balanced_structure(spec):
    files = export_files(spec, "matlab", "rip_m")
    assert sorted(files) == ["rip_m.m", "rip_m_counts.m"]
    text = files["rip_m.m"]
    assert text.startswith("function [u, state] = rip_m(theta1, theta2, state)\n")
    K = re.search(r"^K = \[([^\]]+)\];$", text, re.MULTILINE).group(1)
    assert tuple(float(k) for k in K.split(";")) == spec.K
    assert _matlab_number(text, "TS") == spec.Ts and _matlab_number(text, "A") == spec.a
    code = [line.split("%")[0] for line in text.splitlines()]
    opens = sum(bool(re.match(r"\s*(function|if)\b", line)) for line in code)
    assert opens == sum(line.strip() == "end" for line in code) == 3  # function, the first sample, the clip
    assert "Q = " + repr(spec.q) + ";" in files["rip_m_counts.m"]


@pytest.fixture(scope="module")
def octave():
    exe = shutil.which("octave-cli") or shutil.which("octave")
    if exe is None:
        pytest.skip("Octave is not installed (apt-get install octave): the MATLAB export is checked for structure only")
    return exe


def test_octave_runs_the_matlab_function_to_the_same_voltages(octave, spec, trace, counts, tmp_path):
    for name, text in export_files(spec, "matlab", "rip_m").items():
        (tmp_path / name).write_text(text)
    np.savetxt(tmp_path / "counts.txt", np.concatenate(list(counts), axis=1), fmt="%d")  # S rows, 2 per start
    (tmp_path / "drive.m").write_text(
        "c = load('counts.txt'); u = zeros(rows(c), columns(c) / 2);\n"
        "for j = 1:columns(u)\n  state = [];\n  for k = 1:rows(c)\n"
        "    [u(k, j), state] = rip_m_counts(c(k, 2 * j - 1), c(k, 2 * j), state);\n  end\nend\n"
        "f = fopen('u.txt', 'w'); fprintf(f, '%.17g\\n', u); fclose(f);\n")
    done = subprocess.run([octave, "--no-gui", "--norc", "--quiet", "drive.m"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    u = np.loadtxt(tmp_path / "u.txt").reshape(len(STARTS), -1)  # column-major: start by start
    assert u.shape == trace.u_command.shape, done.stderr  # (Octave 7 may print a spurious error while exiting)
    assert np.abs(u - trace.u_command).max() <= TOL_V


def test_json_round_trip_is_exact_and_checked(spec):
    text = spec_to_json(spec)
    assert spec_from_json(text) == spec
    d = json.loads(text)
    assert d["K"] == list(spec.K) and d["q"] == 2 * math.pi / 2048 and d["u_max"] == 0.6
    from ripjax.errors import InputError

    with pytest.raises(InputError, match="does not follow"):
        spec_from_json(json.dumps({**d, "a": 0.5}))
    with pytest.raises(InputError, match="not a ripjax controller file"):
        spec_from_json("[1, 2]")


def test_every_format_names_the_plant_poles_and_rig(spec):
    assert set(FORMATS) == {"c", "python", "matlab", "json"}
    from ripjax.cli.export import FORMAT_NAMES

    assert set(FORMAT_NAMES) == set(FORMATS)
    for fmt in FORMATS:
        text = "".join(export_files(spec, fmt).values())
        for words in ("qube-servo-2 (model", "C2 (-5, -4.1, -5", "qube-servo-2 at 0.6 V: Ts = 0.002 s"):
            assert words in text, (fmt, words)


# ----------------------------------------------------------------------------------------------
# the sampled loop's linear model, and the designs refused


@pytest.mark.parametrize("delay", [False, True])
def test_the_linear_model_of_the_sampled_loop_follows_the_rig_loop(delay):
    """From a small start, with a practically continuous encoder and no clip, the rig loop's samples are
    ``M^k z_0`` (``z = (x, theta_prev, v_prev[, u_prev])``); a design whose ``M`` has a spectral radius above 1
    grows on the rig too."""
    rig = RigProfile(Ts=RIG.Ts, counts_per_rev=2**40, u_max=math.inf, delay=delay)
    A, B = plant_matrices()
    stable = np.asarray(design_controller("C2", rig=rig).K)
    fast = place(A, B, [-100.0, -110.0, -120.0, -130.0])
    x0 = np.array([0.0, 1e-4, 0.0, 0.0])
    for K, expect_stable in ((stable, True), (fast, False)):
        M = sampled_loop_matrix(A, B, K, rig)
        assert M.shape == ((9, 9) if delay else (8, 8))
        assert (spectral_radius(M) < 1) is expect_stable
        tr = rig_trace(K, x0, rig=rig, t_final=WIRING_T, dt=DT)
        z = np.concatenate([x0, x0[:2], [0.0, 0.0], [0.0] if delay else []])
        pred = []
        for _ in range(tr.t_k.size):
            pred.append(z[:4])
            z = M @ z
        got = tr.x[:: rig.substeps(DT)][: len(pred)]
        if expect_stable:  # the nonlinear terms are ~1e-8 of the state at this size (measured: 5e-8)
            assert np.abs(np.array(pred) - got).max() <= 1e-6 * np.abs(got).max()
        else:
            assert np.abs(got[-1]).max() > 1e3 * np.abs(x0).max() and np.abs(pred[-1]).max() > 1e3 * 1e-4


# ----------------------------------------------------------------------------------------------
# the command


def test_the_command_writes_every_format_and_the_record(tmp_path, spec):
    out = tmp_path / "ctrl"
    r = run_captured(["export", "--poles", "C2", "--params", "qube-servo-2", "--rig", "qube-servo-2", "--u-max", "0.6",
                      "--x-ref", "0.1,0,0,0", "--counts-at-zero", "100,-1024", "--format", "c,python",
                      "--format", "matlab", "--format", "json", "--name", "rip", "--out", out])
    assert r.returncode == 0, r.stderr
    names = {"rip.h", "rip.c", "rip.py", "rip.m", "rip_counts.m", "rip.json", "run.json", "params.toml"}
    assert {p.name for p in out.iterdir()} == names
    assert r.stdout.splitlines()[-1] == f"wrote rip.h, rip.c, rip.py, rip.m, rip_counts.m, rip.json, run.json, " \
                                        f"params.toml to {out}"
    got = spec_from_json((out / "rip.json").read_text())
    assert got.K == spec.K and got.u_max == 0.6 and got.x_ref == X_REF and got.counts_at_zero == ZERO
    rec = json.loads((out / "run.json").read_text())
    assert rec["results"]["controller"]["K"] == list(spec.K) and rec["settings"]["formats"] == ["c", "python",
                                                                                                "matlab", "json"]
    assert (out / "rip.c").read_text() == export_files(got, "c", "rip")["rip.c"]


@pytest.mark.parametrize("argv, message", [
    (["--format", "rust"], "--format must be c, python, matlab or json"),
    (["--format", "c", "--poles", "0.5,-4.1,-5+3j,-5-3j"], "do not stabilise the plant: 0.5 has Re >= 0"),
    (["--format", "c", "--poles", "-100,-110,-120,-130", "--rig", "qube-servo-2"],
     "give a sampled loop that is not stable on this rig"),
    (["--format", "c", "--params", "no_such_plant.toml"], "no_such_plant.toml not found"),
    (["--format", "c", "--poles", "-5000,-5100,-5200,-5300"], "cannot place the poles"),
    (["--format", "c", "--name", "3d"], "--name must be a letter"),
    (["--format", "c", "--counts-at-zero", "1.5,0"], "--counts-at-zero needs two whole numbers"),
    ([], "--format is required: c, python, matlab, json"),
    (["--format", "c", "--poles"], "--poles is required"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, argv, message):
    out = tmp_path / "ctrl"
    args = ["export", "--poles", "C2", *argv, "--out", out]
    if "--poles" in argv:  # its own poles, or (alone at the end) none
        args = ["export", *(argv[:-1] if argv[-1] == "--poles" else argv), "--out", out]
    r = run_captured(args)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert r.stderr.startswith("ripjax export: error: ") and message in r.stderr, r.stderr
    assert list(tmp_path.iterdir()) == []


def test_the_reference_and_the_counts_may_start_with_a_minus():
    from ripjax.cli.app import build_parser
    from ripjax.cli.options import normalise_argv

    argv = normalise_argv(["export", "--x-ref", "-0.1,0,0,0", "--counts-at-zero", "-5,-1024", "--out", "x"])
    args = build_parser().parse_args(argv)
    assert args.x_ref == (-0.1, 0.0, 0.0, 0.0) and args.counts_at_zero == (-5, -1024)


def test_the_worked_examples_c_is_what_export_makes_of_its_fit_and_design(tmp_path):
    """``examples/identify/controller/`` (the exported C of the robust design on the fitted SRV02) is what its
    recorded command makes of the committed fit and design now."""
    import shlex
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    folder = root / "examples" / "identify" / "controller"
    argv = shlex.split(json.loads((folder / "run.json").read_text())["command"])[1:]
    argv[argv.index("--out") + 1] = str(tmp_path / "c")
    r = run_captured(argv, cwd=root)
    assert r.returncode == 0, r.stderr
    same_version = lambda text: re.sub(r"exported by ripjax \S+ ", "exported by ripjax V ", text)  # noqa: E731
    for name in ("ripjax_controller.c", "ripjax_controller.h"):
        assert same_version((tmp_path / "c" / name).read_text()) == same_version((folder / name).read_text()), name
