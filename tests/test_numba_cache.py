"""vsc._numba_cache: vsc's numba cache lives in a user directory keyed on its source content."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from vsc import _numba_cache as nc

#: The folder holding the vsc these tests import (the repo, or site-packages after
#: `pip install .`): the child processes run there (`python -c` puts its folder first on
#: sys.path) so that they import the same vsc, whose key is compared.
VSC_ROOT = Path(nc.__file__).resolve().parents[1]

#: Compiles (or loads) one small vsc njit function and prints where and how.
_PROBE = """
import json
import numpy as np
from vsc.simulation._nb_control import nb_saturate
u = np.array([3.0, -1.0])
saturated = np.zeros(2, dtype=np.bool_)
nb_saturate(u, np.array([1.0, 1.0]), saturated)
print(json.dumps({"u": u.tolist(), "hits": sum(nb_saturate.stats.cache_hits.values()),
                  "misses": sum(nb_saturate.stats.cache_misses.values()),
                  "path": nb_saturate._cache._cache_path}))
"""


def _probe(env: dict[str, str]) -> dict:
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                         text=True, timeout=300, check=True, cwd=VSC_ROOT)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["VSC_NO_PRECOMPILE"] = "1"  # an installed wheel's kernels would make the first run warm
    env["PYTHONPATH"] = os.pathsep.join([str(VSC_ROOT), env.get("PYTHONPATH", "")])
    env.update(extra)
    return env


def test_second_process_loads_the_cache_from_the_user_directory(tmp_path):
    """A vsc njit function compiled in one process is a cache hit in the next, under XDG."""
    env = _env(XDG_CACHE_HOME=str(tmp_path))
    first, second = _probe(env), _probe(env)
    assert first["u"] == second["u"] == [1.0, -1.0]
    assert (first["hits"], first["misses"]) == (0, 1)
    assert (second["hits"], second["misses"]) == (1, 0)
    key_dir = tmp_path / "vsc" / "numba" / nc.source_key()
    assert Path(first["path"]) == key_dir / "simulation"
    assert (key_dir / nc.MARKER).is_file()
    assert any(key_dir.joinpath("simulation").glob("actuation.clip_input-*.nbi"))


def test_numba_cache_dir_is_respected(tmp_path):
    """With NUMBA_CACHE_DIR set by the user the cache goes under it, still keyed on content."""
    first = _probe(_env(NUMBA_CACHE_DIR=str(tmp_path), XDG_CACHE_HOME=str(tmp_path / "x")))
    assert Path(first["path"]) == tmp_path / "vsc" / nc.source_key() / "simulation"
    assert not (tmp_path / "x").exists()


def test_changed_source_selects_a_new_directory(tmp_path):
    """Any change to any source file (content, not mtime) gives another key and directory."""
    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "a.py").write_text("x = 1\n")
    (package / "sub" / "b.py").write_text("y = 2\n")
    key = nc.source_key(package)
    assert len(key) == 16
    os.utime(package / "a.py", (1.0, 1.0))  # mtime alone: same key
    assert nc.source_key(package) == key
    (package / "sub" / "b.py").write_text("y = 3\n")
    changed = nc.source_key(package)
    assert changed != key
    base = tmp_path / "cache"
    assert nc.cache_dir(key, base) != nc.cache_dir(changed, base)
    assert (base / key / nc.MARKER).is_file() and (base / changed / nc.MARKER).is_file()
    (package / "sub" / "b.py").write_text("y = 2\n")  # back to the same content
    assert nc.source_key(package) == key


def test_prune_removes_only_old_marked_directories(tmp_path):
    """Prune keeps the newest marked directories, recent ones and every unmarked one."""
    now = time.time()
    marked = []
    for i in range(6):
        d = nc.cache_dir(f"{i:016x}", tmp_path)
        (d / "f.nbi").write_text("")
        age = 10 * 3600.0 * (6 - i)  # 0 is the oldest
        os.utime(d / nc.MARKER, (now - age, now - age))
        marked.append(d)
    foreign = tmp_path / "not-vsc"
    foreign.mkdir()
    (foreign / "data").write_text("keep me")
    old_file = tmp_path / "loose.txt"
    old_file.write_text("keep me too")
    removed = nc.prune(tmp_path, keep=3, recent=3600.0, current=marked[0])
    assert sorted(removed) == sorted(marked[1:3])
    assert all(d.is_dir() for d in [marked[0], *marked[3:]])
    assert foreign.is_dir() and old_file.is_file()
    # beyond `keep`, one used less than `recent` ago is kept too
    os.utime(marked[3] / nc.MARKER, (now - 10.0, now - 10.0))
    os.utime(marked[5] / nc.MARKER, (now - 20.0, now - 20.0))
    assert sorted(nc.prune(tmp_path, keep=1, recent=3600.0)) == [marked[0], marked[4]]
    assert marked[3].is_dir() and marked[5].is_dir() and foreign.is_dir()


def test_the_locator_is_first_and_only_takes_vsc_files():
    """VscCacheLocator is numba's first locator; functions outside vsc get numba's own."""
    assert nc._CACHE_IMPL._locator_classes[0] is nc.VscCacheLocator

    def outside():  # pragma: no cover - never called
        return 0

    assert nc.VscCacheLocator.from_function(outside, __file__) is None


def test_unwritable_user_cache_falls_back_to_a_temporary_folder(tmp_path, monkeypatch):
    """XDG_CACHE_HOME that cannot hold a folder (here: a file) gives <tempdir>/vsc-numba-cache-*."""
    import tempfile

    from numba.core import config

    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setattr(config, "CACHE_DIR", "")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))
    base = nc.cache_base()
    assert base.parent == Path(tempfile.gettempdir())
    assert base.name.startswith("vsc-numba-cache-")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "ok"))
    assert nc.cache_base() == tmp_path / "ok" / "vsc" / "numba"


def test_cache_base_of_the_build_hook_only_reads(tmp_path, monkeypatch):
    """cache_base(setting, create=False) names the cache a user's run would use.

    It creates nothing: an explicit NUMBA_CACHE_DIR, else the existing user cache (else the
    temporary fallback).
    """
    from numba.core import config

    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path / "this-process"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert nc.cache_base("", create=False).name.startswith("vsc-numba-cache-")
    assert nc.cache_base(str(tmp_path / "user"), create=False) == tmp_path / "user" / "vsc"
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "nothing created"
    (tmp_path / "xdg" / "vsc" / "numba").mkdir(parents=True)
    assert nc.cache_base("", create=False) == tmp_path / "xdg" / "vsc" / "numba"
    assert nc.cache_base() == tmp_path / "this-process" / "vsc"


def _fake_precompiled(root: Path, key: str) -> Path:
    """A precompiled folder of ``key`` as setup.py ships it: an index, its data, no marker."""
    source = root / key
    (source / "simulation").mkdir(parents=True)
    (source / "simulation" / "m.f-1.py311.nbi").write_bytes(b"index")
    (source / "simulation" / "m.f-1.py311.1.nbc").write_bytes(b"data")
    return source


def test_seed_copies_the_precompiled_key_once_into_an_empty_user_cache(tmp_path, monkeypatch):
    """The package's _precompiled/<key> fills an empty key directory, once, nothing more."""
    monkeypatch.setattr(nc, "PRECOMPILED", tmp_path / "pkg" / "_precompiled")
    key = nc.source_key()
    _fake_precompiled(nc.PRECOMPILED, key)
    user = nc.cache_dir(key, tmp_path / "user")  # new: only the marker
    copied = nc.seed(user)
    assert sorted(p.relative_to(user).as_posix() for p in copied) == [
        "simulation/m.f-1.py311.1.nbc", "simulation/m.f-1.py311.nbi"]
    assert (user / "simulation" / "m.f-1.py311.nbi").read_bytes() == b"index"
    assert (user / nc.MARKER).is_file()
    assert not list(user.rglob("*.tmp"))
    (user / "simulation" / "m.f-1.py311.nbi").write_bytes(b"numba wrote this later")
    assert nc.seed(user) == []  # once: the directory holds an index now
    assert (user / "simulation" / "m.f-1.py311.nbi").read_bytes() == b"numba wrote this later"


