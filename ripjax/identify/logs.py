"""The log format of ``ripjax identify`` (issue 21): what a rig recorded, as a small CSV.

One header line naming the columns, then one row per sample; ``#`` lines (anywhere) are comments::

    # qube-servo-2, chirp 0.2-4 Hz then free swing, recorded 2026-12-18
    t,u,x1,x2
    0.000,0.0,0.0,3.14159265
    0.001,0.0627,0.0,3.14159265
    ...

A file whose name ends in ``.gz`` is read (and written) gzip'd.

* ``t`` (s): the sample time, strictly increasing (uniform or not);
* ``u`` (V): the voltage commanded over the sample that starts at ``t`` (held until the next row's ``t``;
  the last row's ``u`` is not used);
* ``x1``, ``x2`` (rad): the arm and pendulum angles as the encoders read them at ``t`` (``x2 = 0``
  upright, ``pi`` hanging), or encoder counts with ``counts_per_rev`` (then ``angle = 2 pi counts /
  counts_per_rev``).

The four columns may come in any order; no other column is accepted.  Every problem with a file is one
:class:`~ripjax.errors.InputError` line naming the file and, where there is one, the line number.
"""

from __future__ import annotations

import gzip
import math
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..errors import InputError, quoted

if TYPE_CHECKING:
    import os
    from collections.abc import Iterable

    from numpy.typing import ArrayLike

__all__ = ["COLUMNS", "Log", "read_log", "read_sequence", "write_log", "log_from_arrays", "MAX_LOG_BYTES"]

COLUMNS = ("t", "u", "x1", "x2")
"""The columns of a log, in the order :func:`write_log` writes them."""

MAX_LOG_BYTES = 256 << 20
"""The largest log read (256 MiB: hours at 1 kHz)."""


class Log(NamedTuple):
    """One experiment: ``t`` (N,) s, ``u`` (N,) V held over ``[t_k, t_{k+1})``, ``x1``, ``x2`` (N,) rad as
    measured; ``name`` says where it came from (in errors and reports)."""

    t: np.ndarray
    u: np.ndarray
    x1: np.ndarray
    x2: np.ndarray
    name: str = "log"

    @property
    def n(self) -> int:
        return int(self.t.size)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def _check_counts(counts_per_rev):
    if counts_per_rev is None:
        return None
    if isinstance(counts_per_rev, bool) or not isinstance(counts_per_rev, int | np.integer) or counts_per_rev < 1:
        raise InputError(f"counts_per_rev must be a whole number >= 1, got {quoted(counts_per_rev)}")
    return int(counts_per_rev)


def log_from_arrays(t: ArrayLike, u: ArrayLike, x1: ArrayLike, x2: ArrayLike, name: str = "log") -> Log:
    """A checked :class:`Log` from arrays (the checks of :func:`read_log`, without line numbers)."""
    arrays = []
    for what, a in (("t", t), ("u", u), ("x1", x1), ("x2", x2)):
        a = np.asarray(a, dtype=np.float64)
        if a.ndim != 1:
            raise InputError(f"{name}: {what} must be one column (1-D), got shape {a.shape}")
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise InputError(f"{name}: {what} must be finite, got {a[bad[0]]!r} at sample {bad[0]}")
        arrays.append(a)
    if len({a.size for a in arrays}) != 1:
        raise InputError(f"{name}: t, u, x1, x2 must have the same length, got {[a.size for a in arrays]}")
    t = arrays[0]
    if t.size < 2:
        raise InputError(f"{name}: a log needs at least 2 samples, got {t.size}")
    step = np.diff(t)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        k = bad[0] + 1
        raise InputError(f"{name}: the time t must increase, got t = {t[k]!r} after {t[k - 1]!r} at sample {k}")
    return Log(*arrays, name=name)


def read_log(path: str | os.PathLike[str], counts_per_rev: int | None = None) -> Log:
    """Read a log (see the module docstring); angles in counts with ``counts_per_rev``.

    Raises:
        InputError: one line, with the line number where there is one: the file missing or unreadable; no
            header; a missing, unknown or repeated column; a row with the wrong number of fields; a value that is
            not a number or not finite; a time that does not increase; fewer than 2 samples.

    Example:
        >>> import tempfile, os
        >>> from ripjax.identify import read_log
        >>> path = os.path.join(tempfile.mkdtemp(), "tiny.csv")
        >>> _ = open(path, "w").write("# two samples\\nt,u,x1,x2\\n0,0.5,0,3.14\\n0.001,0.5,0.001,3.14\\n")
        >>> read_log(path).u.tolist()
        [0.5, 0.5]
    """
    counts = _check_counts(counts_per_rev)
    name = str(path)
    col = _read_columns(path, COLUMNS, COLUMNS)
    if counts is not None:
        scale = 2.0 * math.pi / counts
        col["x1"], col["x2"] = col["x1"] * scale, col["x2"] * scale
    return Log(col["t"], col["u"], col["x1"], col["x2"], name=name)


