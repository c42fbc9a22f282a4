"""Build hook of vsc: compile the numba kernels of ``vsc simulate`` and of the bundled studies.

Everything else about the package is in ``pyproject.toml``; this file only replaces
setuptools' ``build_py`` command. After copying the sources to the build tree it runs, in
child processes of the build environment's Python (``PYTHONPATH`` = the build tree,
``NUMBA_CACHE_DIR`` = one temporary folder, at most :data:`TIMEOUT` seconds in all)::

    vsc simulate fig2 --duration 0.01 --no-plot --no-html --no-progress --out <tmp>

which compiles exactly the kernels the README's first ``vsc simulate`` uses (a full 12 s run
afterwards compiles nothing more), then, one child per bundled study (``vsc/studies/*.toml``,
:data:`STUDIES` first), :func:`vsc.sweep.compile_study`: the very function ``vsc sweep``
runs before its workers start, a few steps of one run per law of the study, so the first
``vsc sweep robustness`` after an install loads its sampled-data, sensing and motor-PD
kernels instead of compiling them for minutes. What the children finished is kept: the
folder is snapshotted after each, so a study that fails or runs out of time costs only its
own kernels (vsc compiles those on first use).

If the user's own cache already holds a key directory of the same sources and versions
(written by a run of an earlier install of the same vsc, e.g. ``pip install .`` then
``pip install ".[test]"``), the first child copies it into the temporary cache (it only
reads the user's, never writes it), so the kernels load in seconds instead of compiling for
minutes. The resulting ``<tmp>/vsc/<source key>/`` (see ``vsc/_numba_cache.py``) is shipped
as ``vsc/_precompiled/<source key>/``; at run time vsc copies it into the user's empty cache
directory of the same key. The key hashes vsc's sources and the Python, numba and NumPy
versions, and numba's own index checks the CPU, so the precompiled code is used only where
the build and run environments match; anywhere else vsc compiles on first use as without it.

The hook never fails the build: any error, a timeout or a missing dependency prints one line
and the wheel is built without precompiled code (or, if the default run's kernels were
compiled, with those only). It is skipped for editable installs (``pip install -e .``) and
when the environment variable ``VSC_NO_PRECOMPILE=1`` is set.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

#: Longest time the precompiling child processes may take, all together [s].
TIMEOUT = 600.0
#: A study child is not started with less time than this left [s].
MIN_STUDY_TIME = 20.0
#: Bundled studies compiled first (the others follow in name order).
STUDIES = ("robustness",)
#: Folder of the precompiled caches inside the package.
PRECOMPILED = "_precompiled"
#: Name of the marker file vsc writes into its cache directories (not shipped).
MARKER = "vsc-numba-cache.txt"
#: Largest user key directory reused [bytes] (a bigger one holds far more than the default
#: run's kernels, which would bloat the wheel: the build then compiles them afresh).
REUSE_MAX_BYTES = 64 * 2**20
#: Environment variable telling the child the user's own ``NUMBA_CACHE_DIR`` ("" if unset).
USER_CACHE_ENV = "VSC_BUILD_USER_NUMBA_CACHE_DIR"

#: Run in the child: check that ``vsc`` is the build tree's, reuse the user's cache of the
#: same key (read only), then a tiny default run.
_CHILD = """
import os
import sys
from pathlib import Path
import vsc
from vsc import _numba_cache as cache
build_lib, out = Path(sys.argv[1]).resolve(), sys.argv[2]
if build_lib not in Path(vsc.__file__).resolve().parents:
    sys.exit(f"imported vsc from {vsc.__file__}, not from the build tree")
user = cache.cache_base(os.environ.get(sys.argv[3], ""), create=False) / cache.source_key()
size = sum(p.stat().st_size for p in user.rglob("*") if p.is_file()) if user.is_dir() else 0
if 0 < size <= int(sys.argv[4]):
    copied = cache.seed(cache.cache_dir(), user)
    print(f"reused {len(copied)} files of {user}", flush=True)
from vsc.__main__ import main
sys.exit(main(["simulate", "fig2", "--duration", "0.01", "--no-plot", "--no-html",
               "--no-progress", "--out", out, "--force"]))
"""

#: Run in a child after :data:`_CHILD`: compile (or load) the kernels of one bundled study.
_STUDY_CHILD = """
import sys
import time
from pathlib import Path
import vsc
from vsc.sweep import compile_study, load_study
if Path(sys.argv[1]).resolve() not in Path(vsc.__file__).resolve().parents:
    sys.exit(f"imported vsc from {vsc.__file__}, not from the build tree")
print(f"{compile_study(load_study(sys.argv[2])):.0f}", flush=True)
"""

#: Run in the build tree's Python: the bundled study names, :data:`STUDIES` first.
_LIST_STUDIES = """
import sys
from vsc.sweep import bundled_studies
print(" ".join(sorted(bundled_studies())))
"""


def _say(message: str) -> None:
    print(f"vsc build: {message}", file=sys.stderr, flush=True)


def _run_child(code: str, args: list[str], env: dict[str, str], cwd: str,
               timeout: float) -> str:
    """Run ``code`` in a child Python; its stdout, or RuntimeError with its last line."""
    done = subprocess.run([sys.executable, "-c", code, *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)
    if done.returncode != 0:
        lines = (done.stderr or done.stdout).strip().splitlines() or ["no output"]
        raise RuntimeError(f"exit status {done.returncode}: {lines[-1]}")
    return done.stdout


def _snapshot(cache: Path, target: Path) -> None:
    """Copy the single key folder of ``cache``'s vsc base to ``target/<key>``."""
    keys = [d for d in (cache / "vsc").iterdir() if d.is_dir()]
    if len(keys) != 1:
        raise RuntimeError(f"expected one cache directory, found {len(keys)}")
    shutil.rmtree(target, ignore_errors=True)
    shutil.copytree(keys[0], target / keys[0].name,
                    ignore=shutil.ignore_patterns(MARKER, ".*.lock", "*.tmp.*"))


