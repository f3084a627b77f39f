"""Pole sets as text: ``"-1,-5,-1+3j,-1-3j"``, MATLAB's ``"[-1 -5 -1+3i -1-3i]"``, ``C1``/``C2``, LQR, results.

:func:`parse_poles` turns what a user types into four closed-loop poles (a complex array), and
:func:`format_poles` writes them back in the same syntax, so every result can record a pole set
that parses again.  The accepted forms:

* four numbers in Python's complex syntax, ``i`` allowed for ``j`` (any case; ``-1+i`` is ``-1+1i``),
  separated by commas or semicolons (``"-1, -5, -1+3i, -1-3i"``) or, as in MATLAB, by spaces
  (``"[-1 -5 -1+3i -1-3i]"``: a sign after a space and before a digit starts a new entry, so
  ``-1 - 3i`` is one entry and ``-1 -3i`` two); optional surrounding ``[...]`` or ``(...)``;
  ``a±bj`` stands for the pair ``a+bj, a-bj`` (the compact form of :func:`format_poles`);
  the Unicode minus ``−`` (U+2212) and the dashes a PDF copy produces are read as ``-``; any other
  non-ASCII character is refused by name;
* ``C1`` or ``C2`` (any case): the paper's controllers;
* ``lqr:Q=diag(q1,q2,q3,q4),R=r``: the closed-loop poles of the LQR gain :func:`ripjax.lqr` on the
  linearisation (``Q=q`` alone means ``q`` times the identity; ``Q`` and ``R`` are both required, the
  ``q_i`` must be ``>= 0`` and ``r > 0``; keys in any case and order, spaces ignored);
* ``optimized:NAME``: entry ``NAME`` of an optimisation result file (by default
  ``results/optimized_poles.json``), laid out as
  ``{"unsaturated": {"poles": [[re, im], ...], "K": [...], "u_max": null, ...}, "u_max_10": {...}}``;
* ``optimized``: the one result of a file written by ``ripjax optimize --out FILE`` (``"poles"`` at
  the top level).

Every set must hold four finite poles closed under complex conjugation; every problem is one
:class:`~ripjax.errors.InputError` line.  Unstable sets (``Re >= 0``) parse; :func:`ripjax.place` warns
when it places one.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .errors import InputError, quoted
from .pole_algebra import canonical_order, clip_to_box, merge_reals, split_pair
from .pole_check import C1, C2, check_pole_set

if TYPE_CHECKING:
    import os

    from numpy.typing import ArrayLike

    from .params import Params

__all__ = [
    "DEFAULT_OPTIMIZED_PATH",
    "packaged_optimized_path",
    "NAMED_POLES",
    "PoleSet",
    "parse_poles",
    "parse_lqr_spec",
    "resolve_poles",
    "format_poles",
    "load_optimized",
    "canonical_order",
    "split_pair",
    "merge_reals",
    "clip_to_box",
]

NAMED_POLES = {"C1": C1, "C2": C2}
"""The paper's pole sets by name."""

DEFAULT_OPTIMIZED_PATH = Path("results") / "optimized_poles.json"
"""Where ``optimized:NAME`` looks unless told otherwise (relative to the working directory)."""

_N = 4
_OPTIMIZED = "optimized:"
_LQR = "lqr:"
_EXAMPLE = "e.g. '-1,-5,-1+3j,-1-3j' or '[-1 -5 -1+3i -1-3i]'"

# what a PDF or a word processor puts in place of ASCII signs and spaces
_MINUS = "\u2212\u2012\u2013\ufe63\uff0d"
_PLUS = "\uff0b"
_SPACES = "\u00a0\u2007\u2009\u200a\u202f\u3000"
_TRANSLATE = str.maketrans({**{c: "-" for c in _MINUS}, **{c: "+" for c in _PLUS}, **{c: " " for c in _SPACES}})


class PoleSet(NamedTuple):
    """A parsed pole set: ``label`` for legends, ``slug`` for file names, ``poles`` (4,) complex,
    ``source`` (the text it came from) and ``u_max`` (the voltage limit an optimised set was made
    for, ``None`` otherwise)."""

    label: str
    slug: str
    poles: np.ndarray
    source: str
    u_max: float | None = None


def _check(poles: np.ndarray, text: str) -> np.ndarray:
    """The library's one pole-set validation (:func:`ripjax.place.check_pole_set`: a near-real pole is real)."""
    if poles.shape != (_N,):
        raise InputError(f"expected {_N} poles, got {poles.size} in {quoted(text)}")
    return check_pole_set(poles, _N, quoted(text))


