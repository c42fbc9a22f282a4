"""Tests of the output rules: vsc._output (run folders) and vsc._io (files).

Nothing of the user's is replaced; leftovers of killed runs are cleared only when they are
provably vsc's.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from vsc import _output
from vsc._io import MARK, check_output_file, write_atomic
from vsc._output import (
    MANIFEST,
    RunFolder,
    check_run_folder,
    foreign_entries,
    remove_leftovers,
    unsafe_reason,
)
from vsc.exceptions import OutputExistsError, OutputLocationError, OutputNotOursError


def dead_pid() -> int:
    """The id of a process that has ended (and was reaped)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def published(folder: Path, files: dict[str, bytes]) -> Path:
    """A run folder published by RunFolder with the given files."""
    with RunFolder(folder, force=True) as run:
        for name, data in files.items():
            run.path(name).write_bytes(data)
            run.add(name)
        run.publish()
    return folder


def test_unsafe_places_are_named(tmp_path, monkeypatch):
    """/, the home folder, the current folder and its parents are never run folders."""
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    monkeypatch.setenv("HOME", str(tmp_path / "a"))
    assert "root" in unsafe_reason(Path("/"))
    assert "current folder" in unsafe_reason(Path("."))
    assert "current folder" in unsafe_reason(Path(".."))
    assert "home" in unsafe_reason(tmp_path / "a") or "current" in unsafe_reason(tmp_path / "a")
    assert unsafe_reason(work / "run") is None
    assert unsafe_reason(tmp_path / "other") is None


def test_run_folder_rule(tmp_path):
    """Missing or empty: written; vsc's run: only with force; anything else: never."""
    check_run_folder(tmp_path / "new", force=False)
    (tmp_path / "empty").mkdir()
    check_run_folder(tmp_path / "empty", force=False)
    run = published(tmp_path / "run", {"results.npz": b"x"})
    with pytest.raises(OutputExistsError, match="--force"):
        check_run_folder(run, force=False)
    check_run_folder(run, force=True)
    assert foreign_entries(run) == []
    (run / "mine.txt").write_text("mine")
    with pytest.raises(OutputNotOursError, match="mine.txt"):
        check_run_folder(run, force=True)
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputLocationError, match="existing file"):
        check_run_folder(tmp_path / "file", force=True)
    (tmp_path / "link").symlink_to(tmp_path / "empty")
    with pytest.raises(OutputNotOursError, match="symbolic link"):
        check_run_folder(tmp_path / "link", force=True)


def test_a_manifest_does_not_vouch_for_folders_or_links(tmp_path):
    """A name the manifest lists that is a folder or a link is not vsc's file."""
    run = published(tmp_path / "run", {"results.npz": b"x", "p.png": b"y"})
    (run / "p.png").unlink()
    (run / "p.png").mkdir()
    assert foreign_entries(run) == ["p.png"]


def test_publish_replaces_atomically_and_leaves_nothing(tmp_path):
    """A second run replaces the first (force) and no staging or backup folder is left."""
    published(tmp_path / "run", {"results.npz": b"first"})
    published(tmp_path / "run", {"results.npz": b"second"})
    assert (tmp_path / "run" / "results.npz").read_bytes() == b"second"
    manifest = json.loads((tmp_path / "run" / MANIFEST).read_text())
    assert manifest["files"] == ["results.npz"] and manifest["staging"] is False
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_an_exception_while_writing_leaves_nothing(tmp_path):
    """KeyboardInterrupt inside the run folder: no staging folder, the old run untouched."""
    published(tmp_path / "run", {"results.npz": b"old"})
    with pytest.raises(KeyboardInterrupt), RunFolder(tmp_path / "run", force=True) as run:
        run.path("results.npz").write_bytes(b"new")
        run.add("results.npz")
        raise KeyboardInterrupt
    assert (tmp_path / "run" / "results.npz").read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_leftovers_of_ended_runs_are_removed(tmp_path):
    """Staging folders, replaced runs and probes of ended processes are removed."""
    pid = dead_pid()
    old = published(tmp_path / f".run.vsc-old-{pid}-xyz", {"results.npz": b"o"})
    staging = tmp_path / f".run.vsc-staging-{pid}-abc"
    staging.mkdir()
    (staging / "results.npz").write_bytes(b"x")
    (staging / ".animation.html.k2j3.tmp").write_bytes(b"half")
    (staging / "plot.png").write_bytes(b"written, not yet added")
    (staging / MANIFEST).write_text(json.dumps({
        "files": ["results.npz"], "pending": ["plot.png"], "pid": pid,
        "host": _output.socket.gethostname()}))
    (staging / f"{MANIFEST}.part").write_text("{")
    probe = tmp_path / f".run.vsc-probe-{pid}-q1"
    probe.write_bytes(b"")
    emptied = tmp_path / f".run.vsc-staging-{pid}-e"  # a removal cut after the manifest
    emptied.mkdir()
    first = tmp_path / f".run.vsc-staging-{pid}-f"  # killed writing its first manifest
    first.mkdir()
    (first / f"{MANIFEST}.part").write_text('{"files": [')
    assert sorted(remove_leftovers(tmp_path)) == sorted([staging, old, probe, emptied, first])
    assert list(tmp_path.iterdir()) == []


