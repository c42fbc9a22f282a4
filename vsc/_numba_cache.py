"""Where numba keeps vsc's compiled machine code: a user cache keyed on vsc's source content.

numba's default (``cache=True``) writes next to each source file (``__pycache__`` in
site-packages) and checks a cached function against its own file only. For vsc that is
wrong three ways: reinstalling rewrites the files and ``pip uninstall`` leaves the cache
behind (a stray ``site-packages/vsc/`` that shadows a later install), and the compiled
loops inline code from other files, which numba does not see change.

Importing this module puts :class:`VscCacheLocator` first in numba's list of cache
locators (every vsc module that uses ``njit`` imports it before its decorators run; so does
``vsc/__init__.py``). For a function defined in a file of the vsc package it chooses

    ``<base>/<key>/<folder of the file inside vsc>/``

with ``<key>`` = :func:`source_key`, a hash of the *content* of every ``vsc/**/*.py`` plus
the Python, numba and NumPy versions. Any change to any vsc source selects a new, empty
directory (so everything is recompiled and nothing stale can be loaded), and a reinstall of
the same sources finds the code compiled before. ``<base>`` is, in this order:

1. ``$NUMBA_CACHE_DIR/vsc`` if the user set ``NUMBA_CACHE_DIR``;
2. ``$XDG_CACHE_HOME/vsc/numba`` (``~/.cache/vsc/numba`` if ``XDG_CACHE_HOME`` is unset);
3. ``<tempdir>/vsc-numba-cache-<uid>`` if that is not writable.

A wheel built by ``pip install .`` ships the kernels of the default ``vsc simulate``,
compiled at build time (see ``setup.py``), in ``vsc/_precompiled/<key>/``. When this
process's key directory holds no compiled code yet, :func:`seed` copies that folder in
(once; only files that are missing). The key includes the Python, numba and NumPy versions
and numba's index checks the CPU, so the shipped code is used only where the build and run
environments match; anywhere else vsc compiles on first use, as without it.

Each key directory holds a marker file (:data:`MARKER`) written by vsc; :func:`prune`
removes old key directories, only ones with the marker, keeping the :data:`KEEP` most
recently used (and any used in the last :data:`RECENT` seconds). Nothing vsc did not write
is ever deleted. Functions outside the vsc package keep numba's own locators.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np
from numba.core import caching, config

__all__ = ["KEEP", "MARKER", "PRECOMPILED", "RECENT", "VscCacheLocator", "cache_base",
           "cache_dir", "prune", "seed", "source_key"]

#: Name of the file that marks a directory as written by vsc (only those are pruned).
MARKER = "vsc-numba-cache.txt"
#: Number of key directories :func:`prune` keeps (the most recently used).
KEEP = 4
#: Key directories used less than this long ago [s] are never pruned (another process may
#: be writing to them).
RECENT = 3600.0

#: The folder of the vsc package whose sources key the cache.
PACKAGE = Path(__file__).resolve().parent
#: Where a wheel keeps the kernels compiled at build time (one folder per source key).
PRECOMPILED = PACKAGE / "_precompiled"


def source_key(package: Path = PACKAGE) -> str:
    """A hash of the content of every ``*.py`` under ``package`` and of the tool versions.

    Args:
        package: The package folder (vsc's own by default).

    Returns:
        16 hexadecimal digits; equal for equal sources, Python, numba and NumPy.
    """
    digest = hashlib.sha256()
    digest.update(f"{sys.version}|numba {numba.__version__}|numpy {np.__version__}".encode())
    for path in sorted(package.rglob("*.py")):
        if path.relative_to(package).parts[0] == PRECOMPILED.name:
            continue  # build output, not source (it holds no .py files anyway)
        digest.update(path.relative_to(package).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def _writable(directory: Path) -> bool:
    try:
        directory.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=directory).close()
    except OSError:
        return False
    return True


def cache_base(numba_cache_dir: str | None = None, create: bool = True) -> Path:
    """The folder holding vsc's key directories (see the module docstring for the order).

    Args:
        numba_cache_dir: The ``NUMBA_CACHE_DIR`` to assume (default: this process's; ``""``
            for none).
        create: Whether the user cache may be created to test that it is writable (else an
            existing one is taken as it is: the build hook only reads it).

    Returns:
        ``$NUMBA_CACHE_DIR/vsc``, the user cache or a temporary folder (the first writable).
    """
    setting = config.CACHE_DIR if numba_cache_dir is None else numba_cache_dir
    if setting:
        return Path(setting) / "vsc"
    xdg = os.environ.get("XDG_CACHE_HOME")
    user = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
    base = user / "vsc" / "numba"
    if _writable(base) if create else base.is_dir():
        return base
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir()) / f"vsc-numba-cache-{uid}"


def cache_dir(key: str | None = None, base: Path | None = None) -> Path:
    """The key directory of the given sources, created with its marker (touched if present).

    Args:
        key: A :func:`source_key` (vsc's current one by default).
        base: The parent folder (:func:`cache_base` by default).

    Returns:
        ``base / key``; it may be unwritable (numba then falls back to its own locators).
    """
    directory = (cache_base() if base is None else base) / (key or _KEY)
    marker = directory / MARKER
    try:
        directory.mkdir(parents=True, exist_ok=True)
        if marker.is_file():
            os.utime(marker)
        else:
            marker.write_text(f"numba cache of vsc (source key {directory.name}); "
                              f"{sys.version.split()[0]}, numba {numba.__version__}, numpy "
                              f"{np.__version__}. Safe to delete.\n")
    except OSError:
        pass
    return directory


def prune(base: Path, keep: int = KEEP, recent: float = RECENT,
          current: Path | None = None) -> list[Path]:
    """Remove old vsc key directories under ``base``: only those with the marker file.

    Args:
        base: The folder holding the key directories.
        keep: How many of the most recently used (marker mtime) to keep.
        recent: Directories used less than this many seconds ago are kept too [s].
        current: A directory that is always kept (this process's).

    Returns:
        The directories removed.
    """
    try:
        marked = [d for d in base.iterdir() if (d / MARKER).is_file() and not d.is_symlink()]
    except OSError:
        return []
    used = {d: (d / MARKER).stat().st_mtime for d in marked}
    marked.sort(key=used.get, reverse=True)
    now = time.time()
    removed = []
    for d in marked[keep:]:
        if d == current or now - used[d] < recent:
            continue
        shutil.rmtree(d, ignore_errors=True)
        removed.append(d)
    return removed


def seed(directory: Path, source: Path | None = None) -> list[Path]:
    """Copy precompiled kernels into a key directory that holds no compiled code yet.

    Args:
        directory: A key directory (``base / key``, made by :func:`cache_dir`).
        source: The precompiled folder of the same key (``PRECOMPILED / key`` by default).

    Returns:
        The files copied; none if ``source`` is missing or ``directory`` already holds a
        numba index (``*.nbi``). Existing files are never overwritten; on an OS error the
        copy stops and numba compiles what is missing.
    """
    source = PRECOMPILED / directory.name if source is None else source
    copied: list[Path] = []
    try:
        if not source.is_dir() or any(directory.rglob("*.nbi")):
            return copied
        # data files (.nbc) before the indexes (.nbi) that point at them
        files = sorted((p for p in source.rglob("*") if p.is_file() and p.name != MARKER),
                       key=lambda p: (p.suffix == ".nbi", p.as_posix()))
        for path in files:
            target = directory / path.relative_to(source)
            if target.exists():
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            partial = target.with_name(f"{target.name}.{os.getpid()}.tmp")
            try:
                shutil.copyfile(path, partial)
                os.replace(partial, target)
            finally:
                partial.unlink(missing_ok=True)
            copied.append(target)
    except OSError:
        pass
    return copied


#: numba's (private) cache classes; named ``_CacheImpl`` before numba 0.59.
_CACHE_IMPL = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)


class VscCacheLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
    """numba cache locator of the functions defined in vsc's files (see the module docstring).

    The source stamp is the :func:`source_key` of all of vsc, not the function's own file,
    so a change to any file a compiled loop inlines invalidates its cache.
    """

    def __init__(self, py_func, py_file: str):  # noqa: D107
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        folder = Path(py_file).resolve().parent.relative_to(PACKAGE)
        self._cache_path = str(_root() / folder)

    def get_cache_path(self) -> str:
        """The directory of this function's cache files."""
        return self._cache_path

    def get_source_stamp(self) -> str:
        """The content key of vsc's sources (not the file's mtime and size)."""
        return _KEY

    @classmethod
    def from_function(cls, py_func, py_file: str):
        """A locator for functions in vsc's own files, None for any other (numba's turn)."""
        try:
            Path(py_file).resolve().relative_to(PACKAGE)
        except (ValueError, OSError):
            return None
        return super().from_function(py_func, py_file)


_KEY = source_key()
_ROOT: Path | None = None


def _root() -> Path:
    """This process's key directory, created (and old ones pruned) on first use.

    An empty one is seeded from the wheel's precompiled kernels (:func:`seed`) unless
    ``VSC_NO_PRECOMPILE`` is set (to anything but ``0``), as at build time.
    """
    global _ROOT
    if _ROOT is None:
        base = cache_base()
        _ROOT = cache_dir(_KEY, base)
        if os.environ.get("VSC_NO_PRECOMPILE", "") in ("", "0"):
            seed(_ROOT)
        prune(base, current=_ROOT)
    return _ROOT


_LOCATORS = getattr(_CACHE_IMPL, "_locator_classes", None)
if isinstance(_LOCATORS, list) and VscCacheLocator not in _LOCATORS:
    _LOCATORS.insert(0, VscCacheLocator)  # else: a numba without this hook keeps its own