def test_seed_never_overwrites_and_ignores_a_foreign_key(tmp_path, monkeypatch):
    """An existing user cache stays as it is; a precompiled folder of another key is unused."""
    monkeypatch.setattr(nc, "PRECOMPILED", tmp_path / "pkg" / "_precompiled")
    key = nc.source_key()
    _fake_precompiled(nc.PRECOMPILED, key)
    compiled = nc.cache_dir(key, tmp_path / "a")  # the user compiled something already
    (compiled / "dynamics").mkdir()
    (compiled / "dynamics" / "own.g-2.py311.nbi").write_bytes(b"mine")
    assert nc.seed(compiled) == []
    assert sorted(p.name for p in compiled.rglob("*") if p.is_file()) == [
        "own.g-2.py311.nbi", nc.MARKER]
    partial = nc.cache_dir(key, tmp_path / "b")  # no index, but a file of the same name
    (partial / "simulation").mkdir()
    (partial / "simulation" / "m.f-1.py311.1.nbc").write_bytes(b"not from the wheel")
    assert [p.name for p in nc.seed(partial)] == ["m.f-1.py311.nbi"]
    assert (partial / "simulation" / "m.f-1.py311.1.nbc").read_bytes() == b"not from the wheel"
    other = "0123456789abcdef" if key != "0123456789abcdef" else "fedcba9876543210"
    foreign = nc.cache_dir(other, tmp_path / "c")
    assert nc.seed(foreign) == []  # _precompiled holds only `key`
    assert [p.name for p in foreign.iterdir()] == [nc.MARKER]
    assert nc.seed(nc.cache_dir(key, tmp_path / "d"), source=tmp_path / "missing") == []