def _normalise(text: str) -> str:
    """ASCII signs and spaces for their Unicode look-alikes; any other non-ASCII character is refused."""
    s = text.translate(_TRANSLATE)
    for k, ch in enumerate(s):
        if ord(ch) > 127 and ch != "±":
            raise InputError(f"unexpected character {ch!r} (U+{ord(ch):04X}) at position {k + 1} in the pole list "
                             f"{quoted(text)}; poles are numbers, {_EXAMPLE}")
    return s


def _number(token: str, text: str) -> complex:
    t = token.replace(" ", "")
    if not t:
        raise InputError(f"empty entry in the pole list {quoted(text)}")
    if re.fullmatch(r"[0-9eE.+\-*()iIjJ]+", t):
        t = re.sub(r"\*?[iIjJ]", "j", t)
        t = re.sub(r"(?<![0-9.])j", "1j", t)  # -1+i -> -1+1j
    try:
        return complex(t)
    except ValueError:
        raise InputError(f"cannot read {quoted(token.strip())} as a number in the pole list {quoted(text)} "
                         f"({_EXAMPLE})") from None


def _entries(token: str, text: str) -> list[complex]:
    """One entry, or two for ``a±bj``."""
    if "±" not in token:
        return [_number(token, text)]
    head, sep, tail = token.partition("±")
    if "±" in tail or not head.strip():
        raise InputError(f"cannot read {quoted(token.strip())} in the pole list {quoted(text)}: '±' pairs are "
                         "written a±bj")
    a, b = _number(head, text), _number(tail, text)
    if b.real != 0 or b.imag == 0:
        raise InputError(f"cannot read {quoted(token.strip())} in the pole list {quoted(text)}: after '±' comes the "
                         "imaginary part, e.g. -1±3j")
    return [a + b, a - b]


def _split_spaces(chunk: str) -> list[str]:
    """MATLAB's rule for a space-separated row: ``-1 -5`` is two entries, ``-1 - 3i`` and ``-1-3i`` one."""
    out: list[str] = []
    pending = False  # the previous piece ended with a binary operator
    for piece in chunk.split():
        if out and (pending or piece in ("+", "-", "±")):
            out[-1] += piece
        else:
            out.append(piece)
        pending = piece[-1] in "+-±"
    return out if out else [""]


def _parse_list(s: str, text: str) -> np.ndarray:
    body = s
    if (s[0], s[-1]) == ("[", "]") or ((s[0], s[-1]) == ("(", ")") and not re.search(r"[()]", s[1:-1])):
        body = s[1:-1]  # a list or tuple: "[-1, -5, -1+3j, -1-3j]"
    tokens = [tok for chunk in re.split(r"[,;]", body) for tok in _split_spaces(chunk)]
    return np.array([p for tok in tokens for p in _entries(tok, text)], dtype=np.complex128)


def _num_text(v: float) -> str:
    t = repr(float(v))
    return t[:-2] if t.endswith(".0") else t


def _lqr_number(text: str, what: str, spec: str) -> float:
    try:
        v = float(text.strip())
    except ValueError:
        raise InputError(f"{what}: cannot read {quoted(text.strip())} as a number in {quoted(spec)} "
                         "(expected e.g. lqr:Q=diag(10,10,1,1),R=1)") from None
    if not np.isfinite(v):
        raise InputError(f"{what} must be finite, got {quoted(text.strip())} in {quoted(spec)}")
    return v


