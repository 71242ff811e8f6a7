"""A full disk (ENOSPC) or a read-only / forbidden directory (EROFS, EACCES) while a run writes its
history, champion or checkpoint: a one-line RunDirWriteError naming the file and the cause, the
previous checkpoint intact, and a rerun (space freed) that ends exactly where an uninterrupted run
ends.

Faults are injected at the write functions `taichi_vox.durable` uses (os.replace, os.fsync, open): the tests
run as root, where a chmod'ed directory does not stop writes, so read-only is EROFS/EACCES raised
there rather than a real chmod.
"""
import errno
import os

import numpy as np
import pandas as pd
import pytest
import torch

from taichi_vox import durable
from taichi_vox.evo import EvolutionConfig, RunDir, run_evolution
from taichi_vox.evo import storage
from taichi_vox.evo.storage import RunDirWriteError


def cfg(**kw):
    base = dict(env="walker", size=4, controller="modular", generations=6, seeds=(1, 2),
                population=8, checkpoint_every=1, arch="cpu")
    base.update(kw)
    return EvolutionConfig(**base)


def run(c, dirs, fake_evaluate, fake_spec):
    return run_evolution(c, dirs, evaluate=fake_evaluate, controller_spec=fake_spec)


class Fault:
    """Raise OSError(code) from the `n`-th call of a write primitive on a file named `name`."""

    def __init__(self, code, name, n=1):
        self.code, self.name, self.n, self.seen, self.fired = code, name, n, 0, False

    def hit(self, path) -> bool:
        if self.fired or os.path.basename(str(path)).lstrip(".").removesuffix(".tmp") != self.name:
            return False
        self.seen += 1
        if self.seen == self.n:
            self.fired = True
            return True
        return False

    def error(self, path):
        return OSError(self.code, os.strerror(self.code), str(path))


def inject(monkeypatch, fault: Fault, where: str):
    if where == "replace":
        real = os.replace

        def replace(src, dst, *a, **k):
            if fault.hit(dst):
                raise fault.error(dst)
            return real(src, dst, *a, **k)
        monkeypatch.setattr(os, "replace", replace)
    elif where == "fsync":  # a full disk reported at flush time (NFS does this)
        real = os.fsync

        def fsync(fd):
            try:
                path = os.readlink(f"/proc/self/fd/{fd}")
            except OSError:
                path = ""
            if fault.hit(path):
                raise fault.error(path)
            return real(fd)
        monkeypatch.setattr(os, "fsync", fsync)
    elif where == "open":  # the directory refuses new files
        def opener(path, *a, **k):
            if fault.hit(path):
                raise fault.error(path)
            return open(path, *a, **k)
        monkeypatch.setattr(durable, "open", opener, raising=False)
    else:  # pragma: no cover
        raise ValueError(where)


