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

If the chosen key directory cannot be used (say ``<base>/<key>`` is a file), vsc notes it on
stderr and uses the temporary base instead; if that fails too, vsc's functions are compiled
and not cached. A function of the vsc package is never cached next to its source file (in
site-packages or the source tree), which numba's own locators would do.

The cache heals itself (:class:`HealingCacheFile`, which replaces numba's
``IndexDataCacheFile`` in this process, for every cached function): an index (``.nbi``) or
data (``.nbc``) file that cannot be read (empty, truncated, garbage) is reported on stderr
with its path and treated as a miss, so the function is recompiled and the entry rewritten;
a cache that cannot be written (read-only, full disk) is noted and the run goes on. numba
writes each file to a temporary name and renames it; vsc also holds a lock
(``fcntl.flock`` on :data:`LOCK` in the cache folder; shared to load, exclusive to save), so
two processes saving overloads of one function cannot pair one's index with the other's
data file.
"""

from __future__ import annotations

import contextlib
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

__all__ = ["KEEP", "LOCK", "MARKER", "PRECOMPILED", "RECENT", "HealingCacheFile",
           "VscCacheLocator", "cache_base", "cache_counts", "cache_dir", "prune", "seed",
           "source_key", "temp_base", "usable_dir"]

#: Name of the file that marks a directory as written by vsc (only those are pruned).
MARKER = "vsc-numba-cache.txt"
#: Name of the lock file vsc keeps in each cache folder (see :class:`HealingCacheFile`).
LOCK = ".vsc-numba-cache.lock"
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
        if path.relative_to(package).parts[0] in (PRECOMPILED.name, "robots"):
            # build output, not source; the bundled robots are data (an installed vsc has
            # vsc/robots/__init__.py, a source checkout its top-level robots/: skipping it
            # gives both the same key, so a worker on the checkout loads an install's code)
            continue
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
    return temp_base()


def temp_base() -> Path:
    """The last-resort base folder, ``<tempdir>/vsc-numba-cache-<uid>``."""
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir()) / f"vsc-numba-cache-{uid}"


def usable_dir(directory: Path) -> bool:
    """Whether ``directory`` is (or can be made) a folder in which files can be created.

    Args:
        directory: The folder.

    Returns:
        False if it is a file, cannot be created, or refuses a new file.
    """
    return _writable(directory) and directory.is_dir()


def _note(message: str) -> None:
    """One line on stderr, once per process for each message."""
    if message not in _NOTED:
        _NOTED.add(message)
        print(f"vsc: note: {message}", file=sys.stderr, flush=True)


_NOTED: set[str] = set()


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

    def ensure_cache_path(self) -> None:
        """Create the cache folder if possible; an unusable one only means no caching.

        numba's own locators would otherwise take over and write next to vsc's sources.
        """
        try:
            super().ensure_cache_path()
        except OSError:
            _note(f"numba cache folder {self._cache_path} is not writable; vsc's compiled "
                  "code in it is not cached in this process")

    @classmethod
    def from_function(cls, py_func, py_file: str):
        """A locator for functions in vsc's own files, None for any other (numba's turn).

        A vsc function always gets this locator, even when its folder cannot be written
        (then it is compiled and not cached), never one of numba's in-tree locators.
        """
        try:
            Path(py_file).resolve().relative_to(PACKAGE)
        except (ValueError, OSError):
            return None
        locator = cls(py_func, py_file)
        locator.ensure_cache_path()
        return locator


@contextlib.contextmanager
def _locked(folder: str, exclusive: bool):
    """Hold ``fcntl.flock`` on the folder's :data:`LOCK` file (no lock where impossible)."""
    try:
        import fcntl
    except ImportError:  # not POSIX: numba's atomic renames only
        yield
        return
    try:
        handle = open(os.path.join(folder, LOCK), "a+b")  # noqa: SIM115 - closed below
    except OSError:  # a missing or read-only folder: nothing is written there anyway
        yield
        return
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        except OSError:  # a file system without locks (some network mounts)
            pass
        yield  # closing the file releases the lock