def parse_lqr_spec(text: str) -> tuple[np.ndarray, float, str]:
    """``"lqr:Q=diag(10,10,1,1),R=1"`` -> ``(Q (4, 4), R, label)``; the label is the canonical text.

    Strict: keys ``Q`` and ``R`` once each (any case), ``Q=diag(q1,q2,q3,q4)`` with ``q_i >= 0`` or
    ``Q=q`` (``q`` times the identity), ``R=r`` with ``r > 0``; nothing is evaluated.
    """
    spec = text.strip()
    if spec[: len(_LQR)].lower() != _LQR:
        raise InputError(f"an LQR pole spec starts with 'lqr:', got {quoted(spec)}")
    body = spec[len(_LQR):].replace(" ", "")
    items, depth, cur = [], 0, ""
    for ch in body:
        depth += ch == "("
        depth -= ch == ")"
        if depth < 0:
            raise InputError(f"unbalanced ')' in {quoted(spec)}")
        if ch == "," and depth == 0:
            items.append(cur)
            cur = ""
        else:
            cur += ch
    if depth:
        raise InputError(f"unbalanced '(' in {quoted(spec)}")
    items.append(cur)
    values: dict[str, str] = {}
    for item in items:
        key, eq, value = item.partition("=")
        key = key.upper()
        if not eq or key not in ("Q", "R"):
            raise InputError(f"expected Q=... and R=... in {quoted(spec)}, got {quoted(item)} "
                             "(e.g. lqr:Q=diag(10,10,1,1),R=1)")
        if key in values:
            raise InputError(f"{key} is given twice in {quoted(spec)}")
        values[key] = value
    missing = [k for k in ("Q", "R") if k not in values]
    if missing:
        raise InputError(f"{' and '.join(missing)} missing in {quoted(spec)}; give both, e.g. "
                         "lqr:Q=diag(10,10,1,1),R=1")
    q = values["Q"]
    m = re.fullmatch(r"diag\((.*)\)", q, flags=re.IGNORECASE)
    if m:
        entries = m.group(1).split(",")
        if len(entries) != _N:
            raise InputError(f"Q=diag(...) needs {_N} entries, got {len(entries)} in {quoted(spec)}")
        diag = np.array([_lqr_number(e, "Q", spec) for e in entries])
        q_text = f"diag({','.join(_num_text(v) for v in diag)})"
    else:
        diag = np.full(_N, _lqr_number(q, "Q", spec))
        q_text = _num_text(diag[0])
    if np.any(diag < 0):
        raise InputError(f"Q must be positive semi-definite: its diagonal entries must be >= 0, got {quoted(q)} in "
                         f"{quoted(spec)}")
    r = _lqr_number(values["R"], "R", spec)
    if r <= 0:
        raise InputError(f"R must be > 0, got {quoted(values['R'])} in {quoted(spec)}")
    return np.diag(diag), r, f"lqr:Q={q_text},R={_num_text(r)}"


