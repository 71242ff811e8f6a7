"""Durable files: the one owner of how results reach the disk, and of who may write them.

Every file of results (evolve's run directories, PPO directories, the landscape's chunks, the
evaluate tables, grid.json, `tvox view`'s page) is written by `atomic_write`: a temporary file
beside it, flushed and fsync'ed, renamed into place, the directory fsync'ed. A reader sees the
old file or the new one, never part of one, and a crash leaves the last complete version.

A write that fails (a full disk, a read-only or forbidden directory: ENOSPC, EROFS, EACCES) raises
`RunDirWriteError`, one line naming the file and the cause; the temporary file is removed and
what was there before is intact, so rerunning the same command once the disk has room resumes.

One writer at a time: `RunLock` is a lock file per run directory, grid directory or results
table. It is a small JSON file created with ``O_CREAT | O_EXCL`` (atomic on local filesystems and
on NFSv3+, the shared filesystems Ray workers use) that names its holder: host, PID, the PID's
start time (so a recycled PID is not mistaken for the holder) and what it is writing. While held,
a daemon thread refreshes the file's modification time every `HEARTBEAT_S` seconds.

Why not `filelock`: its `FileLock` uses flock/fcntl, which some NFS set-ups do not honour across
hosts and which cannot say who holds a lock; its `SoftFileLock` is the same O_EXCL file, but it
neither names the holder nor recognises one that is gone. Both are needed here: a second writer
is refused in one line naming the holder, and a lock left by a killed process or a lost Ray node
is taken over.

When is a lock stale (taken over with a warning)?

- Held from this host: when its PID is not alive, or is alive with another start time.
- Held from another host (PIDs cannot be checked): when its heartbeat is older than `stale_s`
  (default `STALE_S` = 120 s, or the environment variable TVOX_LOCK_STALE_S). The age is measured
  against the filesystem's own clock (the modification time of a file just created beside it),
  so clocks that differ between hosts do not matter. `wait_s` lets a caller wait for that (a Ray
  task rerun after its node was lost waits; a command typed by a user is refused at once).

Taking over is itself serialised by a second O_EXCL file (``NAME.break``), so two processes that
both find a stale lock do not both win. A break file older than `BREAK_STALE_S` (its holder died
while breaking) is removed.

A writer whose lock was taken over (it was paused, or its node was cut off, for longer than
`stale_s`) must not go on: `atomic_write(..., lock_file=L)` first reads L, and when L names
another process it raises `LockTakenOverError` (one line naming the new holder) before anything
is written. The lock file is the record, not this process's memory, so the check needs no state
of its own; it stops the displaced writer while the new holder holds the lock (a lock already
released again by the new holder no longer says who owns the directory). The heartbeat also
logs the takeover when it sees it.

This module imports nothing else of the package, so every layer may use it.
"""
from __future__ import annotations

import errno
import json
import logging
import os
import shutil
import socket
import threading
import time
import uuid
from contextlib import contextmanager
from pathlib import Path

HEARTBEAT_S = 15.0
STALE_S = 120.0
BREAK_STALE_S = 30.0
POLL_S = 0.5

log = logging.getLogger("taichi_vox")


class RunLockedError(ValueError):
    """Another live writer holds the lock (the message names host, PID and the lock file)."""


class RunDirWriteError(OSError):
    """A file could not be written (full disk, read-only or forbidden directory): one line naming
    the file and the cause; what was there before is intact."""

    def __init__(self, path, exc: OSError):
        super().__init__(exc.errno, exc.strerror or str(exc))
        self.filename = str(path)
        code = errno.errorcode.get(exc.errno, "") if exc.errno else ""
        self.message = (f"cannot write {path}: {exc.strerror or exc}" + (f" ({code})" if code else "")
                        + "; nothing earlier was lost: make room or fix the permissions, then rerun the "
                          "same command to resume")

    def __str__(self) -> str:
        return self.message


class LockTakenOverError(RunDirWriteError):
    """This process's writer lock was taken over by another process: it must write nothing more
    there (one line naming the file, the lock and its new holder)."""

    def __init__(self, path, lock_file, holder: dict):
        OSError.__init__(self, errno.EBUSY, "writer lock taken over")
        self.filename = str(path)
        self.holder = holder
        self.message = (f"cannot write {path}: its writer lock {lock_file} was taken over by another process "
                        f"({_describe(holder)}), which owns it now; this process stops writing there")


