"""Atomic, sealed JSON checkpoints of the pole search.

Writes go to a temporary file in the same folder and are renamed over the target, so a reader sees
either the previous complete checkpoint or the new complete one, never a truncated file, even if the
process is killed mid-write.  :func:`seal` adds a SHA-256 checksum of the content and
:func:`validate_checkpoint` checks it and the whole schema (types, ranges, the consistency of ``step``
with ``history`` and ``best``), so a file that parses but was edited or damaged is refused in one line
instead of being resumed.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import InputError

if TYPE_CHECKING:
    from collections.abc import Sequence

__all__ = ["write_json_atomic", "read_checkpoint", "seal", "validate_checkpoint", "checksum", "MAX_CHECKPOINT_BYTES",
           "MAX_LEAF"]

MAX_CHECKPOINT_BYTES = 256 * 2**20
"""The most a checkpoint read may be (256 MiB; a search's checkpoint holds ~200 bytes per step)."""

MAX_LEAF = 1e30
"""The largest magnitude a number of the search state may have (theta, the optimiser's moments): well inside
float32, so a resumed run never turns one into inf."""


def write_json_atomic(path: str | os.PathLike[str], data: dict) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(data, fh)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the result the usual permissions
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_checkpoint(path: str | os.PathLike[str], required: Sequence[str] = ("settings", "state")) -> dict:
    """Load a checkpoint, with a one-line InputError if it is missing keys, truncated or not JSON."""
    path = Path(path)
    if os.path.lexists(path) and not path.is_file():
        raise InputError(f"checkpoint {path} is not a regular file (a device, a folder or a broken link); delete it or "
                         "start without --resume")
    try:
        with open(path, "rb") as fh:  # bounded: never read without limit (a link to /dev/zero, a huge file)
            raw = fh.read(MAX_CHECKPOINT_BYTES + 1)
    except FileNotFoundError:
        raise InputError(f"no checkpoint to resume at {path}") from None
    except OSError as exc:
        raise InputError(f"cannot read checkpoint {path}: {exc.strerror or exc}") from None
    if len(raw) > MAX_CHECKPOINT_BYTES:
        raise InputError(f"checkpoint {path} is larger than {MAX_CHECKPOINT_BYTES // 2**20} MiB, more than any "
                         "search writes; delete it or start without --resume")
    try:
        data = json.loads(raw.decode("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        why = exc.msg if isinstance(exc, json.JSONDecodeError) else str(exc)
        raise InputError(f"checkpoint {path} is corrupt or truncated ({why[:200]})") from None
    except (ValueError, RecursionError) as exc:  # an integer of more than 4300 digits, nesting too deep
        raise InputError(f"checkpoint {path} is corrupt ({str(exc).splitlines()[0][:200]})") from None
    if not isinstance(data, dict) or any(k not in data for k in required):
        raise InputError(f"checkpoint {path} is corrupt: expected keys {list(required)}")
    return data


def checksum(data: dict) -> str:
    """SHA-256 of the canonical JSON of ``data`` without its ``checksum`` key."""
    body = {k: v for k, v in data.items() if k != "checksum"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, allow_nan=True).encode()).hexdigest()


def seal(data: dict) -> dict:
    """``data`` with its :func:`checksum` added."""
    return {**data, "checksum": checksum(data)}


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _bounded(v) -> bool:
    return _is_num(v) and abs(v) <= MAX_LEAF


def _fraction_or_none(v) -> bool:
    return v is None or (_is_num(v) and 0.0 <= v <= 1.0)


def _theta(v) -> bool:
    return isinstance(v, list) and len(v) == 4 and all(_bounded(t) for t in v)


def _show(v) -> str:
    from ..errors import quoted

    if _is_int(v) and abs(v) >= 10**30:
        return "an integer of over 30 digits"
    return quoted(v, 60)


def validate_checkpoint(data: dict, path: str | os.PathLike[str], *, n_steps: int) -> None:

    """Refuse (one-line :class:`InputError`) a checkpoint whose checksum or schema is wrong.

    Checked: the checksum; ``step`` a whole number in ``[0, n_steps]``; ``wall_s`` finite and >= 0;
    ``history`` a list of ``step + 1`` records numbered 0..step with non-decreasing finite ``wall_s`` and
    fractions in [0, 1] (or null); ``best`` with ``step`` in ``[0, step]``, ``train_hard`` in [0, 1] and a
    4-vector ``theta``; ``state.theta`` a 4-vector and ``state.opt_leaves`` the optimiser's leaves: whole
    numbers in ``[0, n_steps]`` (Adam's step count) or 4-vectors (its moments).  Every number of a
    4-vector within ``+-MAX_LEAF`` (1e30), so that it stays finite in float32.
    """

    def bad(why):
        raise InputError(f"checkpoint {path} is corrupt ({why}); delete it or start without --resume")

    if data.get("checksum") != checksum(data):
        bad("checksum mismatch: the file was edited or damaged")
    step, wall, hist, best, state = (data.get(k) for k in ("step", "wall_s", "history", "best", "state"))
    if not _is_int(step) or not 0 <= step <= n_steps:
        bad(f"step must be a whole number in [0, {n_steps}], got {_show(step)}")
    if not _is_num(wall) or not 0 <= wall <= 1e9:
        bad(f"wall_s must be a number of seconds in [0, 1e9], got {_show(wall)}")
    if not isinstance(hist, list) or len(hist) != step + 1:
        bad(f"history must list {step + 1} records for step {step}, got "
            f"{len(hist) if isinstance(hist, list) else type(hist).__name__}")
    last = 0.0
    for i, h in enumerate(hist):
        if not isinstance(h, dict) or h.get("step") != i:
            bad(f"history record {i} is not the record of step {i}")
        if not _is_num(h.get("wall_s")) or not last <= h["wall_s"] <= 1e9:
            bad(f"history record {i} has a wall_s that is not a number of seconds in [0, 1e9] or decreases")
        last = h["wall_s"]
        if not (_fraction_or_none(h.get("train_hard")) and _fraction_or_none(h.get("validation"))):
            bad(f"history record {i} has a fraction outside [0, 1]")
        if h.get("surrogate") is not None and not _bounded(h["surrogate"]):
            bad(f"history record {i} has a surrogate that is not a finite number within +-{MAX_LEAF:g}")
    if not isinstance(best, dict) or not _is_int(best.get("step")) or not 0 <= best["step"] <= step:
        bad(f"best.step must be a whole number in [0, {step}]")
    if not _is_num(best.get("train_hard")) or not 0.0 <= best["train_hard"] <= 1.0:
        bad(f"best.train_hard must be a fraction in [0, 1], got {_show(best.get('train_hard'))}")
    if not _theta(best.get("theta")):
        bad("best.theta must be 4 finite numbers")
    if not isinstance(state, dict) or not _theta(state.get("theta")) or not isinstance(state.get("opt_leaves"), list):
        bad(f"state must hold theta (4 finite numbers within +-{MAX_LEAF:g}) and opt_leaves (a list)")
    leaves = state["opt_leaves"]
    if len(leaves) > 16:
        bad(f"state.opt_leaves must hold the optimiser's few leaves, got {len(leaves)}")
    for i, leaf in enumerate(leaves):
        if _is_int(leaf):
            if not 0 <= leaf <= n_steps:
                bad(f"state.opt_leaves[{i}] (a step count) must be a whole number in [0, {n_steps}], got {_show(leaf)}")
        elif not _theta(leaf):
            bad(f"state.opt_leaves[{i}] must be a step count or 4 finite numbers within +-{MAX_LEAF:g}, got "
                f"{_show(leaf)}")
