"""One writer per folder: an OS file lock (``fcntl.flock``) that names its holder.

Runs, studies, evaluations and tunes each hold one while they write, so a second command on the same
folder is refused at once with a message naming the first (its command, pid and start time) instead of
interleaving its writes. The OS releases the lock when its holder exits, however it ends (``kill -9``
too): a stale lock file never blocks anyone.
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import os
from pathlib import Path

__all__ = ["FolderBusyError", "FolderLock", "lock_file", "lock_folder", "LOCK_NAME"]

#: The lock file a folder's writer holds inside it.
LOCK_NAME = ".lock"


class FolderBusyError(RuntimeError):
    """Another process holds the folder's lock."""


class FolderLock:
    """A held lock on the file ``path``; :meth:`release` (or leaving the ``with`` block) frees it, and with
    ``remove`` deletes the lock file too."""

    def __init__(self, handle, path: Path, remove: bool) -> None:
        self._handle, self.path, self._remove = handle, path, remove

    def release(self) -> None:
        if self._handle is None:
            return
        if self._remove:  # while still held: a waiting process then finds the file gone and retries
            Path(self.path).unlink(missing_ok=True)
        self._handle.close()
        self._handle = None

    def __enter__(self) -> "FolderLock":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def lock_file(path: str | Path, holder: str, remove: bool = False, subject: str | Path | None = None) -> FolderLock:
    """Take the lock on the file ``path`` (created if missing) for ``holder`` (e.g. ``"ewip train"``), or
    raise :class:`FolderBusyError` naming the process that holds it. ``remove``: delete the file on release
    (for a lock beside a folder rather than inside it); ``subject``: what the message says is in use (default:
    the folder of a ``.lock``, else ``path``)."""
    path = Path(path)
    if subject is None:
        subject = path.parent if path.name == LOCK_NAME else path
    for _ in range(10):  # the file can be removed by its releasing holder between our open and our lock
        handle = open(path, "a+")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            who = handle.read().strip() or "another process"
            handle.close()
            raise FolderBusyError(f"{subject} is in use by {who}; wait for it to end, or use another folder") from None
        try:
            same = os.path.samestat(os.fstat(handle.fileno()), os.stat(path))
        except FileNotFoundError:
            same = False
        if same:
            break
        handle.close()
    else:  # pragma: no cover - ten releases in a row between open and lock
        raise FolderBusyError(f"{path}: could not take the lock (its holders keep changing)")
    handle.seek(0)
    handle.truncate()
    started = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    handle.write(f"{holder} (pid {os.getpid()}, started {started})")
    handle.flush()
    return FolderLock(handle, path, remove)


def lock_folder(folder: str | Path, holder: str) -> FolderLock:
    """Take ``folder/.lock`` (the folder must exist) for ``holder``; see :func:`lock_file`."""
    return lock_file(Path(folder) / LOCK_NAME, holder)
