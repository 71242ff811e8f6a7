"""A lost Ray node mid-grid: a real multi-node cluster on this machine (`ray.cluster_utils.Cluster`:
a head with 0 CPUs and two worker nodes, each its own raylet). While a co-optimisation group is
running, the node running it is removed and a fresh one added. Ray reruns the lost group (the
task's max_retries), the rerun takes over the dead writer's lock (same host: its PID is gone)
and resumes from the run's last checkpoint; the grid finishes, and every history, champion and
the fixed-on-modular table equal those of the same grid run in one process without Ray."""
import json
import os
import threading
import time
from pathlib import Path

import pandas as pd
import pytest
import torch

from taichi_vox.evo import RunDir
from taichi_vox.evo.grid import GridPlan, run_grid
from taichi_vox.durable import RunLock

ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'taichi_vox[cluster]')")
from ray.cluster_utils import Cluster  # noqa: E402

pytestmark = pytest.mark.slow

PLAN = GridPlan(settings=("W3",), controllers=("fixed", "modular"), seeds=(1, 2), generations=40,
                retrain_generations=2, steps=20, arch="cpu", checkpoint_every=1)
NODE = dict(num_cpus=1, object_store_memory=80 * 2 ** 20)


def parent_pid(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])


def raylet_pid(node) -> int:
    return node.all_processes["raylet"][0].process.pid


class NodeKiller(threading.Thread):
    """Once a co-optimisation run has written two generations, remove the node whose worker holds
    its lock (the lock names the writer's PID; a worker's parent is its node's raylet). The fresh
    node is added from the main thread (Ray starts a node there only), by `add_fresh_node`, which
    the grid calls after each finished task."""

    def __init__(self, cluster, out: Path):
        super().__init__(daemon=True)
        self.cluster, self.out = cluster, out
        self.killed = None  # (run dir, generation rows when killed, writer PID)
        self.added = None
        self.error = None

    def run(self):
        try:
            deadline = time.monotonic() + 300
            while time.monotonic() < deadline and self.killed is None:
                for lock in (self.out / "coopt").rglob(RunDir.LOCK):
                    rec = RunLock.read_holder(lock) or {}
                    hist = lock.parent / RunDir.HISTORY
                    if "pid" not in rec or not hist.exists():
                        continue
                    rows = len(pd.read_parquet(hist))
                    if rows < 2:
                        continue
                    raylet = parent_pid(rec["pid"])
                    node = next(n for n in self.cluster.worker_nodes if raylet_pid(n) == raylet)
                    self.cluster.remove_node(node, allow_graceful=False)
                    self.killed = (lock.parent, rows, rec["pid"])
                    return
                time.sleep(0.05)
        except Exception as exc:  # reported by the test
            self.error = exc

    def add_fresh_node(self, state=None):
        if self.killed is not None and self.added is None:
            self.added = self.cluster.add_node(**NODE)


def files_of(out: Path):
    """Every run's history (less wall time), champion record and weights, by run directory."""
    runs = {}
    for cfg in sorted(out.rglob(RunDir.CONFIG)):
        d = RunDir(cfg.parent)
        rel = str(cfg.parent.relative_to(out))
        runs[rel] = (d.read_history().drop(columns="wall_time"),
                     json.loads(d.file(RunDir.CHAMPION).read_text()), d.read_champion().weights)
    return runs


def test_grid_survives_a_lost_node_and_equals_one_machine(tmp_path):
    single = tmp_path / "single"
    run_grid(PLAN, single)  # one process, no Ray

    os.environ.setdefault("TVOX_CPU_THREADS", "1")
    cluster = Cluster(initialize_head=True, head_node_args=dict(num_cpus=0, include_dashboard=False,
                                                                object_store_memory=80 * 2 ** 20))
    workers = [cluster.add_node(**NODE) for _ in range(2)]
    assert len({raylet_pid(n) for n in workers}) == 2  # each node its own raylet
    out = tmp_path / "cluster"
    killer = NodeKiller(cluster, out)
    try:
        ray.init(address=cluster.address, log_to_driver=False)
        cluster.wait_for_nodes()
        killer.start()
        t0 = time.perf_counter()
        state = run_grid(PLAN, out, ray_address=cluster.address, max_parallel=2, progress=killer.add_fresh_node)
        seconds = time.perf_counter() - t0
    finally:
        ray.shutdown()
        cluster.shutdown()
    killer.join(timeout=5)
    assert killer.error is None, killer.error
    assert killer.killed is not None, "no node was removed mid-run"
    assert killer.added is not None, "no fresh node was added"
    lost_run, rows, pid = killer.killed
    print(f"\nnode of PID {pid} removed at {rows} generations of {lost_run.relative_to(out)}; "
          f"grid on the cluster took {seconds:.1f} s")
    assert all(t.state == "done" for t in state.tasks.values())
    assert not list(out.rglob(RunDir.LOCK))

    a, b = files_of(single), files_of(out)
    assert sorted(a) == sorted(b) and len(a) == 8  # 4 co-optimisation + 4 retraining runs
    for rel in a:
        pd.testing.assert_frame_equal(a[rel][0], b[rel][0], obj=f"{rel} history")
        assert a[rel][1] == b[rel][1], f"{rel} champion.json"
        assert torch.equal(a[rel][2], b[rel][2]), f"{rel} champion weights"
    ta = pd.read_csv(single / "evaluate" / "fixed-on-modular.csv").drop(columns="run_dir")
    tb = pd.read_csv(out / "evaluate" / "fixed-on-modular.csv").drop(columns="run_dir")
    pd.testing.assert_frame_equal(ta, tb)
