"""vsc._numba_cache: vsc's numba cache lives in a user directory keyed on its source content."""

from __future__ import annotations

import json
import os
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
