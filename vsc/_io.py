"""Atomic file writes shared by the results file and the viewer's outputs, and vsc's mark.

Every file a vsc command writes (the plot, the animation page) carries :data:`MARK` in
its metadata, so that a later command can tell a file vsc wrote (which ``--force`` may
replace) from a file of the user's (which vsc never replaces).
"""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path

from vsc.exceptions import OutputExistsError, OutputLocationError, OutputNotOursError

#: The tag in the metadata of every file a vsc command writes (PNG/PDF/SVG metadata, a
#: ``<meta name="generator">`` of the HTML page).
MARK: str = "[vsc-output]"

#: Bytes of a file searched for :data:`MARK` (metadata sits near the start, or for PDF in
#: the trailer of a small file).
_MARK_SEARCH_BYTES = 64 * 1024 * 1024


def describe_os_error(exc: OSError) -> str:
    """A short reason for a failed write, with what to do for the common cases."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    if exc.errno == errno.ENOSPC:
        return f"{reason} (the disk is full: free some space or write elsewhere)"
    if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
        return f"{reason} (choose a folder you can write to)"
    return reason


def _refuse_existing(path: Path) -> OutputExistsError:
    return OutputExistsError(path, "vsc does not replace an existing file unless asked: "
                             "pass overwrite=True to replace it, or choose another path")


def check_new_file(path: str | os.PathLike) -> Path:
    """Raise unless nothing exists at ``path`` (the ``overwrite=False`` rule of the API).

    Returns:
        ``path`` as a ``Path``.

    Raises:
        OutputExistsError: If a file, folder or link is at ``path``; it names the path.
    """
    path = Path(path)
    if path.is_symlink() or path.exists():
        raise _refuse_existing(path)
    return path


def write_atomic(path: str | os.PathLike, data: bytes, *, overwrite: bool = True) -> Path:
    """Write ``data`` to ``path`` through a temporary file in its folder, then one rename.

    Either the complete file is at ``path`` afterwards, or the old one is untouched and no
    temporary file is left. Without ``overwrite`` the temporary file is hard-linked to
    ``path``, which fails if anything exists there (also one created meanwhile by another
    process); where the file system has no hard links, the check and the rename are two
    steps.

    Args:
        path: The file to write.
        data: Its content.
        overwrite: Whether an existing file at ``path`` may be replaced.

    Returns:
        The path written.

    Raises:
        OutputExistsError: If ``overwrite`` is false and ``path`` exists (or is a link).
        OutputLocationError: If the folder does not exist or the file cannot be written
            (read-only or full disk, no permission); the message names ``path``.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise OutputLocationError(path, f"its folder {folder} does not exist: create it first")
    if path.is_dir():
        raise OutputLocationError(path, "it is a folder: give a file name")
    if not overwrite:
        check_new_file(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise OutputLocationError(path, describe_os_error(exc)) from exc
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        if overwrite:
            os.replace(tmp, path)
        else:
            _publish_new(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError) and not isinstance(exc, OutputExistsError):
            raise OutputLocationError(path, describe_os_error(exc)) from exc
        raise
    return path


def _publish_new(tmp: str, path: Path) -> None:
    """Move ``tmp`` to ``path`` only if nothing is at ``path`` (atomically where possible)."""
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise _refuse_existing(path) from None
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EXDEV,
                             errno.EMLINK):
            raise
        if path.is_symlink() or path.exists():  # no hard links here: check, then rename
            raise _refuse_existing(path) from None
        os.replace(tmp, path)
        return
    os.unlink(tmp)


def written_by_vsc(path: str | os.PathLike) -> bool:
    """Whether a regular file carries :data:`MARK` (vsc wrote it)."""
    path = Path(path)
    if path.is_symlink() or not path.is_file():
        return False
    needle = MARK.encode("ascii")
    tail = b""
    try:
        with open(path, "rb") as handle:
            read = 0
            while read < _MARK_SEARCH_BYTES:
                chunk = handle.read(1 << 20)
                if not chunk:
                    return False
                if needle in tail + chunk:
                    return True
                tail = chunk[-len(needle):]
                read += len(chunk)
    except OSError:
        return False
    return False


def check_output_file(path: str | os.PathLike, force: bool) -> Path:
    """Check that a command may write the file ``path``.

    The rule of every vsc command: a missing file is written; an existing file that vsc
    wrote (it carries :data:`MARK`) is replaced only with ``--force``; any other existing
    file or folder is never replaced.

    Args:
        path: The file to write.
        force: Whether ``--force`` was given.

    Returns:
        ``path`` as a ``Path``.

    Raises:
        OutputExistsError: If vsc wrote the file and ``force`` is false.
        OutputNotOursError: If the file exists and vsc did not write it.
        OutputLocationError: If ``path`` is a folder or its folder does not exist.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise OutputLocationError(path, "it is a folder: give a file name")
    if not folder.is_dir():
        raise OutputLocationError(path, f"its folder {folder} does not exist: create it first")
    if path.is_symlink() or path.exists():
        if not written_by_vsc(path):
            raise OutputNotOursError(path, [path.name], what="file")
        if not force:
            raise OutputExistsError(path)
    return path