def test_leftovers_that_are_not_provably_vsc_are_kept(tmp_path):
    """A live owner, another host, no manifest, an unlisted file, a link: all kept."""
    pid = dead_pid()
    host = _output.socket.gethostname()
    cases = {
        f".r.vsc-staging-{os.getpid()}-a": {"files": [], "pid": os.getpid(), "host": host},
        f".r.vsc-staging-{pid}-b": {"files": [], "pid": pid, "host": "elsewhere"},
        f".r.vsc-staging-{pid}-c": None,
        f".r.vsc-staging-{pid}-d": {"files": [], "pid": pid, "host": host},
    }
    for name, manifest in cases.items():
        (tmp_path / name).mkdir()
        if manifest is not None:
            (tmp_path / name / MANIFEST).write_text(json.dumps(manifest))
        else:
            (tmp_path / name / "results.npz").write_bytes(b"no manifest vouches for it")
    (tmp_path / f".r.vsc-staging-{pid}-d" / "mine.txt").write_text("mine")
    (tmp_path / f".r.vsc-probe-{pid}-e").write_text("not empty")
    (tmp_path / f".r.vsc-old-{pid}-f").symlink_to(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert remove_leftovers(tmp_path) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_output_file_rule(tmp_path):
    """A file vsc wrote is replaced only with force; any other file never."""
    target = tmp_path / "plot.png"
    check_output_file(target, force=False)
    write_atomic(target, f"data {MARK} more".encode())
    with pytest.raises(OutputExistsError, match="--force"):
        check_output_file(target, force=False)
    check_output_file(target, force=True)
    mine = tmp_path / "mine.png"
    mine.write_bytes(b"user's")
    with pytest.raises(OutputNotOursError, match="not written by vsc"):
        check_output_file(mine, force=True)
    with pytest.raises(OutputLocationError, match="does not exist"):
        check_output_file(tmp_path / "no" / "x.png", force=True)
    with pytest.raises(OutputLocationError, match="folder"):
        check_output_file(tmp_path, force=True)


def test_write_atomic_without_overwrite_never_replaces(tmp_path):
    """overwrite=False refuses an existing file and a dangling link, by name.

    The existing entry is untouched and no temporary file is left; a new name is written.
    """
    target = tmp_path / "run.bin"
    target.write_bytes(b"mine")
    link = tmp_path / "link.bin"
    link.symlink_to(tmp_path / "nowhere")
    for path in (target, link):
        with pytest.raises(OutputExistsError, match=re.escape(str(path))):
            write_atomic(path, b"new", overwrite=False)
    assert target.read_bytes() == b"mine" and link.is_symlink()
    assert not (tmp_path / "nowhere").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.bin", "run.bin"]
    assert write_atomic(tmp_path / "new.bin", b"new", overwrite=False).read_bytes() == b"new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.bin", "new.bin", "run.bin"]


def test_write_atomic_reports_os_errors_with_the_file(tmp_path, monkeypatch):
    """An injected ENOSPC while writing: OutputLocationError naming the file, no temp left."""
    import errno

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    target = tmp_path / "big.bin"
    with pytest.raises(OutputLocationError, match=r"big\.bin: No space left .*disk is full"):
        write_atomic(target, b"x" * 100000)
    monkeypatch.undo()
    assert list(tmp_path.iterdir()) == []