def precompile(build_lib: Path, timeout: float = TIMEOUT) -> list[str]:
    """Compile the default run's and the bundled studies' kernels into ``vsc/_precompiled``.

    Args:
        build_lib: The build tree (holding the ``vsc`` package to be put in the wheel).
        timeout: Time all the children may take [s].

    Returns:
        The files written, relative to ``build_lib``.

    Raises:
        RuntimeError: The default run's child failed (nothing is shipped).
        subprocess.TimeoutExpired: It ran out of time (nothing is shipped).
    """
    build_lib = build_lib.resolve()  # setuptools gives a relative path; the child runs in tmp
    target = build_lib / "vsc" / PRECOMPILED
    shutil.rmtree(target, ignore_errors=True)  # a stale key from an earlier build
    deadline = time.monotonic() + timeout
    with tempfile.TemporaryDirectory(prefix="vsc-precompile-") as tmp:
        cache = Path(tmp) / "numba"
        env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONDONTWRITEBYTECODE="1")
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(build_lib), os.environ.get("PYTHONPATH", "")) if p)
        env[USER_CACHE_ENV] = os.environ.get("NUMBA_CACHE_DIR", "")
        out = _run_child(_CHILD, [str(build_lib), str(Path(tmp) / "out"), USER_CACHE_ENV,
                                  str(REUSE_MAX_BYTES)], env, tmp, timeout)
        for line in out.splitlines():
            if line.startswith("reused "):
                _say(f"{line} (the kernels compiled by an earlier install's run)")
        _snapshot(cache, target)
        try:
            names = _run_child(_LIST_STUDIES, [], env, tmp,
                               max(1.0, deadline - time.monotonic())).split()
        except (RuntimeError, subprocess.TimeoutExpired) as exc:
            _say(f"no study kernels ({exc})")
            names = []
        names = [n for n in STUDIES if n in names] + [n for n in names if n not in STUDIES]
        for name in names:
            left = deadline - time.monotonic()
            if left < MIN_STUDY_TIME:
                _say(f"no kernels of study {name}: out of time ({timeout:g} s in all)")
                continue
            try:
                took = _run_child(_STUDY_CHILD, [str(build_lib), name], env, tmp, left)
            except subprocess.TimeoutExpired:
                _say(f"no kernels of study {name}: out of time ({timeout:g} s in all)")
                continue
            except RuntimeError as exc:
                _say(f"no kernels of study {name} ({exc})")
                continue
            _snapshot(cache, target)
            _say(f"compiled the kernels of study {name} ({took.strip()} s)")
    return sorted(p.relative_to(build_lib).as_posix() for p in target.rglob("*")
                  if p.is_file())


class BuildPyPrecompiled(build_py):
    """setuptools' ``build_py`` plus :func:`precompile` (never failing the build)."""

    def run(self) -> None:  # noqa: D102
        super().run()
        self._precompiled: list[str] = []
        # a key folder left by an earlier in-tree build (build/lib) must not be shipped
        shutil.rmtree(Path(self.build_lib) / "vsc" / PRECOMPILED, ignore_errors=True)
        if getattr(self, "editable_mode", False):
            return
        if os.environ.get("VSC_NO_PRECOMPILE", "") not in ("", "0"):
            _say("VSC_NO_PRECOMPILE is set: no precompiled kernels in the wheel")
            return
        _say("precompiling the numba kernels of `vsc simulate` and of the bundled "
             "studies (a few minutes) ...")
        try:
            self._precompiled = precompile(Path(self.build_lib).resolve())
        except subprocess.TimeoutExpired:
            shutil.rmtree(Path(self.build_lib) / "vsc" / PRECOMPILED, ignore_errors=True)
            _say(f"no precompiled kernels: compiling took longer than {TIMEOUT:g} s (a busy "
                 "machine?); vsc will compile on first use")
            return
        except Exception as exc:  # noqa: BLE001 - never fail the install because of this
            shutil.rmtree(Path(self.build_lib) / "vsc" / PRECOMPILED, ignore_errors=True)
            reason = " ".join(str(exc).split())[:300] or type(exc).__name__
            _say(f"no precompiled kernels ({type(exc).__name__}: {reason}); vsc will "
                 "compile on first use")
            return
        _say(f"precompiled {len(self._precompiled)} cache files into vsc/{PRECOMPILED}/")

    def get_outputs(self, include_bytecode: bool = True) -> list[str]:  # noqa: D102
        extra = [os.path.join(self.build_lib, *p.split("/"))
                 for p in getattr(self, "_precompiled", [])]
        return super().get_outputs(include_bytecode) + extra


setup(cmdclass={"build_py": BuildPyPrecompiled})
