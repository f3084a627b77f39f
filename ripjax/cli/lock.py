"""One writer at a time: :class:`FileLock`, an ``fcntl.flock`` on the sibling ``<out>.lock``
(non-blocking), so a second ``ripjax`` command on the same ``--out`` is refused at once with the holder's pid."""

from __future__ import annotations

import errno
import os
from pathlib import Path

from .errors import CLIError, WriteError

__all__ = ["FileLock"]


class FileLock:
    """A non-blocking ``fcntl.flock`` on ``path`` (the sibling ``<out>.lock``), holding the pid.

    The holder deletes the file when it releases it; a taker checks that the file it locked is still
    the one at ``path`` (else it retries), so deleting it never lets two writers in.
    """

    def __init__(self, path: str | os.PathLike[str], what: object):
        self.path, self.what, self._fd = Path(path), str(what), None

    def acquire(self) -> FileLock:
        import fcntl

        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    os.close(fd)
                    raise
                try:
                    pid = os.read(fd, 32).decode(errors="replace").strip()
                finally:
                    os.close(fd)
                holder = f"pid {pid}" if pid.isdigit() else "another process"
                raise CLIError(f"another ripjax command is writing to {self.what} "
                               f"(lock {self.path} held by {holder})") from None
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # the holder deleted it between our open and our lock: take the new one
        self._fd = fd
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        except OSError as exc:
            self.release()
            raise WriteError(f"cannot write the lock file {self.path}: {exc.strerror}") from exc
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            os.unlink(self.path)
        except OSError:
            pass
        os.close(self._fd)
        self._fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