def read_optimized_file(path: str | os.PathLike[str]) -> dict:
    """The JSON object of an optimisation result file, with a one-line InputError if it is not one."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot read {path} as JSON: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise InputError(f"{path} must hold a JSON object, got {type(data).__name__}")
    return data


def packaged_optimized_path() -> Path | None:
    """The optimised pole sets shipped with ripjax (``ripjax/data/optimized_poles.json``), or ``None``."""
    from importlib import resources

    p = resources.files("ripjax").joinpath("data", "optimized_poles.json")
    return Path(str(p)) if p.is_file() else None


def load_optimized(name: str | None, path: str | os.PathLike[str] | None = None) -> dict:
    """Entry ``name`` of an optimisation result file (default :data:`DEFAULT_OPTIMIZED_PATH`, and the
    copy shipped with the package, :func:`packaged_optimized_path`, when that does not exist: so
    ``optimized:caught`` works after ``pip install`` outside the checkout).

    The file is either a collection (``{"unsaturated": {"poles": ...}, "u_max_10": {...}}``, as
    ``experiments/optimize_poles.py`` writes it) or one result with ``"poles"`` at the top (as
    ``ripjax optimize --out FILE`` writes it); for the latter ``name`` must be ``None``.
    Returns the entry as stored, with ``"poles"`` converted to a (4,) complex array.
    """
    if path is None and not DEFAULT_OPTIMIZED_PATH.is_file() and packaged_optimized_path() is not None:
        path = packaged_optimized_path()
    path = Path(DEFAULT_OPTIMIZED_PATH if path is None else path)
    label = "optimized" if name is None else f"optimized:{name}"
    if not path.is_file():
        raise InputError(f"{label} needs {path}, which does not exist; write one with 'ripjax optimize --out "
                         f"{path}' (or 'python experiments/optimize_poles.py' in the source tree)")
    data = read_optimized_file(path)
    single = "poles" in data
    if name is None:
        if not single:
            raise InputError(f"{path} holds several results {sorted(data)}; pick one with optimized:NAME")
        entry = data
    elif single:
        raise InputError(f"{path} holds a single result (from 'ripjax optimize'); use --poles optimized")
    elif name not in data:
        raise InputError(f"{path} has no entry {name!r}; it has {sorted(data)}")
    else:
        entry = data[name]
    try:
        poles = np.array([complex(float(re_), float(im)) for re_, im in entry["poles"]], dtype=np.complex128)
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{path}: {label} must hold 'poles' as a list of [re, im] pairs") from None
    out = dict(entry)
    out["poles"] = _check(poles, f"{path}:{label}")
    return out


def resolve_poles(text: str, *, optimized_path: str | os.PathLike[str] | None = None, index: int = 1,
                  params: Params | None = None) -> PoleSet:
    """Parse ``text`` (see the module docstring) into a :class:`PoleSet`.

    ``index`` numbers free-form pole lists in file names (``poles1``, ``poles2``, ...); ``params``
    (default Table 1) is the plant an ``lqr:`` spec is solved on.
    """
    if not isinstance(text, str):
        raise InputError(f"poles must be given as text, got {type(text).__name__}")
    s = _normalise(text).strip()
    if not s:
        raise InputError("empty pole set; give e.g. C1, C2, optimized:unsaturated or '-1,-5,-1+3j,-1-3j'")
    if s.upper() in NAMED_POLES:
        name = s.upper()
        return PoleSet(name, name, np.array(NAMED_POLES[name], dtype=np.complex128), text)
    if s.lower().startswith(_LQR):
        from .interop import lqr
        from .params import PAPER_PARAMS

        Q, R, label = parse_lqr_spec(s)
        _, poles = lqr(Q, R, PAPER_PARAMS if params is None else params)
        slug = re.sub(r"[^A-Za-z0-9.-]+", "_", label).strip("_")
        return PoleSet(label, slug, _check(poles, label), text)
    if s.lower() == "optimized" or s.lower().startswith(_OPTIMIZED):
        name = None if s.lower() == "optimized" else s[len(_OPTIMIZED):].strip()
        if name == "":
            raise InputError("optimized: needs an entry name, e.g. optimized:unsaturated or optimized:u_max_10")
        entry = load_optimized(name, optimized_path)
        u_max = entry.get("u_max")
        u_max = None if u_max is None else float(u_max)
        if name is None:
            return PoleSet("optimized", "optimized", entry["poles"], text, u_max)
        slug = "optimized_" + re.sub(r"[^A-Za-z0-9_.-]", "_", name)
        return PoleSet(f"optimized:{name}", slug, entry["poles"], text, u_max)
    if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(:.*)?", s) and not re.fullmatch(r"[iIjJ]|nan|inf", s, re.IGNORECASE):
        raise InputError(f"unknown pole set {quoted(text.strip())}; expected C1, C2, lqr:Q=diag(...),R=..., "
                         f"optimized:NAME or four poles, {_EXAMPLE}")
    poles = _parse_list(s, text)
    if poles.size > _N and re.search(r"\s[+-]\S", s):
        raise InputError(f"expected {_N} poles, got {poles.size} in {quoted(text)}: in a space-separated list a sign "
                         "after a space starts a new entry (as in MATLAB), so write -1+3i or -1 + 3i, not -1 +3i")
    poles = _check(poles, text)
    label = format_poles(poles, compact=True)
    for name, ref in NAMED_POLES.items():
        if np.allclose(np.sort_complex(poles), np.sort_complex(ref), rtol=0, atol=1e-12):
            label += f" (= {name})"
    return PoleSet(label, f"poles{index}", poles, text)


def parse_poles(text: str, *, optimized_path: str | os.PathLike[str] | None = None,
                params: Params | None = None) -> np.ndarray:
    """The four poles of ``text`` as a complex array (see the module docstring for the forms).

    Example:
        >>> from ripjax.poles import parse_poles
        >>> parse_poles("-1, -5, -1+3i, -1-3i")
        array([-1.+0.j, -5.+0.j, -1.+3.j, -1.-3.j])
        >>> parse_poles("[-1 -5 -1+3i -1-3i]")
        array([-1.+0.j, -5.+0.j, -1.+3.j, -1.-3.j])
    """
    return resolve_poles(text, optimized_path=optimized_path, params=params).poles


def _fmt(p: complex) -> str:
    re_, im = float(np.real(p)), float(np.imag(p))
    if im == 0.0:
        return f"{re_:g}"
    return f"{re_:g}{im:+g}j"


def format_poles(poles: ArrayLike, *, compact: bool = False) -> str:
    """Poles as text that :func:`parse_poles` reads back: ``"-1,-5,-1+3j,-1-3j"``.

    ``compact=True`` writes conjugate pairs once, as ``"-1, -5, -1±3j"`` (for legends), with ``%g``
    (6 significant digits): it parses back to that precision.  Otherwise ``repr`` precision is kept so
    that the text round-trips exactly.
    """
    p = np.asarray(poles, dtype=np.complex128).ravel()
    if not compact:
        return ",".join(_exact(z) for z in p)
    out, done = [], [False] * p.size
    for i, z in enumerate(p):
        if done[i]:
            continue
        done[i] = True
        if z.imag != 0:
            for j in range(i + 1, p.size):
                if not done[j] and np.isclose(p[j], np.conj(z)):
                    done[j] = True
                    out.append(f"{z.real:g}±{abs(z.imag):g}j")
                    break
            else:
                out.append(_fmt(z))
        else:
            out.append(f"{z.real:g}")
    return ", ".join(out)


def _exact(z: complex) -> str:
    re_, im = repr(float(z.real)), float(z.imag)
    if im == 0.0:
        return re_
    return f"{re_}{'+' if im >= 0 else '-'}{repr(abs(im))}j"