def test_a_seeded_cache_is_a_numba_cache_hit(tmp_path):
    """Code compiled under one base, copied by seed under another, loads without compiling."""
    built = _probe(_env(NUMBA_CACHE_DIR=str(tmp_path / "build")))
    assert built["misses"] == 1
    key = nc.source_key()
    user = nc.cache_dir(key, tmp_path / "user" / "vsc")
    assert nc.seed(user, source=tmp_path / "build" / "vsc" / key)
    loaded = _probe(_env(NUMBA_CACHE_DIR=str(tmp_path / "user")))
    assert (loaded["hits"], loaded["misses"]) == (1, 0)
    assert loaded["u"] == built["u"] == [1.0, -1.0]


def test_the_source_key_ignores_the_precompiled_folder(tmp_path):
    """Build output under _precompiled/ (even a .py) does not change the key."""
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "a.py").write_text("x = 1\n")
    key = nc.source_key(package)
    (package / "_precompiled" / key).mkdir(parents=True)
    (package / "_precompiled" / key / "stray.py").write_text("y = 2\n")
    assert nc.source_key(package) == key


#: A fresh (uncached) njit caller of the generic stiffness kernels on a StiffnessTable: it
#: loads the table's generated branch functions from the cache when a process before
#: compiled them (the case that once failed while numba rebuilt their environment).
_TABLE_PROBE = """
import json
import numpy as np
from numba import njit
from vsc.stiffness import PreloadMechanism
from vsc.stiffness.kernels import joint_beta_gamma, joint_fg, stiffness_table

@njit
def probe(p):
    return joint_fg(p, 1, 40.0, 0.01)[0] + joint_beta_gamma(p, 1, 0.01, 40.0, 0.5)[0]

print(json.dumps({"value": probe(stiffness_table(PreloadMechanism().compiled_params(2)))}))
"""


def test_generated_table_kernels_load_from_the_cache_in_a_later_process(tmp_path):
    """A second process compiling a new caller reuses the cached table branches, same value."""
    env = _env(XDG_CACHE_HOME=str(tmp_path))
    runs = [subprocess.run([sys.executable, "-c", _TABLE_PROBE], env=env, capture_output=True,
                           text=True, timeout=300, cwd=VSC_ROOT) for _ in range(2)]
    for run in runs:
        assert run.returncode == 0, run.stderr[-2000:]
    values = [json.loads(r.stdout.strip().splitlines()[-1])["value"] for r in runs]
    assert values[0] == values[1] and np.isfinite(values[0])
    assert list((tmp_path / "vsc" / "numba").glob("*/stiffness/kernels._table_fg-*.nbi"))


