"""Run folders: where ``vsc simulate`` writes, and the rule that nothing of the user's is lost.

A run is written into a private staging folder next to the output folder and published
by one rename when it is complete, so the output folder holds either the whole new run
or what it held before. Every run folder carries a manifest, :data:`MANIFEST`, listing
the files vsc wrote into it. The rule:

- a missing folder or an empty one is written;
- a folder vsc wrote (its manifest lists everything in it) is replaced only with
  ``--force``;
- anything else (a folder with other files, a file, a symbolic link, the current folder
  or one of its parents, the home folder, ``/``) is never replaced, not even with
  ``--force``.

Staging folders are named ``.<out>.vsc-staging-<pid>-<random>`` and hold a manifest with
the owning process id and host. A run killed while writing (SIGKILL) leaves one behind;
the next run into the same parent folder removes those it can prove are vsc's (the name
pattern, a manifest that lists every file in it, the owner no longer running on this
host), and never anything else.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import shutil
import socket
import tempfile
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from vsc._io import describe_os_error
from vsc._version import __version__
from vsc.exceptions import OutputExistsError, OutputLocationError, OutputNotOursError

#: The manifest of a run folder: JSON with ``files``, ``vsc_version``, ``created``, ...
MANIFEST: str = ".vsc-run.json"

#: The files of a run folder written by vsc versions before the manifest (recognized as
#: vsc's when results.npz is a vsc results file).
LEGACY_FILES: frozenset[str] = frozenset({"results.npz", "fig2.png", "animation.html"})

#: Tries of :meth:`RunFolder.publish` when concurrent runs move the output folder.
_PUBLISH_ATTEMPTS = 3

_STAGING = "vsc-staging"
_OLD = "vsc-old"
_PROBE = "vsc-probe"
_LEFTOVER = re.compile(r"^\.(?P<out>.+)\.(?P<kind>vsc-staging|vsc-old|vsc-probe)-"
                       r"(?P<pid>\d+)-[A-Za-z0-9_]+$")
#: A temporary file of :func:`vsc._io.write_atomic` (``.<name>.<random>.tmp``).
_TEMPORARY = re.compile(r"^\.(?P<name>.+)\.[A-Za-z0-9_]+\.tmp$")


# --------------------------------------------------------------------------------------
# What may be replaced.
# --------------------------------------------------------------------------------------


def unsafe_reason(out: Path) -> str | None:
    """Why ``out`` must never be a run folder (None if it may be one)."""
    target = Path(os.path.abspath(out))
    try:
        resolved = target.resolve()
    except OSError:  # pragma: no cover - a loop of links
        resolved = target
    if resolved == Path(resolved.anchor):
        return "it is the root folder"
    cwd = Path.cwd().resolve()
    if resolved == cwd or resolved in cwd.parents:
        return "it is the current folder or one of its parents"
    home = Path.home().resolve()
    if resolved == home or resolved in home.parents:
        return "it is your home folder or one of its parents"
    return None


def read_manifest(folder: Path) -> dict[str, Any] | None:
    """The manifest of a run folder, or None if it has none or it is not valid."""
    path = folder / MANIFEST
    if path.is_symlink() or not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    files = data.get("files") if isinstance(data, dict) else None
    if not (isinstance(files, list) and all(isinstance(f, str) for f in files)):
        return None
    if any(f in ("", ".", "..", MANIFEST) or "/" in f or os.sep in f for f in files):
        return None
    return data


def _is_legacy_run(folder: Path, names: set[str]) -> bool:
    if not names or not names <= LEGACY_FILES or "results.npz" not in names:
        return False
    try:
        import numpy as np

        with np.load(folder / "results.npz", allow_pickle=False) as archive:
            meta = json.loads(str(archive["meta"]))
    except Exception:  # noqa: BLE001 - anything unreadable is not a vsc run
        return False
    return isinstance(meta, dict) and "vsc_version" in meta


def foreign_entries(folder: Path, extra: Iterable[str] = ()) -> list[str]:
    """The entries of ``folder`` that vsc did not write ([] for a vsc run folder).

    Args:
        folder: An existing folder.
        extra: Names also allowed (temporary files of an interrupted write).
    """
    names = set(os.listdir(folder))
    manifest = read_manifest(folder)
    if manifest is None:
        return [] if _is_legacy_run(folder, names) else sorted(names)
    allowed = set(manifest["files"]) | {MANIFEST} | set(extra)
    foreign = names - allowed
    for name in names & allowed:
        entry = folder / name
        if entry.is_symlink() or not entry.is_file():
            foreign.add(name)
    return sorted(foreign)


def check_run_folder(out: Path, force: bool) -> None:
    """Raise unless a run may be published at ``out`` (see the module doc for the rule).

    Raises:
        OutputLocationError: If ``out`` is the current folder or a parent of it, the home
            folder, ``/``, or an existing file.
        OutputExistsError: If ``out`` is a vsc run folder and ``force`` is false.
        OutputNotOursError: If ``out`` holds anything vsc did not write, or is a link.
        OutputLocationError: If ``force`` is true but the vsc run at ``out`` cannot be
            deleted (a read-only folder or file system): checked before anything moves.
    """
    reason = unsafe_reason(out)
    if reason is not None:
        raise OutputLocationError(out, f"{reason}: vsc writes each run into a folder of its "
                                  "own and replaces that folder as a whole; give a new "
                                  "folder such as vsc-out/NAME")
    if out.is_symlink():
        raise OutputNotOursError(out, [out.name], what="symbolic link")
    if not out.exists():
        return
    if not out.is_dir():
        raise OutputLocationError(out, "it is an existing file, not a folder: choose "
                                  "another output folder")
    foreign = foreign_entries(out)
    if not os.listdir(out):
        return
    if foreign:
        raise OutputNotOursError(out, foreign)
    if not force:
        raise OutputExistsError(out, "it holds an earlier vsc run: pass --force to replace "
                                "it, or choose another output folder")
    reason = _not_replaceable(out)
    if reason is not None:
        raise OutputLocationError(out, f"{reason}: --force replaces a run by deleting its "
                                  "files, which this folder refuses; nothing was moved. "
                                  "Make it writable (chmod u+w) or choose another output "
                                  "folder")


def _not_replaceable(folder: Path) -> str | None:
    """Why vsc could not delete the files of the run folder ``folder`` (None: it can)."""
    try:
        if os.statvfs(folder).f_flag & os.ST_RDONLY:
            return "it is on a read-only file system"
    except (OSError, AttributeError):  # no statvfs (Windows): the access check only
        pass
    if not os.access(folder, os.W_OK | os.X_OK):
        return "it is read-only (no write permission on the folder)"
    return None


def check_writable(folder: Path, out_name: str) -> None:
    """Create and remove a probe file in ``folder`` (created first, with its parents).

    Raises:
        OutputLocationError: If the folder cannot be created or written.
    """
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=f".{out_name}.{_PROBE}-{os.getpid()}-",
                                     dir=folder)
    except OSError as exc:
        raise OutputLocationError(folder, describe_os_error(exc)) from exc
    os.close(fd)
    os.unlink(probe)


# --------------------------------------------------------------------------------------
# Leftovers of killed runs.
# --------------------------------------------------------------------------------------


def _running(pid: int) -> bool:
    """Whether process ``pid`` runs on this host (a zombie counts as ended)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:  # pragma: no cover - e.g. pid out of range
        return False
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat.rpartition(")")[2].split()[:1] != ["Z"]


