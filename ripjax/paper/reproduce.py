"""The paper's reproduction as data: both experiments, the linearisation check, responses, claims.

:func:`compute_reproduction` runs everything and returns a :class:`Reproduction`; :func:`write_data`
writes its data files into a folder:

* ``linearization_check.csv``: every printed entry of eqs. (17)-(18) and the eigenvalues beside ripjax;
* ``experiment1_mp.csv``, ``experiment2_mp.csv``: MP for the 21 starts, C1 and C2;
* ``summary.json``: the measured numbers, the settings they were made with, and the paper's claims as
  records ``{claim, paper_value, ripjax_value, agrees, note}`` (:class:`Claim`);
* ``paper_vs_ripjax.md``: the claim records rendered as a Markdown table (for reading; nothing parses it).

This layer draws nothing: Figs. 11-14 are drawn from a :class:`Reproduction` by
:mod:`ripjax.viz.paper_figures`; ``ripjax.cli.reproduce.write_reproduction`` writes data and figures
(what ``ripjax reproduce`` does).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import platform
from pathlib import Path
from typing import TYPE_CHECKING

import jax
import numpy as np

from .._version import version
from ..linearize import controllability_rank, linearize, open_loop_poles
from ..metrics import FAIL_ANGLE, axis_grid, axis_states, reach_from_mask, settling_seconds, verdicts
from ..params import PAPER_PARAMS, Params
from ..trajectory import Trajectory, simulate
from . import printed as paper
from .experiments import ExperimentResult, paper_gains, run_experiment

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

__all__ = [
    "RESPONSE_STARTS",
    "RESPONSE_AXES",
    "DATA_FILES",
    "Claim",
    "Reproduction",
    "linearization_rows",
    "paper_claims",
    "claims_markdown",
    "compute_reproduction",
    "write_data",
    "reproduce",
]

RESPONSE_STARTS = (0.3, 0.6)
"""Starts of the response figures: Figs. 12 and 14 captions say 0.3 and 0.6 rad (the text says 0.5
for the right-hand column; the captions are followed)."""

RESPONSE_AXES = {1: "x1", 2: "x2"}
"""The state each experiment (and its response figure) starts from: arm (Fig. 12), pendulum (Fig. 14)."""

DATA_FILES = ("summary.json", "paper_vs_ripjax.md", "linearization_check.csv", "experiment1_mp.csv",
              "experiment2_mp.csv")
"""The files :func:`write_data` writes."""


@dataclasses.dataclass(frozen=True)
class Claim:
    """One claim of the paper beside what ripjax measures.

    ``agrees``: ``True``/``False`` where the paper states something ripjax can check, ``None`` for a
    measurement the paper does not make (then ``paper_value`` is ``"—"``).  ``note`` says how the
    verdict was reached (the tolerance) or why it differs.
    """

    claim: str
    paper_value: str
    ripjax_value: str
    agrees: bool | None
    note: str = ""

    def __post_init__(self):
        object.__setattr__(self, "agrees", None if self.agrees is None else bool(self.agrees))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass
class Reproduction:
    """Everything the reproduction measured (no figures).

    Attributes:
        settings: versions, precision, machine, plant parameters, ``dt`` and ``t_final``.
        linearization: ``A``, ``B``, open-loop poles, controllability rank and the check of every
            printed number (``rows``: records ``{entry, printed, ripjax, matches, note}``).
        gains: ``{"C1": K1, "C2": K2}``.
        experiments: ``{1: ExperimentResult, 2: ExperimentResult}`` (21 starts each).
        reach: per controller, the boundary along an axis at 1 mrad (x2) / 10 mrad (x1) resolution,
            for the criteria held (MP < pi) and caught (held and settled at t_f).
        responses: ``{1: {name: [Trajectory per start]}, 2: {...}}`` from :data:`RESPONSE_STARTS`.
        settling: 2 % settling time (s, or ``None``: not settled) per ``exp{n}_{name}_{start}``.
        claims: the paper's claims beside the measurements (:class:`Claim`).
    """

    settings: dict
    linearization: dict
    gains: dict
    experiments: dict
    reach: dict
    responses: dict
    settling: dict
    claims: list = dataclasses.field(default_factory=list)

    def summary(self) -> dict:
        """The JSON-ready record written as ``summary.json``."""
        out = dict(self.settings)
        out["linearization"] = self.linearization
        out["gains"] = {n: np.asarray(k, dtype=float).tolist() for n, k in self.gains.items()}
        for number, res in self.experiments.items():
            out[f"experiment{number}"] = {
                "axis": res.axis,
                "angles": res.angles.tolist(),
                "mp": {n: np.asarray(v).round(6).tolist() for n, v in res.mp.items()},
                "failed_starts": {n: res.failures(n).tolist() for n in res.mp},
                "caught_range_on_grid": {n: res.caught_range(n) for n in res.mp},
            }
        out["reach"] = self.reach
        out["responses"] = {
            str(number): {
                "axis": RESPONSE_AXES[number],
                "starts": list(RESPONSE_STARTS),
                "runs": {n: [_run_record(tr) for tr in runs] for n, runs in by_name.items()},
            }
            for number, by_name in self.responses.items()
        }
        out["settling_time_2pct_s"] = self.settling
        out["claims"] = [c.to_dict() for c in self.claims]
        return out


def _run_record(tr: Trajectory) -> dict:
    x = np.asarray(tr.x)
    ev = float(tr.event_time)
    return {"verdict": ["held", "fell", "blew up"][int(tr.verdict)], "mp_rad": float(tr.mp),
            "event_time_s": None if math.isnan(ev) else ev, "peak_abs_u_V": float(np.abs(np.asarray(tr.u)).max()),
            "arm_travel_rad": float(np.abs(x[:, 0]).max())}


def linearization_rows(params: Params = PAPER_PARAMS) -> list:
    """One record per printed number of eqs. (17)-(18) and the eigenvalues:
    ``{entry, printed, ripjax, matches, note}`` (eigenvalues as complex numbers)."""
    A, B, _, _ = linearize(params)
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64).ravel()
    rows = []

    def row(entry, printed, value, ok, note=""):
        rows.append({"entry": entry, "printed": printed, "ripjax": value, "matches": bool(ok), "note": note})

    for i in range(4):
        for j in range(4):
            dec = int(paper.PRINTED_A_DECIMALS[i, j])
            printed = float(paper.PRINTED_A[i, j])
            ok = abs(round(A[i, j], dec) - printed) < 0.6 * 10.0**-dec
            misprint = (i, j) in paper.MISPRINTED_ENTRIES
            note = "misprint in eq. (17); evidence in docs/reproduction.md" if misprint else ""
            row(f"A[{i + 1},{j + 1}]", printed, round(A[i, j], 6) + 0.0, ok, note)
    for i in range(4):
        row(f"B[{i + 1}]", float(paper.PRINTED_B[i]), round(B[i], 6),
            abs(round(B[i], 4) - paper.PRINTED_B[i]) < 0.6e-4)
    eig = open_loop_poles(params)
    for p in paper.PRINTED_EIGENVALUES:
        k = int(np.argmin(np.abs(eig - p)))
        ok = abs(eig[k].real - p.real) < 0.6e-4 and abs(eig[k].imag - p.imag) < 0.6e-4
        row("eig(A)", complex(p), complex(np.round(eig[k], 6)), ok)
    return rows


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            names = [ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")]
        if names:
            return f"{names[0]} ({os.cpu_count()} cores)"
    except OSError:
        pass
    return f"{platform.machine()} ({os.cpu_count()} cores)"


def _json_number(v):
    if isinstance(v, complex):
        return [v.real, v.imag]
    return v


def _linearization(params: Params) -> dict:
    rows = linearization_rows(params)
    A, B, _, _ = linearize(params)
    return {
        "A": np.asarray(A, dtype=float).round(6).tolist(),
        "B": np.asarray(B, dtype=float).ravel().round(6).tolist(),
        "open_loop_poles": [[float(p.real), float(p.imag)] for p in open_loop_poles(params)],
        "controllability_rank": controllability_rank(A, B),
        "printed_entries_checked": len(rows),
        "printed_entries_matching": int(sum(r["matches"] for r in rows)),
        "mismatches": [r["entry"] for r in rows if not r["matches"]],
        "rows": [{k: _json_number(v) for k, v in r.items()} for r in rows],
    }


def _responses(gains: dict, params: Params, t_final: float, dt: float):
    """Trajectories of Figs. 12 and 14 (one batched ``simulate`` per controller and figure) and settling."""
    responses, settle = {}, {}
    for number, axis in RESPONSE_AXES.items():
        responses[number] = {}
        for name, K in gains.items():
            tr = simulate(K, axis_states(axis, RESPONSE_STARTS), params=params, t_final=t_final, dt=dt)
            t = np.asarray(tr.t)
            runs = []
            for k, d in enumerate(RESPONSE_STARTS):
                one = Trajectory(t, np.asarray(tr.x[k]), np.asarray(tr.u[k]), np.asarray(tr.verdict[k]),
                                 np.asarray(tr.event_time[k]), np.asarray(tr.mp[k]), np.asarray(tr.settling_time[k]))
                runs.append(one)
                settle[f"exp{number}_{name}_{d}"] = settling_seconds(one.settling_time)
            responses[number][name] = runs
    return responses, settle


def compute_reproduction(*, params: Params = PAPER_PARAMS, dt: float = 1e-3, t_final: float = 5.0,
                         progress: Callable[[str], None] | None = None) -> Reproduction:
    """Run the whole reproduction and return it as data (five ``progress(message)`` steps)."""
    step = progress or (lambda msg: None)
    settings = {
        "ripjax_version": version(),
        "jax_version": jax.__version__,
        "precision": "float64" if jax.config.jax_enable_x64 else "float32",
        "machine": _cpu_name(),
        "params": params.to_dict(),
        "dt": dt,
        "t_final": t_final,
    }
    step("linearisation check")
    lin = _linearization(params)
    gains = paper_gains(params)
    experiments = {}
    for number in (1, 2):
        step(f"experiment {number}: 21 starts x 2 controllers")
        experiments[number] = run_experiment(number, gains, params=params, t_final=t_final, dt=dt)

    step("boundaries at 1 mrad resolution")
    reach = {n: _reaches(K, params, t_final, dt) for n, K in gains.items()}

    step("responses (Figs. 12 and 14)")
    responses, settle = _responses(gains, params, t_final, dt)
    rep = Reproduction(settings, lin, gains, experiments, reach, responses, settle)
    rep.claims = paper_claims(rep)
    return rep


def _reaches(K, params: Params, t_final: float, dt: float) -> dict:
    """The five axis reaches of one controller (``x2`` to 1.5 rad at 1 mrad, ``x1`` to pi at 10 mrad; held
    and caught; held at 10 V) on the grids of :func:`~ripjax.metrics.axis_reach`, from two batched
    verdicts calls instead of five: held and caught of both axes come from one run of every start."""
    (d2, x2), (d1, x1) = axis_grid("x2", 1.5, 1e-3), axis_grid("x1", math.pi, 1e-2)
    cuts = np.cumsum([0, len(d2), len(d2), len(d1), len(d1)])
    v = verdicts(K, np.concatenate([x2, x1]), params=params, t_final=t_final, dt=dt)
    held, caught = np.asarray(v.held), np.asarray(v.caught)

    def reach(ok, first, d):
        return reach_from_mask(ok[cuts[first]:cuts[first + 1]], ok[cuts[first + 1]:cuts[first + 2]], d)

    v10 = verdicts(K, x2, params=params, t_final=t_final, dt=dt, u_max=10.0)
    return {"x2": reach(held, 0, d2), "x2_u_max_10": reach(np.asarray(v10.held), 0, d2), "x1": reach(held, 2, d1),
            "x2_caught": reach(caught, 0, d2), "x1_caught": reach(caught, 2, d1)}


def _mp_at(res: ExperimentResult, name: str, d: float) -> float:
    return float(res.mp[name][int(np.argmin(np.abs(res.angles - d)))])


def _fails_text(res: ExperimentResult, name: str) -> str:
    f = res.failures(name)
    pos = np.sort(f[f > 0])
    if f.size == 0:
        return "none"
    return f"±{pos[0]:.1f} and beyond" if pos.size else ", ".join(f"{v:g}" for v in f)


def _settle_text(v) -> str:
    return "not settled" if v is None else f"{v:.2f} s"


def paper_claims(rep: Reproduction) -> list:
    """The paper's claims about its linearisation and experiments, each checked against ``rep``."""
    lin = rep.linearization
    e1, e2 = rep.experiments[1], rep.experiments[2]
    r, st = rep.reach, rep.settling
    eig_ok = all(row["matches"] for row in lin["rows"] if row["entry"] == "eig(A)")
    poles = ", ".join(f"{re:.4f}{im:+.4f}i" if abs(im) > 1e-9 else f"{re:.4f}" for re, im in lin["open_loop_poles"])
    misprinted = {f"A[{i + 1},{j + 1}]" for i, j in paper.MISPRINTED_ENTRIES}
    a41 = lin["A"][3][0]
    c1_03, c2_03 = _mp_at(e1, "C1", 0.3), _mp_at(e1, "C2", 0.3)
    c1_1, c2_1 = _mp_at(e1, "C1", 1.0), _mp_at(e1, "C2", 1.0)
    s = [st["exp1_C1_0.3"], st["exp1_C2_0.3"]]
    settle_ok = None not in s and all(3.0 <= v <= 5.0 for v in s) and abs(s[0] - s[1]) <= 0.5
    claims = [
        Claim("Open-loop poles eig(A) (after eq. 19)", "-9.4328, 8.9784, -0.3069 ± 3.3250i", poles, eig_ok,
              "compared at the printed 4 decimals"),
        Claim("A[4,1] in eq. (17)", "-10.6959", f"{a41:.4f}", abs(a41 - paper.PRINTED_A[3, 0]) < 1e-4,
              "misprint in the paper: the printed eigenvalues, the column ratios and the equations all give "
              "-20.6959"),
        Claim("All printed numbers of eqs. (17)-(18) and eig(A)", f"{lin['printed_entries_checked']} numbers",
              f"{lin['printed_entries_matching']} of {lin['printed_entries_checked']} match at the printed precision "
              f"(mismatch: {', '.join(lin['mismatches']) or 'none'})",
              set(lin["mismatches"]) <= misprinted, "every number matches except the misprint above"),
        Claim("rank [B AB A²B A³B] = 4", "4", str(lin["controllability_rank"]), lin["controllability_rank"] == 4),
        Claim("Exp. 1: both controllers hold every arm start in [-1, 1] rad (Fig. 11)", "no failures shown",
              f"C1 fails: {_fails_text(e1, 'C1')}; C2 fails: {_fails_text(e1, 'C2')}; max MP C1 "
              f"{e1.mp['C1'].max():.3f}, C2 {e1.mp['C2'].max():.3f} rad",
              e1.failures("C1").size == 0 and e1.failures("C2").size == 0),
        Claim("Exp. 1: MP grows with the start angle, faster with C2 than C1", "C2 grows faster",
              f"MP(d = 1): C1 {c1_1:.3f}, C2 {c2_1:.3f} rad", c2_1 > c1_1),
        Claim("Exp. 1, d = 0.3 (Fig. 12 left): pendulum peak 0.03 rad with C1, much lower with C2",
              "C1 0.03, C2 < C1", f"C1 {c1_03:.4f}, C2 {c2_03:.4f} rad",
              abs(c1_03 - 0.03) <= 0.005 and c2_03 < c1_03,
              "the paragraph also swaps the captions' colours and contradicts the row above"),
        Claim("Exp. 1, right column: pendulum peak larger with C1 than with C2", "C1 > C2",
              f"d = 0.5: C1 {_mp_at(e1, 'C1', 0.5):.4f}, C2 {_mp_at(e1, 'C2', 0.5):.4f}; "
              f"d = 0.6: C1 {_mp_at(e1, 'C1', 0.6):.4f}, C2 {_mp_at(e1, 'C2', 0.6):.4f} rad",
              _mp_at(e1, "C1", 0.5) > _mp_at(e1, "C2", 0.5) and _mp_at(e1, "C1", 0.6) > _mp_at(e1, "C2", 0.6),
              "the same contradiction as the row above"),
        Claim("Settling within about 4 s, the same for both controllers (Fig. 12)", "≈ 4 s, equal",
              f"2 % band, arm start 0.3: C1 {_settle_text(s[0])}, C2 {_settle_text(s[1])}; pendulum start 0.3: "
              f"C1 {_settle_text(st['exp2_C1_0.3'])}, C2 {_settle_text(st['exp2_C2_0.3'])}", settle_ok,
              "agreement means both in [3, 5] s and within 0.5 s of each other; C1's slow poles (-1 ± 3i, -1) "
              "settle later than C2's"),
        Claim("Exp. 2: C1 fails from about ±0.5 rad (Fig. 13)", "MP > 3 from ±0.5",
              f"grid: fails at {_fails_text(e2, 'C1')}; held boundary {r['C1']['x2']:.3f} rad (1 mrad grid)",
              abs(r["C1"]["x2"] - 0.5) < 0.05, "agreement means a boundary within 0.05 rad of the stated value"),
        Claim("Exp. 2: C2 fails from about ±0.6 rad (Fig. 13)", "MP > 3 from ±0.6",
              f"grid: fails at {_fails_text(e2, 'C2')}; held boundary {r['C2']['x2']:.3f} rad",
              abs(r["C2"]["x2"] - 0.6) < 0.05,
              "C2 holds up to 0.8 on the grid (confirmed by scipy DOP853 in the tests)"),
        Claim("(not in the paper) pendulum-axis boundary, caught (held and settled at t_f)", "—",
              f"C1 {r['C1']['x2_caught']:.3f}, C2 {r['C2']['x2_caught']:.3f} rad", None,
              "caught: |x1| ≤ 0.1, |x2| ≤ 0.05, |x3|, |x4| ≤ 0.5 at t_f = 5 s"),
        Claim("(not in the paper) pendulum-axis boundary with the voltage limited to ±10 V", "—",
              f"C1 {r['C1']['x2_u_max_10']:.3f}, C2 {r['C2']['x2_u_max_10']:.3f} rad", None),
        Claim("(not in the paper) arm-axis boundary, held / caught", "—",
              f"held: C1 {r['C1']['x1']:.2f}, C2 {r['C2']['x1']:.2f} rad; caught: C1 {r['C1']['x1_caught']:.2f}, "
              f"C2 {r['C2']['x1_caught']:.2f} rad", None, "searched up to π = 3.14 rad on a 0.01 rad grid"),
    ]
    return claims