# --------------------------------------------------------------------------------------
# A cache that heals itself: unreadable entries, concurrent writers, an unusable key path.
# --------------------------------------------------------------------------------------

#: A child process that loads vsc._numba_cache on its own (numba and numpy only, not the
#: rest of vsc: cheap) and calls the small cached njit functions of the module `tiny` in
#: the folder argv[1] on the arguments of `CALLS`; it prints, per function, the values and
#: numba's cache hits and misses. With argv[2] = a file name it first writes
#: ``<argv[2]>.<pid>.ready`` and then waits for that file (a start line for concurrent
#: children).
_TINY_CHILD = """
import importlib.util, json, os, sys, time
spec = importlib.util.spec_from_file_location("vsc_numba_cache_alone", {module!r})
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
if os.environ.get("SLOW_SAVE"):  # a slow file system: the index is written late
    save_index = module.HealingCacheFile._save_index
    def slow(self, overloads):
        time.sleep(float(os.environ["SLOW_SAVE"]))
        save_index(self, overloads)
    module.HealingCacheFile._save_index = slow
sys.path.insert(0, sys.argv[1])
if len(sys.argv) > 2:
    open(sys.argv[2] + "." + str(os.getpid()) + ".ready", "w").close()
    while not os.path.exists(sys.argv[2]):
        time.sleep(0.005)
import numpy as np
import tiny
calls = {calls!r}
out = {{}}
for name, args in calls:
    f = getattr(tiny, name)
    values = [float(np.sum(f(*[eval(a) for a in arg]))) for arg in args]
    out[name] = {{"values": values, "hits": sum(f.stats.cache_hits.values()),
                 "misses": sum(f.stats.cache_misses.values())}}
print(json.dumps(out))
"""

_TINY_MODULE = '''
from numba import njit

@njit(cache=True)
def f1(x):
    return 2.0 * x + 1.0

@njit(cache=True)
def f2(x):
    return x * x - 3.0

@njit(cache=True)
def f3(x):
    return x / 4.0 + 0.5

@njit(cache=True)
def f4(x):
    return 7.0 - x

@njit(cache=True)
def f5(x):
    return x * 0.125

@njit(cache=True)
def f6(x):
    return x - 0.25
'''