def _remove_run_folder(folder: Path) -> None:
    """Remove a staging folder or a replaced run, its manifest last.

    An interrupted removal thus leaves a folder that still proves to be vsc's (or an
    empty one), which :func:`remove_leftovers` can finish.
    """
    try:
        entries = list(folder.iterdir())
    except OSError:
        return
    for entry in entries:
        if entry.name == MANIFEST:
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                entry.unlink()
    with contextlib.suppress(OSError):
        (folder / MANIFEST).unlink()
    with contextlib.suppress(OSError):
        folder.rmdir()


def _temporaries(folder: Path) -> set[str]:
    """Names of interrupted writes in a staging folder (files and the manifest's own)."""
    return ({name for name in os.listdir(folder) if _TEMPORARY.match(name)}
            | {f"{MANIFEST}.part"})


def remove_leftovers(parent: Path) -> list[Path]:
    """Remove the staging folders, replaced runs and probes that killed vsc runs left.

    Only entries that are provably vsc's are removed: the name pattern, the owning
    process id (in the name and, for staging folders, in their manifest) no longer
    running on this host, and contents that the manifest lists (plus temporary files of
    an interrupted write).

    Returns:
        The removed paths.
    """
    removed: list[Path] = []
    try:
        entries = list(parent.iterdir())
    except OSError:
        return removed
    host = socket.gethostname()
    for entry in entries:
        match = _LEFTOVER.match(entry.name)
        if match is None or entry.is_symlink():
            continue
        pid = int(match.group("pid"))
        if _running(pid):
            continue
        kind = match.group("kind")
        try:
            if kind == _PROBE:
                if entry.is_file() and entry.stat().st_size == 0:
                    entry.unlink()
                    removed.append(entry)
                continue
            if not entry.is_dir():
                continue
            if not any(entry.iterdir()):  # a removal interrupted after the manifest
                entry.rmdir()
                removed.append(entry)
                continue
            manifest = read_manifest(entry)
            if manifest is None:
                if kind == _STAGING and os.listdir(entry) == [f"{MANIFEST}.part"]:
                    _remove_run_folder(entry)  # killed while writing its first manifest
                    removed.append(entry)
                continue
            if kind == _STAGING and (manifest.get("pid") != pid
                                     or manifest.get("host") != host):
                continue
            pending = manifest.get("pending", [])
            extra = _temporaries(entry) | {str(p) for p in pending if isinstance(p, str)
                                           and p and "/" not in p and p not in (".", "..")}
            if foreign_entries(entry, extra):
                continue
            _remove_run_folder(entry)
            removed.append(entry)
        except OSError:
            continue
    return removed


