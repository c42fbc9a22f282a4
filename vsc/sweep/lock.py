"""One writer per study output folder: a lock file with the holder's host and pid.

A sweep that writes into ``OUT`` first takes ``OUT/.vsc-sweep.lock`` (:class:`OutputLock`):
the file holds ``{"host", "pid", "token", "started"}`` of the holder, and the holder keeps
an exclusive :func:`fcntl.flock` on it for as long as it runs. The kernel drops that lock
when the process ends, even by ``kill -9``, so a second sweep (``--resume``, ``--force``
or a fresh one) is refused with one line naming the holder while it runs, and a lock left
behind by a dead sweep is taken over (with a note naming it). A lock file naming another
host whose flock is free is not taken over (that host's processes cannot be checked from
here, and flock is not reliable on every network file system): the error says which
file to remove once no sweep runs there.

The holder's ``token`` (random, unique per sweep) also names its Parquet parts, so two
writers can never produce the same part name.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from vsc.exceptions import StudyLockedError, StudyOutputError

__all__ = ["LOCK_FILE", "OutputLock", "read_lock"]

#: The lock file of a study output folder.
LOCK_FILE = ".vsc-sweep.lock"


def _running(pid: int) -> bool:
    """Whether process ``pid`` runs on this host."""
    from vsc._output import _running as running  # one definition of "running"

    return running(pid)


def read_lock(out: Path) -> dict[str, Any] | None:
    """The holder recorded in ``out``'s lock file (None if absent or unreadable)."""
    try:
        info = json.loads((Path(out) / LOCK_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return info if isinstance(info, dict) else None


def _holder(info: dict[str, Any] | None) -> str:
    if not info:
        return "another process (the lock file is empty or unreadable)"
    started = info.get("started")
    since = (f", since {time.strftime('%Y-%m-%d %H:%M:%S', time.localtime(started))}"
             if isinstance(started, (int, float)) else "")
    return f"pid {info.get('pid')} on host {info.get('host')}{since}"


class OutputLock:
    """The exclusive right to write into one study output folder.

    Use as a context manager (or :meth:`acquire` / :meth:`release`). The folder must
    exist.

    Args:
        out: The study output folder.
        note: Called with one line when a stale lock is taken over.

    Attributes:
        token: Random hex string unique to this holder (names its part files).
        path: The lock file.
        took_over: The holder of the stale lock taken over, or None.
    """

    def __init__(self, out: Path, note: Callable[[str], None] | None = None):
        self.out = Path(out)
        self.path = self.out / LOCK_FILE
        self.note = note
        self.token = secrets.token_hex(4)
        self.took_over: dict[str, Any] | None = None
        self._fd: int | None = None

    def acquire(self) -> OutputLock:
        """Take the lock.

        Raises:
            StudyLockedError: If another running sweep holds it (naming its host and
                pid), or a lock file of another host is there.
            StudyOutputError: If the lock file cannot be written.
        """
        import fcntl

        for _ in range(20):  # retried only if the file was replaced while we locked it
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise StudyOutputError(self.out, f"cannot create the lock file {LOCK_FILE}: "
                                       f"{exc.strerror or exc}") from exc
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                holder = read_lock(self.out)
                raise StudyLockedError(self.out, f"another sweep writes into it: "
                                       f"{_holder(holder)} holds {self.path}; wait for it "
                                       "to end (or stop it), then --resume", holder) from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if not same:  # its holder removed it between our open and our flock
                os.close(fd)
                continue
            break
        else:  # pragma: no cover - 20 removals in a row
            raise StudyOutputError(self.out, f"cannot take {self.path}: it keeps changing")
        previous = _parse(os.pread(fd, 65536, 0))
        if previous and previous.get("pid") is not None:
            host, pid = previous.get("host"), previous.get("pid")
            if host != socket.gethostname():
                os.close(fd)
                raise StudyLockedError(self.out, f"{self.path} names a sweep of "
                                       f"{_holder(previous)}: vsc cannot check that host's "
                                       "processes; remove the file if no sweep runs there, "
                                       "then --resume", previous)
            if isinstance(pid, int) and _running(pid) and pid != os.getpid():
                # flock is free but the pid runs: a reused pid, or a file system without
                # flock; the pid is trusted (refusing is the safe side).
                os.close(fd)
                raise StudyLockedError(self.out, f"another sweep writes into it: "
                                       f"{_holder(previous)} holds {self.path} (flock not "
                                       "held: if that process is no sweep, remove the file)",
                                       previous)
            self.took_over = previous
            if self.note is not None:
                self.note(f"took over the stale lock of {_holder(previous)} (not running) "
                          f"in {self.out}")
        info = {"host": socket.gethostname(), "pid": os.getpid(), "token": self.token,
                "started": time.time()}
        data = json.dumps(info).encode()
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, data, 0)
            os.fsync(fd)
        except OSError as exc:
            os.close(fd)
            raise StudyOutputError(self.out, f"cannot write the lock file {LOCK_FILE}: "
                                   f"{exc.strerror or exc}") from exc
        self._fd = fd
        return self

    def release(self) -> None:
        """Remove the lock file and drop the lock (nothing if not held)."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            if os.stat(self.path).st_ino == os.fstat(self._fd).st_ino:
                self.path.unlink()
        os.close(self._fd)
        self._fd = None

    @property
    def held(self) -> bool:
        """Whether this object holds the lock."""
        return self._fd is not None

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()


def _parse(data: bytes) -> dict[str, Any] | None:
    try:
        info = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        return None
    return info if isinstance(info, dict) else None