def snapshot(d):
    """Every file of a run directory, by relative path (the lock and temporaries excluded)."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


CASES = [  # (errno, file whose write fails, which call of it, primitive)
    (errno.ENOSPC, "population.npz", 4, "replace"),  # 4th checkpoint: generation 3
    (errno.ENOSPC, "history.parquet", 3, "fsync"),
    (errno.ENOSPC, "champion.json", 5, "replace"),
    (errno.ENOSPC, "state.json", 5, "fsync"),
    (errno.EROFS, "weights.pt", 3, "open"),
    (errno.EACCES, "champion.pt", 4, "open"),
]


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """The uninterrupted runs every faulted one must end equal to."""
    from evo_fakes import FakeEvaluate, FakeSpec

    out = tmp_path_factory.mktemp("straight")
    dirs = [out / "s1", out / "s2"]
    return dirs, run(cfg(), dirs, FakeEvaluate(), FakeSpec())


@pytest.mark.parametrize("code, name, n, where", CASES)
def test_failed_write_is_one_line_keeps_the_checkpoint_and_resumes_exactly(
        tmp_path, monkeypatch, fake_evaluate, fake_spec, straight, code, name, n, where):
    dirs = [tmp_path / "s1", tmp_path / "s2"]
    fault = Fault(code, name, n)
    inject(monkeypatch, fault, where)
    before = {}

    def remember(p):  # the files as they were after the last generation that saved fully
        before.update({str(d): snapshot(d) for d in dirs})

    with pytest.raises(RunDirWriteError) as err:
        run_evolution(cfg(), dirs, evaluate=fake_evaluate, controller_spec=fake_spec, progress=remember)
    assert fault.fired
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("cannot write ")
    assert name in msg and os.strerror(code) in msg and errno.errorcode[code] in msg
    assert "rerun the same command to resume" in msg
    assert isinstance(err.value, OSError) and err.value.errno == code
    monkeypatch.undo()

    for d in dirs:
        leftovers = [p.name for p in d.rglob("*") if p.name.endswith(".tmp")]
        assert not leftovers, leftovers
        assert RunDir(d).load_checkpoint().generation >= 0  # whole: checksums verified
    # the failing run's checkpoint is, byte for byte, the one of the last generation saved whole
    failed = next(d for d in dirs if err.value.filename.startswith(str(d) + os.sep))
    checkpoint = {k: v for k, v in snapshot(failed).items() if k.startswith("checkpoint/")}
    assert checkpoint and checkpoint == {k: v for k, v in before[str(failed)].items() if k.startswith("checkpoint/")}

    resumed = run(cfg(), dirs, fake_evaluate, fake_spec)
    for a, b in zip(straight[1], resumed):
        pd.testing.assert_frame_equal(a.history.drop(columns="wall_time"), b.history.drop(columns="wall_time"))
        assert a.champion.fitness == b.champion.fitness and a.champion.id == b.champion.id
        assert np.array_equal(a.champion.body, b.champion.body) and torch.equal(a.champion.weights, b.champion.weights)
        assert np.array_equal(a.bodies, b.bodies) and torch.equal(a.weights, b.weights)
    for a, b in zip(straight[0], dirs):
        da, db = RunDir(a), RunDir(b)
        pd.testing.assert_frame_equal(da.read_history().drop(columns="wall_time"),
                                      db.read_history().drop(columns="wall_time"))
        assert da.file("champion.json").read_bytes() == db.file("champion.json").read_bytes()
        assert torch.equal(da.read_champion().weights, db.read_champion().weights)


def test_checkpoint_failing_mid_swap_keeps_the_old_one(tmp_path, monkeypatch, fake_evaluate, fake_spec):
    """The swap's second rename fails: checkpoint.old/ holds the previous checkpoint and loads."""
    d = tmp_path / "r"
    run(cfg(generations=2, seeds=(1,)), [d], fake_evaluate, fake_spec)
    gen_before = RunDir(d).load_checkpoint().generation
    real = os.replace

    def replace(src, dst, *a, **k):
        if str(src).endswith("checkpoint.tmp"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(dst))
        return real(src, dst, *a, **k)
    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(RunDirWriteError, match="checkpoint: No space left on device"):
        run(cfg(generations=3, seeds=(1,)), [d], fake_evaluate, fake_spec)
    monkeypatch.undo()
    assert not (d / "checkpoint").exists() and (d / "checkpoint.old").is_dir()
    assert RunDir(d).load_checkpoint().generation == gen_before
    assert run(cfg(generations=3, seeds=(1,)), [d], fake_evaluate, fake_spec)[0].generation == 3


def test_tables_and_grid_file_name_the_path_when_the_disk_is_full(tmp_path, monkeypatch):
    from taichi_vox.evo.grid import GridPlan, GridState

    table = pd.DataFrame({"a": [1.0, 2.0]})
    storage.write_table(tmp_path / "t.csv", table)
    first = (tmp_path / "t.csv").read_bytes()
    inject(monkeypatch, Fault(errno.ENOSPC, "t.csv"), "fsync")
    with pytest.raises(RunDirWriteError, match=r"cannot write .*t\.csv: No space left on device \(ENOSPC\)"):
        storage.write_table(tmp_path / "t.csv", pd.DataFrame({"a": [3.0]}))
    assert (tmp_path / "t.csv").read_bytes() == first
    inject(monkeypatch, Fault(errno.EROFS, "grid.json"), "open")
    plan = GridPlan(settings=("W3",), controllers=("fixed",), seeds=(1,), generations=1, retrain_generations=1)
    with pytest.raises(RunDirWriteError, match=r"grid\.json: Read-only file system \(EROFS\)"):
        GridState(tmp_path / "g", plan).save()