def _process_start(pid: int) -> str | None:
    """A token for when `pid` started (Linux: /proc/PID/stat field 22), None where unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[19]  # fields after the command name; 22nd overall


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, owned by someone else
        return True
    return True


def _describe(rec: dict) -> str:
    return f"host {rec.get('host', '?')}, PID {rec.get('pid', '?')}"


def _stale_s() -> float:
    try:
        return float(os.environ.get("TVOX_LOCK_STALE_S", STALE_S))
    except ValueError:
        return STALE_S


class RunLock:
    """A held-or-not lock on `path` (the lock file itself); use as a context manager.

    `what` says in messages what is being written ('run', 'grid', 'table'). Missing parent
    directories are created on acquire; those that are empty again on release are removed, so
    a command refused after locking leaves nothing behind.
    """

    def __init__(self, path, what: str = "run", stale_s: float | None = None, wait_s: float = 0.0,
                 heartbeat_s: float = HEARTBEAT_S):
        self.path = Path(path)
        self.what = what
        self.stale_s = _stale_s() if stale_s is None else float(stale_s)
        self.wait_s = float(wait_s)
        self.heartbeat_s = float(heartbeat_s)
        self.token = uuid.uuid4().hex
        self.lost = False  # set by the heartbeat when another process took the lock over
        self._created: list[Path] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __repr__(self) -> str:
        return f"RunLock({str(self.path)!r}, held={self.held})"

    @property
    def held(self) -> bool:
        return self._thread is not None

    # ------------------------------------------------------------ the holder record

    def _record(self) -> dict:
        pid = os.getpid()
        return {"host": socket.gethostname(), "pid": pid, "pid_start": _process_start(pid),
                "token": self.token, "what": self.what, "since": time.time()}

    @staticmethod
    def read_holder(path) -> dict | None:
        """The holder record of lock file `path`, {} when unreadable, None when there is none."""
        try:
            text = Path(path).read_text()
        except FileNotFoundError:
            return None
        except OSError:
            return {}
        try:
            rec = json.loads(text)
        except ValueError:
            return {}
        return rec if isinstance(rec, dict) else {}

    def _why_stale(self, rec: dict) -> str | None:
        """Why the holder `rec` is gone (the lock may be taken over), or None while it may be alive."""
        host, pid = rec.get("host"), rec.get("pid")
        if host == socket.gethostname() and isinstance(pid, int):
            if not _pid_alive(pid):
                return f"PID {pid} is not running"
            start = rec.get("pid_start")
            now = _process_start(pid)
            if start is not None and now is not None and start != now:
                return f"PID {pid} now belongs to another process"
            return None
        age = self._heartbeat_age()
        if age is not None and age > self.stale_s:
            return f"no heartbeat for {age:.0f} s (over {self.stale_s:.0f} s)"
        return None

    def _heartbeat_age(self) -> float | None:
        """Seconds since the lock file was last touched, by the filesystem's clock."""
        probe = self.path.with_name(f".{self.path.name}.{self.token}.now")
        try:
            probe.write_bytes(b"")
            now = probe.stat().st_mtime
            probe.unlink()
            return now - self.path.stat().st_mtime
        except FileNotFoundError:
            return None
        except OSError:
            return time.time() - self.path.stat().st_mtime if self.path.exists() else None

    # ------------------------------------------------------------ acquire / release

    def _mkdirs(self) -> None:
        missing = []
        d = self.path.parent
        while not d.exists():
            missing.append(d)
            d = d.parent
        for d in reversed(missing):
            try:
                d.mkdir()
            except FileExistsError:
                continue
            self._created.append(d)

    def _create(self) -> bool:
        """Try to create the lock file with our record; False when it exists."""
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            return False
        try:
            os.write(fd, (json.dumps(self._record()) + "\n").encode())
            os.fsync(fd)
        except OSError:
            os.close(fd)
            self.path.unlink(missing_ok=True)
            raise
        os.close(fd)
        return True

    def _break_stale(self, rec: dict, why: str) -> bool:
        """Remove the stale lock `rec` (under the break file); True when it was removed by us."""
        brk = self.path.with_name(self.path.name + ".break")
        try:
            fd = os.open(brk, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            try:
                if time.time() - brk.stat().st_mtime > BREAK_STALE_S:
                    brk.unlink(missing_ok=True)
            except FileNotFoundError:
                pass
            return False
        os.close(fd)
        try:
            if self.read_holder(self.path) != rec:  # changed meanwhile: someone else broke it
                return False
            self.path.unlink(missing_ok=True)
        finally:
            brk.unlink(missing_ok=True)
        log.warning("taking over the %s lock %s from %s: %s", self.what, self.path, _describe(rec), why)
        return True

    def acquire(self) -> "RunLock":
        """Take the lock, or raise RunLockedError naming the live holder (after `wait_s`)."""
        if self.held:
            raise RuntimeError(f"{self!r} is already held")
        self._mkdirs()
        deadline = time.monotonic() + self.wait_s
        try:
            while True:
                if self._create():
                    break
                rec = self.read_holder(self.path)
                if rec is None:
                    continue  # released between our two looks
                why = self._why_stale(rec)
                if why is not None:
                    if not self._break_stale(rec, why):
                        time.sleep(0.05)  # another process is breaking it
                    continue
                if time.monotonic() >= deadline:
                    raise RunLockedError(
                        f"{self.path.parent} is being written by another process ({_describe(rec)}, "
                        f"lock file {self.path}); wait for it to finish or stop it"
                        + ("" if rec.get("host") == socket.gethostname() else
                           f" (a lock from another host is taken over after {self.stale_s:.0f} s without heartbeat)")
                    )
                time.sleep(POLL_S)
        except BaseException:
            self._remove_created()
            raise
        self._stop.clear()
        self._thread = threading.Thread(target=self._beat, name=f"lock-heartbeat {self.path}", daemon=True)
        self._thread.start()
        return self

    def _beat(self) -> None:
        while not self._stop.wait(self.heartbeat_s):
            rec = self.read_holder(self.path)
            if rec is None or rec.get("token") != self.token:
                self.lost = True
                log.warning("the %s lock %s was taken over by %s; this process writes nothing more there",
                            self.what, self.path, _describe(rec or {}))
                return
            try:
                os.utime(self.path)
            except OSError:
                pass

    def release(self) -> None:
        """Stop the heartbeat and remove the lock file (if it is still ours)."""
        if not self.held:
            return
        self._stop.set()
        self._thread.join()
        self._thread = None
        rec = self.read_holder(self.path)
        if rec is not None and rec.get("token") == self.token:
            self.path.unlink(missing_ok=True)
        self._remove_created()

    def _remove_created(self) -> None:
        for d in reversed(self._created):
            try:
                d.rmdir()
            except OSError:  # not empty: something was written there
                break
        self._created = []

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


# ---------------------------------------------------------------- writing files

def is_this_process(rec: dict) -> bool:
    """Whether the holder record `rec` names this process (host, PID and the PID's start time)."""
    pid = os.getpid()
    start = rec.get("pid_start")
    return (rec.get("host") == socket.gethostname() and rec.get("pid") == pid
            and (start is None or start == _process_start(pid)))


def check_writer(lock_file, path) -> None:
    """LockTakenOverError (about writing `path`) when the lock file `lock_file` names another
    process; nothing when it names this one or does not exist (a writer that takes no lock)."""
    rec = RunLock.read_holder(lock_file)
    if rec is not None and not is_this_process(rec):
        raise LockTakenOverError(path, lock_file, rec)


def fsync_dir(path) -> None:
    """Make a rename inside directory `path` durable (where directories can be opened)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


@contextmanager
def writing(path, *cleanup):
    """OSError inside -> RunDirWriteError naming `path`; the `cleanup` paths are removed first."""
    try:
        yield
    except OSError as exc:
        for p in map(Path, cleanup):
            try:
                shutil.rmtree(p) if p.is_dir() else p.unlink(missing_ok=True)
            except OSError:
                pass
        if isinstance(exc, RunDirWriteError):  # an inner write already named its file
            raise
        raise RunDirWriteError(path, exc) from exc


def atomic_write(path, data: bytes, lock_file=None) -> None:
    """Write `data` to `path` via a temporary file in the same directory, fsync and a rename.

    With `lock_file`, the writer lock that guards `path`: LockTakenOverError, before anything
    is written, when another process holds it now."""
    path = Path(path)
    if lock_file is not None:
        check_writer(lock_file, path)
    tmp = path.with_name(f".{path.name}.tmp")
    with writing(path, tmp):
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    fsync_dir(path.parent)


def make_dirs(path) -> None:
    """mkdir -p `path`, a failure being RunDirWriteError naming it."""
    with writing(path):
        Path(path).mkdir(parents=True, exist_ok=True)


__all__ = ["atomic_write", "writing", "fsync_dir", "make_dirs", "check_writer", "is_this_process",
           "RunDirWriteError", "LockTakenOverError", "RunLock", "RunLockedError", "HEARTBEAT_S", "STALE_S"]