class HealingCacheFile(caching.IndexDataCacheFile):
    """numba's index/data cache file that survives unreadable entries and concurrent writers.

    Loading an index or data file that cannot be unpickled (empty, truncated, garbage, of
    another numba) is a cache miss with a note on stderr naming the file; the function is
    then recompiled and its entry rewritten (numba replaces files atomically). A save that
    fails with an OS error (read-only folder, full disk) is a note, not a failure. Loads
    hold a shared lock and saves an exclusive one on the folder's :data:`LOCK` file.
    """

    def _load_index(self) -> dict:
        try:
            return super()._load_index()  # a missing index is {} there
        except Exception as exc:  # noqa: BLE001 - whatever unpickling raises
            _note(f"ignoring the unreadable numba cache index {self._index_path} "
                  f"({type(exc).__name__}: {exc}); recompiling")
            return {}

    def _load_data(self, name: str):
        try:
            return super()._load_data(name)
        except FileNotFoundError:
            return None  # removed while the index still names it: numba's own miss
        except Exception as exc:  # noqa: BLE001 - whatever unpickling raises
            _note(f"ignoring the unreadable numba cache file {self._data_path(name)} "
                  f"({type(exc).__name__}: {exc}); recompiling")
            return None

    def load(self, key):
        """The cached data of ``key``, or None (a miss) if absent or unreadable."""
        with _locked(self._cache_path, exclusive=False):
            return super().load(key)

    def save(self, key, data) -> None:
        """Save ``key``'s entry (index, then data) under the exclusive lock; OS errors noted."""
        try:
            with _locked(self._cache_path, exclusive=True):
                super().save(key, data)
        except OSError as exc:
            _note(f"cannot write the numba cache in {self._cache_path} ({exc}); the "
                  "compiled code is not cached")

    def flush(self) -> None:
        """Empty the index (numba's ``cache.flush()``), under the exclusive lock."""
        with _locked(self._cache_path, exclusive=True):
            super().flush()


def cache_counts() -> dict[str, int]:
    """How this process got the compiled code of vsc's cached functions so far.

    Sums numba's per-dispatcher statistics over the functions of the vsc modules imported
    in this process that are cached on disk (``cache=True``): ``loaded`` signatures were
    read from the cache, ``compiled`` ones were not found there and were compiled (and
    saved). A worker whose cache was filled beforehand (a shared ``NUMBA_CACHE_DIR``, the
    wheel's precompiled kernels) reports ``compiled = 0``; on a Dask cluster
    ``client.run(vsc._numba_cache.cache_counts)`` asks every worker.

    Returns:
        ``{"loaded": ..., "compiled": ..., "functions": ...}`` (``functions``: the cached
        functions that have run at least once).
    """
    from numba.core.dispatcher import Dispatcher

    seen: set[int] = set()
    counts = {"loaded": 0, "compiled": 0, "functions": 0}
    for name, module in list(sys.modules.items()):
        if not (name == "vsc" or name.startswith("vsc.")) or module is None:
            continue
        for value in list(vars(module).values()):
            if not isinstance(value, Dispatcher) or id(value) in seen:
                continue
            seen.add(id(value))
            if isinstance(getattr(value, "_cache", None), caching.NullCache):
                continue  # not cached: compiled in every process by design
            loaded = sum(value.stats.cache_hits.values())
            compiled = sum(value.stats.cache_misses.values())
            counts["loaded"] += loaded
            counts["compiled"] += compiled
            counts["functions"] += bool(loaded or compiled)
    return counts


_KEY = source_key()
_ROOT: Path | None = None


def _root() -> Path:
    """This process's key directory, created (and old ones pruned) on first use.

    A key path that is not a writable folder (a file, say) is replaced by the same key
    under :func:`temp_base`, with a note on stderr.

    An empty one is seeded from the wheel's precompiled kernels (:func:`seed`) unless
    ``VSC_NO_PRECOMPILE`` is set (to anything but ``0``), as at build time.
    """
    global _ROOT
    if _ROOT is None:
        base = cache_base()
        root = cache_dir(_KEY, base)
        if not usable_dir(root):
            fallback = temp_base()
            if fallback != base:
                _note(f"numba cache folder {root} is not a writable folder; using "
                      f"{fallback / _KEY} instead")
                base, root = fallback, cache_dir(_KEY, fallback)
            if not usable_dir(root):
                _note(f"numba cache folder {root} is not a writable folder either; vsc's "
                      "compiled code is not cached in this process")
        _ROOT = root
        if os.environ.get("VSC_NO_PRECOMPILE", "") in ("", "0"):
            seed(_ROOT)
        prune(base, current=_ROOT)
    return _ROOT


_LOCATORS = getattr(_CACHE_IMPL, "_locator_classes", None)
if isinstance(_LOCATORS, list) and VscCacheLocator not in _LOCATORS:
    _LOCATORS.insert(0, VscCacheLocator)  # else: a numba without this hook keeps its own
if getattr(caching, "IndexDataCacheFile", None) is HealingCacheFile.__base__:
    caching.IndexDataCacheFile = HealingCacheFile  # numba's Cache builds one per function