#: The five unreadable states of a cache entry and how to make each from a good file.
CORRUPTIONS = {
    "empty index": (".nbi", lambda data: b""),
    "truncated index": (".nbi", lambda data: data[: len(data) // 2]),
    "garbage index": (".nbi", lambda data: b"\x80\x05not a numba index at all" * 8),
    "empty data": (".nbc", lambda data: b""),
    "garbage data": (".nbc", lambda data: bytes(range(256)) * 4),
    "truncated data": (".nbc", lambda data: data[: len(data) // 2]),
}


def _tiny(tmp_path: Path, calls, start: Path | None = None, spawn: bool = False,
          **extra: str):
    """Run the tiny child in `tmp_path` (cache under tmp_path/cache); its JSON and stderr."""
    folder = tmp_path / "src"
    folder.mkdir(exist_ok=True)
    (folder / "tiny.py").write_text(_TINY_MODULE)
    code = _TINY_CHILD.format(module=str(Path(nc.__file__).resolve()), calls=calls)
    env = _env(NUMBA_CACHE_DIR=str(tmp_path / "cache"), **extra)
    argv = [sys.executable, "-c", code, str(folder)] + ([str(start)] if start else [])
    if spawn:
        return subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
    run = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    return json.loads(run.stdout.strip().splitlines()[-1]), run.stderr


def test_every_unreadable_cache_entry_is_discarded_and_recompiled(tmp_path):
    """Each corrupt variant is a noted miss, recompiled, rewritten, same value, no failure."""
    names = [f"f{i}" for i in range(1, len(CORRUPTIONS) + 1)]
    calls = [(name, [["1.5"]]) for name in names]
    clean, _ = _tiny(tmp_path, calls)
    assert all(clean[name]["misses"] == 1 for name in names)
    spoilt = {}
    for name, (variant, (suffix, spoil)) in zip(names, CORRUPTIONS.items()):
        [path] = (tmp_path / "cache").rglob(f"tiny.{name}-*{suffix}")
        path.write_bytes(spoil(path.read_bytes()))
        spoilt[name] = (variant, path)
    healed, stderr = _tiny(tmp_path, calls)
    for name, (variant, path) in spoilt.items():
        assert healed[name]["values"] == clean[name]["values"], variant
        assert (healed[name]["hits"], healed[name]["misses"]) == (0, 1), variant
        assert str(path) in stderr, f"{variant}: no note naming {path}"
    assert stderr.count("vsc: note: ignoring the unreadable numba cache") == len(CORRUPTIONS)
    again, stderr = _tiny(tmp_path, calls)  # healed: every entry loads, no note
    assert all((again[n]["hits"], again[n]["misses"]) == (1, 0) for n in names)
    assert "vsc: note" not in stderr
    assert [again[n]["values"] for n in names] == [clean[n]["values"] for n in names]


def test_concurrent_writers_of_one_function_keep_its_index_whole(tmp_path):
    """Two processes saving different overloads of one function at once: all stay loadable.

    numba reads the index, adds its entry and writes the index back; without the lock two
    writers can lose each other's entries or pair one's index entry with the other's data
    file. The children write their index 0.3 s late (a slow file system) so that their
    saves overlap. Afterwards a third process must load every overload with its value.
    """
    signatures = ["1.5", "np.int64(3)", "np.float32(2.5)", "np.ones(3)", "np.ones(3, np.float32)",
                  "np.ones((2, 2))", "np.int32(5)", "np.arange(4)"]
    start = tmp_path / "start"
    halves = (signatures[0::2], signatures[1::2])  # different overloads, one index
    children = [_tiny(tmp_path, [("f1", [[s] for s in half])], start=start, spawn=True,
                      SLOW_SAVE="0.3") for half in halves]
    deadline = time.monotonic() + 120
    while len(list(tmp_path.glob("start.*.ready"))) < len(children):  # at the start line
        assert all(child.poll() is None for child in children)
        assert time.monotonic() < deadline
        time.sleep(0.01)
    start.write_text("go")
    for child in children:
        out, err = child.communicate(timeout=300)
        assert child.returncode == 0, err[-3000:]
    loaded, stderr = _tiny(tmp_path, [("f1", [[s] for s in signatures])])
    expected = [float(np.sum(2.0 * eval(s) + 1.0)) for s in signatures]  # noqa: S307
    assert np.allclose(loaded["f1"]["values"], expected, rtol=1e-6)
    assert (loaded["f1"]["hits"], loaded["f1"]["misses"]) == (len(signatures), 0)
    assert "vsc: note" not in stderr
    assert not list((tmp_path / "cache").rglob("*.tmp.*"))


def _probe_run(env: dict[str, str]) -> tuple[dict, str]:
    """The probe's JSON and its stderr (the run must succeed)."""
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                         text=True, timeout=300, cwd=VSC_ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1]), out.stderr


def _package_indexes() -> set[Path]:
    """Every numba index file inside the vsc package folder (vsc must never write one)."""
    return set((VSC_ROOT / "vsc").rglob("*.nbi"))


def test_a_key_path_that_is_a_file_falls_back_to_the_temporary_base(tmp_path):
    """<base>/<key> a file: a note, the temp base is used; both blocked: compiled, uncached.

    Never an index in the package folder (numba's own locators would write there).
    """
    key = nc.source_key()
    blocked = tmp_path / "cache" / "vsc" / key
    blocked.parent.mkdir(parents=True)
    blocked.write_text("a file where the key folder belongs")
    before = _package_indexes()
    temp = tmp_path / "tmp"
    temp.mkdir()
    env = _env(NUMBA_CACHE_DIR=str(tmp_path / "cache"), TMPDIR=str(temp))
    first, stderr = _probe_run(env)
    fallback = temp / f"vsc-numba-cache-{os.getuid()}" / key
    assert Path(first["path"]) == fallback / "simulation"
    assert f"numba cache folder {blocked} is not a writable folder; using {fallback}" in stderr
    assert first["u"] == [1.0, -1.0] and first["misses"] == 1
    assert _probe_run(env)[0]["hits"] == 1  # the fallback is a working cache
    assert blocked.read_text() == "a file where the key folder belongs"
    other = tmp_path / "tmp2"
    (other / f"vsc-numba-cache-{os.getuid()}").mkdir(parents=True)
    (other / f"vsc-numba-cache-{os.getuid()}" / key).write_text("blocked too")
    env = _env(NUMBA_CACHE_DIR=str(tmp_path / "cache"), TMPDIR=str(other))
    for _ in range(2):  # compiled each time, never cached, never failing
        uncached, stderr = _probe_run(env)
        assert uncached["u"] == [1.0, -1.0] and uncached["misses"] == 1, stderr
        assert "is not a writable folder either" in stderr
    assert _package_indexes() == before


#: The five unreadable cache entries of the issue, each given to one entry of a real run.
RUN_CORRUPTIONS = ["empty index", "truncated index", "garbage index", "truncated data",
                   "garbage data"]


def _simulate(env: dict[str, str], out: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "vsc", "simulate", "fig2", "--duration",
                           "0.01", "--no-plot", "--no-html", "--no-progress", "--out",
                           str(out)], env=env, capture_output=True, text=True, timeout=900,
                          cwd=VSC_ROOT)


def test_vsc_simulate_over_each_corrupt_cache_entry_gives_the_same_numbers(tmp_path):
    """Five entries a real run loads spoilt (one per variant): exit 0, a note each, same results.

    The cache starts as a copy of this process's key folder when that holds compiled
    code (the user's own cache is never touched), so the clean run is usually warm.
    """
    from vsc.simulation import Results

    key = nc.source_key()
    cache = tmp_path / "cache"
    mine = nc._ROOT or nc.cache_base() / key
    if mine.is_dir() and any(mine.rglob("*.nbi")):
        shutil.copytree(mine, cache / "vsc" / key,
                        ignore=shutil.ignore_patterns("*.tmp.*", nc.LOCK))
    env = _env(NUMBA_CACHE_DIR=str(cache), NUMBA_DEBUG_CACHE="1")
    clean = _simulate(env, tmp_path / "clean")
    assert clean.returncode == 0, clean.stderr[-3000:]
    if "[cache] data saved to" in clean.stdout:
        # The copy was not warm: the run compiled its loop, and the functions inlined in
        # it are then never loaded again. Spoil what a warm run loads: run it once more.
        shutil.rmtree(tmp_path / "clean")
        clean = _simulate(env, tmp_path / "clean")
        assert clean.returncode == 0, clean.stderr[-3000:]
    pattern = r"\[cache\] data loaded from '([^']+\.nbc)'"
    used = sorted({Path(p) for p in re.findall(pattern, clean.stdout)},
                  key=lambda p: (p.stat().st_size, p.name))
    assert len(used) >= len(RUN_CORRUPTIONS), clean.stdout[-2000:]
    spoilt = []
    for data, variant in zip(used, RUN_CORRUPTIONS):  # the smallest: quick to recompile
        suffix, spoil = CORRUPTIONS[variant]
        # <base>.<number>.nbc holds the data of the index <base>.nbi
        path = data if suffix == ".nbc" else data.with_name(data.name.rsplit(".", 2)[0]
                                                            + ".nbi")
        path.write_bytes(spoil(path.read_bytes()))
        spoilt.append(path)
    healed = _simulate(env, tmp_path / "healed")
    assert healed.returncode == 0, healed.stderr[-3000:]
    for path in spoilt:
        assert str(path) in healed.stderr, f"no note naming {path}: {healed.stderr[-3000:]}"
    a, b = (Results.load(tmp_path / name / "results.npz") for name in ("clean", "healed"))
    for field in ("t", "q", "dq", "theta", "dtheta", "s", "ds", "tau", "u_k", "k"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
