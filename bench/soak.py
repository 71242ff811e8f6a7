"""Load held over long use: resident memory and open file handles of taichi_vox under hours-long
work, as a table of samples and the growth after warm-up.

Three soaks (each optional):

- vector: one `VoxelVectorEnv` (default 256 environments of Walker-v0, random actions, short
  episodes so every environment resets over and over) stepped `--steps` times; RSS and open file
  descriptors sampled every `--sample-every` steps. Growth = last sample / first sample after
  `--warmup` steps, minus 1. The issue's target is 1e6 vector steps (2.56e8 env steps: hours
  on CPU); tests/gym/test_soak.py runs the same loop for 1e6 env steps.
- cycles: `--cycles` make/reset/step/close cycles of a small `VoxelVectorEnv`; RSS and file
  descriptors after the first `--cycle-warmup` cycles and at the end.
- evolve: `tvox evolve` in a child process for `--generations`; its RSS is read from
  /proc/PID/status against the generation its progress lines report.

    python bench/soak.py --steps 1000000             # the full vector soak (hours)
    python bench/soak.py --steps 4000 --cycles 1000 --generations 200

RSS is VmRSS of /proc/self/status (Linux); descriptors are the entries of /proc/self/fd.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np


def rss_mib(pid: int | str = "self") -> float:
    """Resident memory of a process in MiB (VmRSS)."""
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS line in /proc/status")


def open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


@dataclass
class Soak:
    """Samples (step, rss MiB, open fds) of one soak; growth is measured from the first sample
    at or after `warmup`."""

    name: str
    warmup: int
    samples: list[tuple[int, float, int]] = field(default_factory=list)
    seconds: float = 0.0
    work: int = 0  # env steps (vector), cycles, generations

    def sample(self, step: int, pid="self") -> None:
        self.samples.append((step, rss_mib(pid), open_fds() if pid == "self" else -1))

    @property
    def after_warmup(self) -> list[tuple[int, float, int]]:
        return [s for s in self.samples if s[0] >= self.warmup]

    @property
    def growth(self) -> float:
        """Relative RSS growth from the first post-warm-up sample to the last."""
        s = self.after_warmup
        return s[-1][1] / s[0][1] - 1.0

    @property
    def fd_change(self) -> int:
        s = self.after_warmup
        return s[-1][2] - s[0][2]

    def table(self) -> str:
        s = self.after_warmup
        rate = self.work / max(self.seconds, 1e-9)
        return (f"{self.name}: start (after warm-up {self.warmup}) RSS {s[0][1]:.1f} MiB, {s[0][2]} fds; "
                f"end (at {s[-1][0]}) RSS {s[-1][1]:.1f} MiB, {s[-1][2]} fds; growth {100 * self.growth:+.2f} %, "
                f"fds {self.fd_change:+d}; {self.seconds:.1f} s, {rate:,.0f} per s")


def vector_soak(steps: int, envs: int = 256, task: str = "Walker-v0", episode_steps: int = 50,
                warmup: int | None = None, sample_every: int | None = None, seed: int = 0) -> Soak:
    """Step one VoxelVectorEnv `steps` times with random actions and resets (autoreset)."""
    from taichi_vox.gym.vector import VoxelVectorEnv

    warmup = max(1, steps // 10) if warmup is None else warmup
    sample_every = max(1, steps // 50) if sample_every is None else sample_every
    body = np.array([[3, 3, 3], [3, 0, 3]])
    env = VoxelVectorEnv(task, num_envs=envs, body=body, arch="cpu", max_episode_steps=episode_steps)
    rng = np.random.default_rng(seed)
    soak = Soak(f"vector env ({envs} x {task}, episodes of {episode_steps})", warmup)
    env.reset(seed=seed)
    soak.sample(0)
    lo, hi = env.single_action_space.low, env.single_action_space.high
    resets = 0
    t0 = time.perf_counter()
    for k in range(1, steps + 1):
        _, _, term, trunc, _ = env.step(rng.uniform(lo, hi, size=env.action_space.shape))
        resets += int(np.count_nonzero(term | trunc))
        if k % sample_every == 0 or k == steps:
            soak.sample(k)
    soak.seconds = time.perf_counter() - t0
    soak.work = steps * envs
    soak.resets = resets
    env.close()
    return soak


def make_close_cycles(cycles: int, envs: int = 4, task: str = "Walker-v0", warmup: int = 20) -> Soak:
    """`cycles` x (make a VoxelVectorEnv, reset, step, close)."""
    import gc

    from taichi_vox.gym.vector import VoxelVectorEnv

    body = np.array([[3, 3, 3], [3, 0, 3]])
    soak = Soak(f"make/close cycles ({envs} x {task})", warmup)
    t0 = time.perf_counter()
    for k in range(1, cycles + 1):
        env = VoxelVectorEnv(task, num_envs=envs, body=body, arch="cpu")
        env.reset(seed=k)
        env.step(np.ones(env.action_space.shape))
        env.close()
        del env
        if k == warmup or k == cycles or k % max(1, cycles // 10) == 0:
            gc.collect()
            soak.sample(k)
    soak.seconds = time.perf_counter() - t0
    soak.work = cycles
    return soak


GEN_LINE = re.compile(r": (\d+)/\d+ gen")


def evolve_soak(generations: int, warmup: int | None = None, size: int = 5, steps: int = 100,
                seeds: str = "1-4", out: str | None = None) -> Soak:
    """`tvox evolve` in a child process; its RSS sampled as it reports each generation."""
    warmup = max(1, generations // 5) if warmup is None else warmup
    out = out or tempfile.mkdtemp(prefix="tvox-soak-")
    cmd = [sys.executable, "-c", "from taichi_vox.cli import main; main()", "evolve", "--env", "walker",
           "--size", str(size), "--controller", "modular", "--seeds", seeds, "--generations", str(generations),
           "--out", out, "--arch", "cpu", "--steps", str(steps), "--checkpoint-every", "10"]
    soak = Soak(f"tvox evolve ({generations} generations, seeds {seeds}, walker{size} modular, {steps} steps)", warmup)
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    t0 = time.perf_counter()
    last = -1
    for line in proc.stderr:  # one progress line per generation (stderr is not a terminal)
        m = GEN_LINE.search(line)
        if m and int(m.group(1)) != last:
            last = int(m.group(1))
            try:
                soak.sample(last, pid=proc.pid)
            except (FileNotFoundError, ProcessLookupError):
                break
    if proc.wait() != 0:
        raise RuntimeError(f"tvox evolve failed ({proc.returncode})")
    soak.seconds = time.perf_counter() - t0
    soak.work = generations
    return soak


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=4000, help="vector steps of the vector soak (0: skip)")
    ap.add_argument("--envs", type=int, default=256)
    ap.add_argument("--task", default="Walker-v0")
    ap.add_argument("--episode-steps", type=int, default=50)
    ap.add_argument("--cycles", type=int, default=1000, help="make/close cycles (0: skip)")
    ap.add_argument("--generations", type=int, default=0, help="tvox evolve generations (0: skip)")
    args = ap.parse_args(argv)
    from taichi_vox.kernels.runtime import ensure_runtime

    ensure_runtime("cpu")
    results = []
    if args.steps:
        results.append(vector_soak(args.steps, args.envs, args.task, args.episode_steps))
    if args.cycles:
        results.append(make_close_cycles(args.cycles))
    if args.generations:
        results.append(evolve_soak(args.generations))
    for r in results:
        print(r.table())
        if hasattr(r, "resets"):
            print(f"  {r.resets} environment resets")


if __name__ == "__main__":
    main()
