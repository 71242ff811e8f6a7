"""Writer locks of run directories, grids and tables: a live holder refuses a second writer in one
line naming it; a holder that is gone (dead PID, recycled PID, silent other host) is taken over."""
import json
import logging
import multiprocessing
import os
import socket
import subprocess
import sys
import time

import pytest

from taichi_vox.evo import EvolutionConfig, run_evolution
from taichi_vox.evo.grid import GridPlan, run_grid
from taichi_vox.durable import RunLock, RunLockedError, _process_start
from taichi_vox.evo.storage import RunDir, lock_dir, lock_run_dirs

HOST = socket.gethostname()


def write_holder(path, **fields):
    rec = {"host": HOST, "pid": os.getpid(), "pid_start": _process_start(os.getpid()), "token": "x",
           "what": "run", "since": 0.0}
    rec.update(fields)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(rec))
    return rec


def dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_second_writer_is_refused_in_one_line_naming_the_holder(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from taichi_vox.evo.storage import RunDir\n"
         "with RunDir(sys.argv[1]).lock():\n    print('held', flush=True); time.sleep(60)", str(tmp_path / "r")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(RunLockedError) as err:
            RunDir(tmp_path / "r").lock().acquire()
        msg = str(err.value)
        assert "\n" not in msg and f"host {HOST}" in msg and f"PID {holder.pid}" in msg
        assert str(tmp_path / "r" / RunDir.LOCK) in msg
    finally:
        holder.kill()
        holder.wait()


def test_lock_is_released_and_leaves_nothing_behind(tmp_path):
    d = tmp_path / "a" / "b" / "run"
    with RunDir(d).lock() as lock:
        assert lock.held and (d / RunDir.LOCK).is_file()
        rec = json.loads((d / RunDir.LOCK).read_text())
        assert rec["host"] == HOST and rec["pid"] == os.getpid() and rec["what"] == "run"
    assert not (tmp_path / "a").exists()  # the directories it made were empty again
    with RunDir(d).lock():
        (d / "config.json").write_text("{}")
    assert sorted(p.name for p in d.iterdir()) == ["config.json"]


def test_the_same_process_cannot_take_its_own_lock_twice(tmp_path):
    with RunDir(tmp_path).lock():
        with pytest.raises(RunLockedError, match=f"PID {os.getpid()}"):
            RunDir(tmp_path).lock().acquire()


def test_lock_of_a_dead_process_is_taken_over_with_a_warning(tmp_path, caplog):
    pid = dead_pid()
    write_holder(tmp_path / RunDir.LOCK, pid=pid, pid_start=None)
    with caplog.at_level(logging.WARNING, logger="taichi_vox"):
        with RunDir(tmp_path).lock() as lock:
            assert json.loads((tmp_path / RunDir.LOCK).read_text())["token"] == lock.token
    assert f"PID {pid} is not running" in caplog.text and "taking over" in caplog.text
    assert len([r for r in caplog.records if "taking over" in r.getMessage()]) == 1


def test_recycled_pid_is_not_mistaken_for_the_holder(tmp_path, caplog):
    write_holder(tmp_path / RunDir.LOCK, pid_start="1")  # our PID, another start time
    with caplog.at_level(logging.WARNING, logger="taichi_vox"):
        with RunDir(tmp_path).lock():
            pass
    assert "now belongs to another process" in caplog.text


def test_lock_from_another_host_goes_stale_without_heartbeat(tmp_path, caplog):
    path = tmp_path / RunDir.LOCK
    write_holder(path, host="node-elsewhere", pid=1)
    with pytest.raises(RunLockedError, match="host node-elsewhere, PID 1.*after 120 s without heartbeat"):
        RunLock(path, stale_s=120).acquire()
    old = time.time() - 300
    os.utime(path, (old, old))
    with caplog.at_level(logging.WARNING, logger="taichi_vox"):
        with RunLock(path, stale_s=120):
            pass
    assert "no heartbeat for 300 s" in caplog.text or "no heartbeat for 299 s" in caplog.text


def test_waiting_for_another_hosts_lock_to_go_stale(tmp_path):
    path = tmp_path / RunDir.LOCK
    write_holder(path, host="node-elsewhere", pid=1)
    t0 = time.monotonic()
    with RunLock(path, stale_s=1.0, wait_s=10.0):
        waited = time.monotonic() - t0
    assert 0.5 < waited < 5


def test_heartbeat_refreshes_the_lock_and_notices_a_takeover(tmp_path):
    path = tmp_path / RunDir.LOCK
    lock = RunLock(path, heartbeat_s=0.05).acquire()
    try:
        old = time.time() - 1000
        os.utime(path, (old, old))
        time.sleep(0.3)
        assert time.time() - path.stat().st_mtime < 5
        write_holder(path, host="node-elsewhere", token="theirs")
        time.sleep(0.3)
        assert lock.lost
    finally:
        lock.release()
    assert path.exists()  # not ours any more: left for its new holder


def _take_stale(path, results, all_reported):
    try:
        with RunLock(path):
            results.put(os.getpid())
            all_reported.wait(60)  # held until every contender has tried (a busy machine starts them late)
    except RunLockedError:
        results.put(None)


def test_only_one_of_many_takes_over_a_stale_lock(tmp_path):
    path = tmp_path / RunDir.LOCK
    write_holder(path, pid=dead_pid(), pid_start=None)
    ctx = multiprocessing.get_context("fork")
    results, all_reported = ctx.Queue(), ctx.Event()
    procs = [ctx.Process(target=_take_stale, args=(path, results, all_reported)) for _ in range(6)]
    for p in procs:
        p.start()
    got = [results.get(timeout=60) for _ in procs]
    all_reported.set()
    for p in procs:
        p.join()
    assert len([g for g in got if g is not None]) == 1, got


def test_run_evolution_inside_its_own_locks(tmp_path, fake_evaluate, fixed_spec):
    """The lock file does not make a fresh directory look foreign (open_run ignores it)."""
    c = EvolutionConfig(env="walker", size=4, controller="fixed", generations=2, seeds=(1, 2), arch="cpu")
    dirs = [tmp_path / "s1", tmp_path / "s2"]
    with lock_run_dirs(dirs):
        run_evolution(c, dirs, evaluate=fake_evaluate, controller_spec=fixed_spec)
        with pytest.raises(RunLockedError):
            with lock_run_dirs([tmp_path / "s0", tmp_path / "s2"]):
                pass
        assert not (tmp_path / "s0").exists()  # the first lock was given back
    assert not any((d / RunDir.LOCK).exists() for d in dirs)


def test_grid_refuses_a_second_writer(tmp_path):
    plan = GridPlan(settings=("W3",), controllers=("fixed",), seeds=(1,), generations=1,
                    retrain_generations=1, steps=5, arch="cpu")
    with lock_dir(tmp_path / "g", "grid"):
        with pytest.raises(RunLockedError, match=f"PID {os.getpid()}"):
            run_grid(plan, tmp_path / "g")


def test_a_writer_whose_lock_was_taken_over_stops_at_its_next_write(tmp_path, fake_evaluate, fixed_spec):
    """After generation 1 another host takes the lock over (this process seemed gone): the next
    write (generation 2's history) is refused in one line naming the new holder, and nothing in
    the directory changes from then on; the new holder's lock file stays."""
    from taichi_vox.durable import LockTakenOverError

    c = EvolutionConfig(env="walker", size=4, controller="fixed", generations=4, seeds=(1,), arch="cpu",
                        checkpoint_every=1)
    d = tmp_path / "s1"
    lock = d / RunDir.LOCK
    at_takeover = {}

    def take_over(p):
        if p.generation == 1:
            write_holder(lock, host="node-elsewhere", pid=4242, token="theirs")
            at_takeover.update({q.name: q.read_bytes() for q in d.rglob("*") if q.is_file()})

    with pytest.raises(LockTakenOverError) as err:
        with lock_run_dirs([d]):
            run_evolution(c, [d], evaluate=fake_evaluate, controller_spec=fixed_spec, progress=take_over)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"cannot write {d / 'history.parquet'}")
    assert f"writer lock {lock} was taken over" in msg and "host node-elsewhere, PID 4242" in msg
    assert isinstance(err.value, OSError)  # the CLI's one-line write errors catch it
    assert {q.name: q.read_bytes() for q in d.rglob("*") if q.is_file()} == at_takeover
    assert json.loads(lock.read_text())["token"] == "theirs"


def test_a_results_table_and_a_landscape_chunk_are_refused_to_a_displaced_writer(tmp_path):
    import pandas as pd

    from taichi_vox.durable import LockTakenOverError
    from taichi_vox.evo.storage import LandscapeDir, lock_table, write_table

    table = tmp_path / "evaluate-fixed.csv"
    with lock_table(table) as held:
        write_table(table, pd.DataFrame({"a": [1.0]}))
        write_holder(held.path, host="node-elsewhere", pid=4242, token="theirs", what="table")
        with pytest.raises(LockTakenOverError, match="evaluate-fixed.csv.lock was taken over"):
            write_table(table, pd.DataFrame({"a": [2.0]}))
    assert pd.read_csv(table)["a"].tolist() == [1.0]
    store = LandscapeDir(tmp_path / "land")
    write_holder(store.chunk_lock_file(3), host="node-elsewhere", pid=4242, token="theirs")
    frame = pd.DataFrame({"body_id": [7], "generation": [0], "best_fitness": [1.0]})
    with pytest.raises(LockTakenOverError, match="chunk-00003"):
        store.write_chunk(3, frame)
    assert not store.has_chunk(3)