def _verdict_word(agrees) -> str:
    return "—" if agrees is None else "agrees" if agrees else "disagrees"


def claims_markdown(claims: Iterable) -> str:
    """The claim records (:class:`Claim` or their dicts) as a Markdown pipe table, the verdict
    (``agrees`` / ``disagrees`` / ``—``) in the last column."""
    lines = ["| claim | paper | ripjax measures | note | verdict |", "|---|---|---|---|---|"]
    for c in claims:
        c = c.to_dict() if isinstance(c, Claim) else c
        cells = [c["claim"], c["paper_value"], c["ripjax_value"], c["note"], _verdict_word(c["agrees"])]
        lines.append("| " + " | ".join(str(v).replace("|", "\\|") for v in cells) + " |")
    return "\n".join(lines) + "\n"


def _write_csv(path: Path, header, rows) -> Path:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return path


def write_data(rep: Reproduction, out_dir: str | os.PathLike[str]) -> list:
    """Write :data:`DATA_FILES` of ``rep`` into ``out_dir`` (created if missing); returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lin_rows = [(r["entry"], r["printed"], r["ripjax"], r["matches"], r["note"]) for r in linearization_rows_of(rep)]
    written = [_write_csv(out / "linearization_check.csv", ["entry", "printed", "ripjax", "matches", "note"], lin_rows)]
    for number, res in rep.experiments.items():
        written.append(_write_csv(
            out / f"experiment{number}_mp.csv",
            ["d_rad", "MP_C1_rad", "MP_C2_rad", "C1_fell", "C2_fell"],
            [(f"{d:.1f}", f"{res.mp['C1'][i]:.6f}", f"{res.mp['C2'][i]:.6f}",
              int(res.mp["C1"][i] >= FAIL_ANGLE), int(res.mp["C2"][i] >= FAIL_ANGLE))
             for i, d in enumerate(res.angles)],
        ))
    (out / "paper_vs_ripjax.md").write_text(claims_markdown(rep.claims))
    (out / "summary.json").write_text(json.dumps(rep.summary(), indent=2))
    return written + [out / "paper_vs_ripjax.md", out / "summary.json"]


def linearization_rows_of(rep: Reproduction) -> list:
    """The linearisation records of ``rep`` with the eigenvalues back as complex numbers."""
    return [{**r, **{k: complex(*r[k]) for k in ("printed", "ripjax") if isinstance(r[k], list)}}
            for r in rep.linearization["rows"]]


def reproduce(out_dir: str | os.PathLike[str], *, params: Params = PAPER_PARAMS, dt: float = 1e-3, t_final: float = 5.0,
              progress: Callable[[str], None] | None = None,
              figures: Callable[[Reproduction, str | os.PathLike[str]], list] | None = None) -> dict:
    """Compute the reproduction, write its data files into ``out_dir`` and return ``summary.json``'s record.

    ``figures``: a callable ``figures(reproduction, out_dir)`` run after the data are written, or
    ``None`` for the data only.  ``ripjax.cli.reproduce.write_reproduction`` passes
    :func:`ripjax.viz.paper_figures.write_figures` (data and Figs. 11-14: what ``ripjax reproduce`` runs);
    the paper layer itself never imports :mod:`ripjax.viz`.
    """
    rep = compute_reproduction(params=params, dt=dt, t_final=t_final, progress=progress)
    write_data(rep, out_dir)
    if figures:
        (progress or (lambda msg: None))("figures (Figs. 11-14)")
        figures(rep, Path(out_dir))
    return rep.summary()
