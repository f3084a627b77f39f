"""Where a command's results go: the whole folder or nothing, and one writer at a time.

* :func:`check_out_folder` checks ``--out`` before any work and writes nothing.
* :class:`FileLock` (``lock.py``) is an ``fcntl.flock`` on the sibling
  ``<out>.lock`` (non-blocking): a second ``ripjax`` command on the same ``--out`` is refused at once
  with the holder's pid.
* :class:`OutputFolder` writes into the sibling ``<out>.tmp-<pid>`` and renames it into place only
  when the command has finished.  With ``--force`` on an existing folder the two are exchanged in one
  ``renameat2(RENAME_EXCHANGE)`` (Linux), then the old one is deleted; where that call is missing the
  old folder is moved aside to ``<out>.old-<pid>`` first and the next run puts it back if the new one
  never arrived.  So a SIGKILL at any point leaves the old or the new complete folder, plus at most a
  stale ``<out>.tmp-<pid>`` that the next command on that ``--out`` removes.  A failed write (full
  disk, I/O error) removes the temporary folder and is reported as one line naming the file.
* ``provenance.py`` says how the results were made: ``record`` writes ``run.json`` and
  ``params.toml``; ``save_figure`` and ``stamp_png`` put the command line and settings into a PNG's
  metadata.  Its names, the lock's and :class:`WriteError` (``errors.py``) are importable from
  here too, as before.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from .. import _testhook
from .errors import WriteError, describe_os_error
from .lock import FileLock
from .options import CLIError
from .provenance import command_line, png_metadata, precision, record, save_figure, stamp_png, write_csv

if TYPE_CHECKING:
    import argparse
    from collections.abc import Iterator
    from typing import Any

__all__ = ["WriteError", "check_out_folder", "check_out_parent", "make_parents", "remove_empty", "FileLock",
           "OutputFolder", "record", "save_figure", "png_metadata", "stamp_png", "write_csv", "describe_os_error",
           "progress_bar", "command_line", "precision"]


# ----------------------------------------------------------------------------------------------
# checks before any work


def _nearest_existing(path: Path) -> Path:
    p = path
    while not os.path.lexists(p):
        if p.parent == p:
            break
        p = p.parent
    return p


def check_out_parent(path: Path, option: str = "--out") -> None:
    """The folder that will hold ``path`` must be (or become) a writable folder."""
    anc = _nearest_existing(path.parent if str(path.parent) else Path("."))
    if not anc.is_dir():
        raise CLIError(f"{option} {path}: {anc} is a file, not a folder")
    if not os.access(anc, os.W_OK | os.X_OK):
        try:
            read_only = bool(os.statvfs(anc).f_flag & os.ST_RDONLY)
        except OSError:
            read_only = False
        why = "a read-only file system" if read_only else "permission denied"
        raise CLIError(f"{option} {path}: cannot write in {anc} ({why})")


def _checkouts() -> list:
    """The source checkout ripjax is imported from (a run inside it, an editable install) and the one pip
    installed it from (``direct_url.json``), where there is one."""
    out = []
    root = Path(os.path.realpath(__file__)).parent.parent.parent  # the folder holding the ripjax package
    if (root / ".git").exists() or (root / "pyproject.toml").is_file():
        out.append(root)
    try:
        from importlib.metadata import distribution
        from urllib.parse import unquote, urlparse

        url = json.loads(distribution("ripjax").read_text("direct_url.json") or "{}").get("url", "")
        if url.startswith("file://"):
            out.append(Path(os.path.realpath(unquote(urlparse(url).path))))
    except Exception:  # no metadata (a plain checkout on sys.path) or an unreadable record: nothing to add
        pass
    return out


def _contains(outer: Path, inner: Path) -> bool:
    return outer == inner or outer in inner.parents


def is_ripjax_output(path: Path) -> bool:
    """A folder that a ripjax command wrote: its ``run.json`` is a JSON object naming a ``ripjax`` command
    and a ``ripjax_version`` (what :func:`record` writes)."""
    f = Path(path) / "run.json"
    try:
        if not f.is_file() or f.stat().st_size > 64 * 2**20:
            return False
        rec = json.loads(f.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return False
    return (isinstance(rec, dict) and isinstance(rec.get("command"), str) and rec["command"].startswith("ripjax")
            and "ripjax_version" in rec)


def _is_protected(path: Path) -> str | None:
    """Why ``--force`` must not replace the non-empty folder ``path`` (None: it may)."""
    real = Path(os.path.realpath(path))
    cwd = Path(os.path.realpath(os.getcwd()))
    if real == Path(real.anchor):
        return "the file system root"
    home = os.environ.get("HOME") or str(Path.home())
    if _contains(real, Path(os.path.realpath(home))):
        return "your home folder or one above it"
    if _contains(real, cwd):
        return "the current folder or one above it"
    for checkout in _checkouts():
        if _contains(real, checkout):
            return f"the ripjax checkout {checkout} or one above it"
    if (real / ".git").exists():
        return "a git checkout"
    if not is_ripjax_output(real):
        return "not a ripjax output (it has no ripjax run.json)"
    return None


def check_out_folder(text: str | os.PathLike[str] | None, force: bool, option: str = "--out") -> Path:
    """``--out DIR``: a folder that is missing, empty, or (with ``--force``) replaceable.  Writes nothing."""
    if text is None or not str(text).strip():
        raise CLIError(f"{option} must name a folder, got {str(text)!r}")
    out = Path(text)
    if os.path.lexists(out) and not out.is_dir():
        raise CLIError(f"{option} must be a folder, got the existing file {out}")
    check_out_parent(out, option)
    if out.is_dir():
        if os.path.ismount(out):
            raise CLIError(f"{option} {out} is a mount point and cannot be replaced as a whole; "
                           "give a folder inside it")
        if any(out.iterdir()):
            if not force:
                raise CLIError(f"{option} {out} already holds results; pass --force to replace them")
            why = _is_protected(out)
            if why:
                raise CLIError(f"{option} {out} is {why}; --force replaces only a folder that a ripjax "
                               "command wrote (one holding its run.json), so give a folder of its own")
    return out


def make_parents(path: Path) -> list:
    """Create the missing folders above ``path``; returns those this call made, outermost first."""
    missing = []
    p = Path(path).parent
    while str(p) not in ("", ".") and not os.path.lexists(p):
        missing.append(p)
        p = p.parent
    created = []
    for d in reversed(missing):
        try:
            os.mkdir(d)
        except FileExistsError:  # made by another process meanwhile: not ours to remove
            continue
        created.append(d)
    return created


def remove_empty(created: list) -> None:
    """Remove again the folders :func:`make_parents` made, innermost first, while they are empty."""
    while created:
        try:
            created.pop().rmdir()
        except OSError:
            break


# ----------------------------------------------------------------------------------------------
# the folder


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2(RENAME_EXCHANGE)``); False where not supported."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _newest_file(root: Path):
    best, best_t = None, -1
    for dirpath, _, names in os.walk(root):
        for n in names:
            p = Path(dirpath) / n
            try:
                t = p.stat().st_mtime_ns
            except OSError:
                continue
            if t >= best_t:
                best, best_t = p, t
    return best


class OutputFolder:
    """``with OutputFolder("s", force) as out:`` write into ``out.path(name)``; on a clean exit the
    folder appears at ``s`` whole, on an exception nothing of this run is left (see the module doc).

    ``check_out_folder`` must have passed; it is checked again under the lock.
    """

    def __init__(self, out: str | os.PathLike[str], force: bool = False):
        self.display = Path(out)
        self.force = force
        self.final = Path(os.path.realpath(out)) if self.display.is_symlink() else self.display
        name, parent = self.final.name, self.final.parent
        self.tmp = parent / f"{name}.tmp-{os.getpid()}"
        self._old = parent / f"{name}.old-{os.getpid()}"
        self.lock = FileLock(parent / f"{name}.lock", self.display)
        self._created: list[Path] = []
        self._current: str | None = None

    # -- writing
    def path(self, name: str) -> Path:
        """Where to write the result ``name`` (inside the temporary folder); names it in errors."""
        self._current = name
        return self.tmp / name

    @contextmanager
    def library_writes(self) -> Iterator[Path]:
        """Around a library call that writes several files itself (errors name the newest one)."""
        self._current = None
        yield self.tmp

    def files(self) -> list:
        return sorted(str(p.relative_to(self.tmp)) for p in self.tmp.rglob("*") if p.is_file())

    # -- context
    def __enter__(self) -> OutputFolder:
        try:
            self._make_parents()
            self.lock.acquire()
            self._recover_siblings()
            check_out_folder(self.display, self.force)
            os.mkdir(self.tmp)
            _testhook.pause("output-tmp")
        except BaseException as exc:
            self._abort()
            if isinstance(exc, OSError) and not isinstance(exc, WriteError):
                raise WriteError(f"cannot write to --out {self.display}: {describe_os_error(exc)}") from exc
            raise
        return self

    def __exit__(self, kind, exc, tb):
        if exc is None:
            try:
                self._commit()
            except BaseException as err:
                self._abort()
                if isinstance(err, OSError):
                    raise WriteError(f"cannot put the results in place at {self.display}: "
                                     f"{describe_os_error(err)}") from err
                raise
            self.lock.release()
            return False
        failed = self._failed_file(exc) if isinstance(exc, OSError) and not isinstance(exc, WriteError) else None
        self._abort()
        if failed is not None:
            raise WriteError(f"cannot write {failed}: {exc.strerror or exc}; --out {self.display} is "
                             "unchanged") from exc
        return False

    # -- steps
    def _make_parents(self) -> None:
        self._created = make_parents(self.final)

    def _recover_siblings(self) -> None:
        """Under the lock every temporary or moved-aside sibling belongs to a run that died."""
        parent, name = self.final.parent, self.final.name
        for entry in os.listdir(parent if str(parent) else "."):
            for tag in (".tmp-", ".old-"):
                if entry.startswith(name + tag) and entry[len(name) + len(tag):].isdigit():
                    stale = parent / entry
                    if tag == ".old-" and not os.path.lexists(self.final):
                        os.rename(stale, self.final)  # died between moving the old aside and the new in
                    else:
                        shutil.rmtree(stale, ignore_errors=True)

    def _commit(self) -> None:
        final = self.final
        if final.is_dir() and any(final.iterdir()):
            if not self.force:  # filled by someone else while we worked (not a ripjax command: the lock)
                raise CLIError(f"--out {self.display} was filled by another program while this command ran; "
                               "nothing was changed")
            if _exchange(self.tmp, final):  # the new folder in place, the old one at self.tmp
                shutil.rmtree(self.tmp, ignore_errors=True)
            else:
                os.rename(final, self._old)
                os.rename(self.tmp, final)
                shutil.rmtree(self._old, ignore_errors=True)
        else:
            os.replace(self.tmp, final)  # onto a missing or empty folder: atomic
        _fsync_dir(final.parent if str(final.parent) else Path("."))

    def _failed_file(self, exc: OSError):
        fname = exc.filename
        if fname is not None:
            text = os.fsdecode(fname)
            if not text.startswith(str(self.tmp)):
                return None  # not one of our outputs (a file that was read): report it as it is
            return str(self.display) + text[len(str(self.tmp)):]
        if self._current is not None:
            return str(self.display / self._current)
        newest = _newest_file(self.tmp) if self.tmp.is_dir() else None
        return str(self.display / newest.relative_to(self.tmp)) if newest else str(self.display)

    def _abort(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)
        if os.path.lexists(self._old) and not os.path.lexists(self.final):
            os.rename(self._old, self.final)  # failed between moving the old folder aside and the new one in
        self.lock.release()
        remove_empty(self._created)


# ----------------------------------------------------------------------------------------------
# what the command tells while it runs


def progress_bar(args: argparse.Namespace, total: int | None = None, desc: str = "", unit: str = "run",
                 leave: bool = False) -> Any:
    """A tqdm bar on stderr: when stderr is a terminal or with --progress, never with --quiet
    (:func:`ripjax.cli.feedback.enabled`)."""
    from tqdm import tqdm

    from .feedback import enabled

    return tqdm(total=total, desc=desc, unit=unit, disable=not enabled(args), leave=leave, dynamic_ncols=True)
