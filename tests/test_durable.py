"""`taichi_vox.durable`, the one owner of durable files: the atomic write, its one-line error,
and the refusal of a writer whose lock another process holds now. (The lock's own rules are
tested with the run directories that use it, tests/evo/test_run_lock.py.)"""
from __future__ import annotations

import ast
import errno
import json
import logging
import os
import socket
import time
from pathlib import Path

import pytest

from taichi_vox import durable
from taichi_vox.durable import LockTakenOverError, RunDirWriteError, RunLock, atomic_write, check_writer

PACKAGE = Path(durable.__file__).parent


def other_holder(path, **fields):
    rec = {"host": "node-elsewhere", "pid": 4242, "pid_start": None, "token": "theirs", "what": "run", "since": 0.0}
    rec.update(fields)
    Path(path).write_text(json.dumps(rec))
    return rec


def test_atomic_write_replaces_the_file_whole_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "a.json"
    atomic_write(path, b"one")
    atomic_write(path, b"two")
    assert path.read_bytes() == b"two" and [p.name for p in tmp_path.iterdir()] == ["a.json"]


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EROFS, errno.EACCES])
def test_a_failed_write_is_one_line_and_keeps_the_old_file(tmp_path, monkeypatch, code):
    path = tmp_path / "a.json"
    atomic_write(path, b"old")

    def fsync(fd):
        raise OSError(code, os.strerror(code))
    monkeypatch.setattr(os, "fsync", fsync)
    with pytest.raises(RunDirWriteError) as err:
        atomic_write(path, b"new")
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"cannot write {path}: {os.strerror(code)} ({errno.errorcode[code]})")
    assert err.value.errno == code and err.value.filename == str(path)
    assert path.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_a_write_guarded_by_a_lock_another_process_holds_is_refused_before_anything_is_written(tmp_path):
    path, lock = tmp_path / "a.json", tmp_path / "writer.lock"
    atomic_write(path, b"old", lock_file=lock)  # no lock file: a writer that takes none
    with RunLock(lock):
        atomic_write(path, b"mine", lock_file=lock)  # ours
        other_holder(lock)
        with pytest.raises(LockTakenOverError) as err:
            atomic_write(path, b"late", lock_file=lock)
    msg = str(err.value)
    assert "\n" not in msg and msg == (f"cannot write {path}: its writer lock {lock} was taken over by another "
                                       "process (host node-elsewhere, PID 4242), which owns it now; this process "
                                       "stops writing there")
    assert isinstance(err.value, RunDirWriteError)  # every command's write-error handling catches it
    assert path.read_bytes() == b"mine" and sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "writer.lock"]
    assert json.loads(lock.read_text())["token"] == "theirs"  # the release left the new holder's lock


def test_a_lock_of_this_process_with_another_start_time_is_not_ours(tmp_path):
    """Our PID, but started at another time: a recycled PID's record (another process's)."""
    lock = tmp_path / "writer.lock"
    other_holder(lock, host=socket.gethostname(), pid=os.getpid(), pid_start="1")
    with pytest.raises(LockTakenOverError, match=f"PID {os.getpid()}"):
        check_writer(lock, tmp_path / "a.json")


def test_the_heartbeat_logs_a_takeover(tmp_path, caplog):
    lock = tmp_path / "writer.lock"
    held = RunLock(lock, heartbeat_s=0.05).acquire()
    try:
        with caplog.at_level(logging.WARNING, logger="taichi_vox"):
            other_holder(lock)
            deadline = time.monotonic() + 10
            while not held.lost and time.monotonic() < deadline:
                time.sleep(0.02)
    finally:
        held.release()
    assert held.lost and "was taken over by host node-elsewhere, PID 4242" in caplog.text
    assert "writes nothing more there" in caplog.text


def _source_files():
    return [(p, p.read_text()) for p in sorted(PACKAGE.rglob("*.py"))]


def test_durable_imports_nothing_else_of_the_package():
    """It sits at the bottom of the layering: every layer may use it."""
    tree = ast.parse(Path(durable.__file__).read_text())
    imports = [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert all(isinstance(n, ast.Import) or n.level == 0 for n in imports)
    assert not [a.name for n in imports for a in n.names if a.name.startswith("taichi_vox")]
    assert not [n.module for n in imports if isinstance(n, ast.ImportFrom) and (n.module or "").startswith("taichi_vox")]


def test_the_atomic_write_is_defined_once():
    """No other module flushes a file to disk or defines an atomic write of its own."""
    offenders = []
    for path, text in _source_files():
        if path.name == "durable.py" and path.parent == PACKAGE:
            continue
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and "atomic" in node.name:
                offenders.append(f"{path.relative_to(PACKAGE)}: def {node.name}")
            if isinstance(node, ast.Attribute) and node.attr == "fsync":
                offenders.append(f"{path.relative_to(PACKAGE)}:{node.lineno}: os.fsync")
    assert not offenders, offenders