# --------------------------------------------------------------------------------------
# Writing a run.
# --------------------------------------------------------------------------------------


def _umask_modes() -> tuple[int, int]:
    """The modes (folder, file) that the process's umask gives newly created paths."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o777 & ~mask, 0o666 & ~mask


class RunFolder:
    """A run being written: a staging folder, published at ``out`` when complete.

    Use as a context manager: on any exception (including KeyboardInterrupt and the
    SystemExit of SIGTERM) the staging folder is removed and ``out`` is untouched.

    Args:
        out: The output folder.
        force: Whether an earlier vsc run at ``out`` may be replaced.
        info: JSON-able facts for the manifest (e.g. the scenario's name).
    """

    def __init__(self, out: Path, force: bool, info: dict[str, Any] | None = None):
        self.out = Path(out)
        self.force = force
        self.info = dict(info or {})
        self.files: list[str] = []
        self.pending: list[str] = []
        self.staging: Path | None = None

    def __enter__(self) -> RunFolder:
        parent = self.out.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputLocationError(parent, describe_os_error(exc)) from exc
        remove_leftovers(parent)
        try:
            self.staging = Path(tempfile.mkdtemp(
                prefix=f".{self.out.name}.{_STAGING}-{os.getpid()}-", dir=parent))
        except OSError as exc:
            raise OutputLocationError(parent, describe_os_error(exc)) from exc
        try:
            self._write_manifest(staging=True)
        except BaseException:
            self.discard()
            raise
        return self

    def __exit__(self, kind: Any, exc: Any, tb: Any) -> None:
        if self.staging is not None:
            self.discard()

    def path(self, name: str) -> Path:
        """Where to write the file ``name`` (inside the staging folder).

        The staging manifest lists ``name`` as pending before it is written, so a run
        killed while (or right after) writing it leaves a folder that is provably vsc's.
        """
        assert self.staging is not None
        if name not in self.files and name not in self.pending:
            self.pending.append(name)
            self._write_manifest(staging=True)
        return self.staging / name

    def add(self, name: str) -> None:
        """Record that ``name`` was written (listed in the manifest)."""
        if name in self.pending:
            self.pending.remove(name)
        self.files.append(name)
        self._write_manifest(staging=True)

    def _write_manifest(self, staging: bool) -> None:
        assert self.staging is not None
        data = {
            "written_by": "vsc",
            "vsc_version": __version__,
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "files": list(self.files),
            **({"pending": list(self.pending)} if staging else {}),
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "staging": staging,
            **self.info,
        }
        text = json.dumps(data, indent=1) + "\n"
        target = self.staging / MANIFEST
        tmp = self.staging / f"{MANIFEST}.part"
        try:
            tmp.write_text(text, encoding="utf-8")
            os.replace(tmp, target)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise OutputLocationError(self.out, describe_os_error(exc)) from exc

    def publish(self) -> None:
        """Move the staging folder to ``out`` (replacing an earlier vsc run with ``force``).

        Raises:
            OutputExistsError: If ``out`` became an earlier run (without ``force``) or
                another process published there while this run was being written.
            OutputNotOursError: If ``out`` holds files vsc did not write.
        """
        assert self.staging is not None
        for name in self.pending:  # outputs that failed: never published half-written
            with contextlib.suppress(OSError):
                (self.staging / name).unlink()
        self.pending.clear()
        self._write_manifest(staging=False)
        dir_mode, file_mode = _umask_modes()
        for entry in self.staging.iterdir():
            os.chmod(entry, file_mode)
        os.chmod(self.staging, dir_mode)
        for attempt in range(_PUBLISH_ATTEMPTS):
            last = attempt == _PUBLISH_ATTEMPTS - 1
            check_run_folder(self.out, self.force)
            backup = None
            try:
                occupied = self.out.is_dir() and bool(os.listdir(self.out))
            except FileNotFoundError:  # another run moved it away just now: look again
                continue
            if occupied:
                backup = Path(tempfile.mkdtemp(
                    prefix=f".{self.out.name}.{_OLD}-{os.getpid()}-", dir=self.out.parent))
                try:
                    os.replace(self.out, backup)
                except OSError as exc:
                    backup.rmdir()
                    if isinstance(exc, FileNotFoundError) and not last:
                        continue  # another run moved it away just now: look again
                    raise self._taken(exc) from exc
            try:
                os.replace(self.staging, self.out)
            except OSError as exc:
                self._restore(backup)
                if self.force and not last and exc.errno in (errno.ENOTEMPTY, errno.EEXIST):
                    continue  # another run published meanwhile: replace it too (--force)
                raise self._taken(exc) from exc
            except BaseException:
                self._restore(backup)
                raise
            self.staging = None
            if backup is not None:
                _remove_run_folder(backup)
            return
        raise self._taken(FileExistsError(errno.EEXIST, "taken by another run"))

    def _restore(self, backup: Path | None) -> None:
        """Put the replaced run back; if ``out`` was taken meanwhile, drop it (--force)."""
        if backup is None:
            return
        try:
            os.replace(backup, self.out)
        except OSError:
            _remove_run_folder(backup)

    def _taken(self, exc: OSError) -> OSError:
        moved = isinstance(exc, (FileExistsError, FileNotFoundError)) or exc.errno in (
            errno.ENOTEMPTY, errno.EEXIST)
        if moved and self.out.exists():
            return OutputExistsError(self.out, "another process wrote it while this run was "
                                     "being written; this run was not saved: run again with "
                                     "another output folder (or --force)")
        return OutputLocationError(self.out, describe_os_error(exc))

    def discard(self) -> None:
        """Remove the staging folder (nothing is published)."""
        if self.staging is not None:
            _remove_run_folder(self.staging)
            self.staging = None