def read_sequence(path: str | os.PathLike[str]) -> tuple:
    """``(t, u)`` of a voltage sequence: a file of the log format with the columns ``t,u`` (what ``ripjax excite``
    writes without ``--simulate``) or a whole log (its ``x1, x2`` are ignored); the checks of :func:`read_log`."""
    col = _read_columns(path, ("t", "u"), COLUMNS)
    return col["t"], col["u"]


def _read_columns(path, required, allowed) -> dict:
    p = Path(path)
    name = str(path)
    if not p.is_file():
        raise InputError(f"log {name} not found or not a file")
    try:
        with (gzip.open(p, "rb") if p.suffix == ".gz" else open(p, "rb")) as fh:
            raw = fh.read(MAX_LOG_BYTES + 1)
    except (OSError, EOFError, zlib.error) as exc:
        raise InputError(f"cannot read log {name}: {getattr(exc, 'strerror', None) or exc}") from None
    if len(raw) > MAX_LOG_BYTES:
        raise InputError(f"log {name} is larger than {MAX_LOG_BYTES >> 20} MiB")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"log {name} is not UTF-8 text: {exc.reason} at byte {exc.start}") from None
    header, rows = None, []
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        fields = [f.strip() for f in s.split(",")]
        if header is None:
            header = _read_header(name, lineno, fields, required, allowed)
            continue
        if len(fields) != len(header):
            raise InputError(f"{name}, line {lineno}: expected {len(header)} values ({','.join(header)}), "
                             f"got {len(fields)}: {quoted(s, 80)}")
        values = []
        for col, f in zip(header, fields, strict=True):
            try:
                v = float(f)
            except ValueError:
                raise InputError(f"{name}, line {lineno}: {col} must be a number, got {quoted(f, 40)}") from None
            if not math.isfinite(v):
                raise InputError(f"{name}, line {lineno}: {col} must be finite, got {f}")
            values.append(v)
        if rows and values[header.index("t")] <= rows[-1][0][header.index("t")]:
            raise InputError(f"{name}, line {lineno}: the time t must increase, got {values[header.index('t')]!r} "
                             f"after {rows[-1][0][header.index('t')]!r} (line {rows[-1][1]})")
        rows.append((values, lineno))
    if header is None:
        raise InputError(f"log {name} has no header line; expected the columns {','.join(required)}")
    if len(rows) < 2:
        raise InputError(f"log {name}: a log needs at least 2 samples, got {len(rows)}")
    data = np.array([r[0] for r in rows], dtype=np.float64)
    return {c: data[:, header.index(c)] for c in header}


def _read_header(name, lineno, fields, required=COLUMNS, allowed=COLUMNS) -> list:
    seen = set()
    for f in fields:
        if f not in allowed:
            what = "a number" if _is_number(f) else f"column {quoted(f, 40)}"
            raise InputError(f"{name}, line {lineno}: unknown {what} in the header; expected the columns "
                             f"{','.join(required)} (in any order, nothing else)")
        if f in seen:
            raise InputError(f"{name}, line {lineno}: column {f} appears twice in the header")
        seen.add(f)
    missing = [c for c in required if c not in seen]
    if missing:
        raise InputError(f"{name}, line {lineno}: missing column(s) {','.join(missing)}; expected the columns "
                         f"{','.join(required)}")
    return fields


def _is_number(text) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def write_log(path: str | os.PathLike[str], log: Log, comments: Iterable[str] = (), counts_per_rev: int | None = None,
              digits: int = 10, gz: bool | None = None) -> Path:
    """Write ``log`` in the format of the module docstring (``#`` lines first from ``comments``; gzip'd when
    ``path`` ends in ``.gz`` or ``gz`` is true, which :func:`read_log` reads too); with
    ``counts_per_rev`` the angles as whole encoder counts (``round(angle counts_per_rev / 2 pi)``)."""
    counts = _check_counts(counts_per_rev)
    lines = [f"# {c}" for text in comments for c in str(text).splitlines()]
    lines.append(",".join(COLUMNS))
    if counts is None:
        x1, x2 = (f"{v:.{digits}g}" for v in log.x1), (f"{v:.{digits}g}" for v in log.x2)
        angles = zip(x1, x2, strict=True)
    else:
        c = counts / (2.0 * math.pi)
        angles = ((str(int(a)), str(int(b))) for a, b in zip(np.round(log.x1 * c), np.round(log.x2 * c), strict=True))
    for t, u, (a, b) in zip(log.t, log.u, angles, strict=True):
        lines.append(f"{t:.{digits}g},{u:.{digits}g},{a},{b}")
    p = Path(path)
    data = ("\n".join(lines) + "\n").encode()
    p.write_bytes(gzip.compress(data, mtime=0) if (p.suffix == ".gz" if gz is None else gz) else data)
    return p
