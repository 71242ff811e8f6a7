"""The controller-only morphology landscape: every valid body of a box, each with its own AFPO.

Mertan & Cheney 2025 (*Evolutionary Brain-Body Co-Optimization Consistently Fails to Select for
Morphological Potential*, code: mertan-a/morphology-fitness-landscape) evolved a controller for
each of the 1,305,840 valid 3x3 Walker-v0 bodies, one SLURM job per body. Here the bodies of a
chunk (default 1024) run in lockstep: one `run_evolution` call in mode 'retrain' (the body
frozen, the controller mutated), so every generation of the whole chunk is ONE evaluate call
(17 x 1024 robots per kernel call).

Bodies and their ids
  A body is an s x s matrix of materials 0..4 (row 0 = top). Its id is the base-5 number whose
  digits are the cells in row-major order, the top-left cell most significant: the study's
  `ndarray_to_integer_idx`, so ids here and in its published results name the same bodies.
  Valid (the study's `create_seach_space`): 4-connected filled cells, >= 3 voxels, >= 3
  actuators (materials 3, 4). Translated copies are distinct bodies (placed as they lie in the
  box), as in the study: of the 1,305,840 valid 3x3 bodies, 1,292,672 touch the bottom row and
  the left column (the translation classes); the 2x2 box holds 112.

Work, chunks and shards
  The plan's bodies (all valid ones, or `sample` of them drawn with `seed`) are sorted by id and
  cut into chunks of `chunk_size`; shard K/N takes chunks K-1, K-1+N, ... Each body's run is
  seeded with its id, and lockstep runs equal single runs, so a body's result depends on
  nothing else in its chunk or shard: the union of the shards is the unsharded run.
  `evo.storage.LandscapeDir` owns the files: a finished chunk is one parquet file (written
  atomically, then the chunk's run directories are deleted); an unfinished chunk's run
  directories hold AFPO checkpoints, so a process killed at any point resumes exactly (a rerun
  skips finished chunks and continues the others from their checkpoints).

Protocol (the study's public code, checked): 16 parents (`nr_parents` is a command-line argument
there; 16 is this package's AFPO), one random controller per generation, every offspring a
controller mutation N(0, 0.1) on every weight, 500-step Walker-v0 episodes with a decision every
5 steps costing 0.05, a centralised MLP with 32 hidden units and sigmoid - 0.4 outputs ('global'
here), 300 recorded generations (the initial population and 299 more: `generations=299`).
Differences: the fitness here is the paper's R, the study's return + 5; the study's centralised
MLP observes EvoGym's robot point positions and centre-of-mass velocity, 'global' observes 8
features per cell of the box and the time signal; the study's selection ranks by the number of
dominating individuals, this package peels Pareto levels (`evo.selection`).
"""
from __future__ import annotations

import shutil
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import Callable

import numpy as np

from ..controllers.constants import LEARNABLE_CONTROLLERS
from .config import EvolutionConfig, check_env, check_size_fits, custom_task_record
from .settings import MIN_SIZE

N_MATERIALS = 5
MIN_VOXELS = 3
MIN_ACTUATORS = 3
# An exhaustive run enumerates all 5**(s*s) matrices of the box: 5**9 = 1,953,125 for 3x3 (a few
# seconds, 18 MB). The 4x4 box holds 5**16 = 1.5e11 matrices (most of them valid): not even their
# list fits in memory, let alone ~1e11 controller evolutions, so beyond 3x3 --sample is required.
MAX_ENUMERATED = N_MATERIALS ** 9
MAX_ID_SIZE = 5  # 5**25 < 2**63: a body id fits an int64 up to 5x5
LANDSCAPE_FORMAT = 1


# ---------------------------------------------------------------- bodies and ids

def _powers(size: int) -> np.ndarray:
    """Place values of the s*s cells, row-major, top-left most significant."""
    return N_MATERIALS ** np.arange(size * size - 1, -1, -1, dtype=np.int64)


def body_ids(bodies) -> np.ndarray:
    """Ids of bodies (n, s, s) (or one body (s, s)): base-5 numbers of the row-major cells."""
    b = np.asarray(bodies, dtype=np.int64)
    flat = b.reshape(-1, b.shape[-1] * b.shape[-2])
    ids = flat @ _powers(b.shape[-1])
    return ids if b.ndim == 3 else ids[0]


def bodies_of(ids, size: int) -> np.ndarray:
    """Bodies (n, s, s) int64 of the given ids (the inverse of `body_ids`)."""
    ids = np.asarray(ids, dtype=np.int64).reshape(-1)
    return ((ids[:, None] // _powers(size)[None, :]) % N_MATERIALS).reshape(-1, size, size)


def body_string(body) -> str:
    """'330303333': the cells in row-major order (the base-5 digits of the id)."""
    return "".join(str(int(v)) for v in np.asarray(body).reshape(-1))


def valid_mask(bodies) -> np.ndarray:
    """(n,) bool: 4-connected filled cells, >= 3 voxels, >= 3 actuators (the study's rules).

    Connectivity by label propagation, vectorised over the bodies: each filled cell starts with
    its own label and takes its filled neighbours' largest label until nothing changes; the body
    is connected when one label is left.
    """
    b = np.asarray(bodies)
    n, H, W = b.shape
    filled = b > 0
    ok = (filled.sum(axis=(1, 2)) >= MIN_VOXELS) & (np.isin(b, (3, 4)).sum(axis=(1, 2)) >= MIN_ACTUATORS)
    idx = np.nonzero(ok)[0]
    f = filled[idx]
    lab = np.where(f, np.arange(1, H * W + 1, dtype=np.int16).reshape(1, H, W), 0).astype(np.int16)
    for _ in range(H * W):
        new = lab.copy()
        np.maximum(new[:, 1:], lab[:, :-1], out=new[:, 1:])
        np.maximum(new[:, :-1], lab[:, 1:], out=new[:, :-1])
        np.maximum(new[:, :, 1:], lab[:, :, :-1], out=new[:, :, 1:])
        np.maximum(new[:, :, :-1], lab[:, :, 1:], out=new[:, :, :-1])
        new *= f  # an empty cell carries no label
        if np.array_equal(new, lab):
            break
        lab = new
    top = lab.max(axis=(1, 2), keepdims=True)
    ok[idx] = ((lab == top) | ~f).all(axis=(1, 2))
    return ok


def box_matrices(size: int) -> int:
    """Number of material matrices of the size x size box (5 ** size**2)."""
    return N_MATERIALS ** (size * size)


@lru_cache(maxsize=4)
def _enumerated(size: int) -> np.ndarray:
    total = box_matrices(size)
    out = []
    step = 1 << 20
    for start in range(0, total, step):
        ids = np.arange(start, min(start + step, total), dtype=np.int64)
        out.append(ids[valid_mask(bodies_of(ids, size).astype(np.int8))])
    ids = np.concatenate(out)
    ids.setflags(write=False)
    return ids


def enumerate_bodies(size: int) -> np.ndarray:
    """Sorted ids of every valid body of the size x size box (size**2 <= 9, see MAX_ENUMERATED)."""
    if box_matrices(size) > MAX_ENUMERATED:
        raise ValueError(_too_many(size))
    return _enumerated(size)


def _too_many(size: int) -> str:
    return (f"size {size}: the {size}x{size} box holds 5^{size * size} = {box_matrices(size):.3g} material "
            f"matrices, too many to enumerate or evolve exhaustively (at most 5^9 = {MAX_ENUMERATED:,}, the "
            f"3x3 box); give --sample N to draw N valid bodies")


def sample_bodies(size: int, n: int, seed: int) -> np.ndarray:
    """Sorted ids of `n` distinct valid bodies drawn uniformly with numpy's PCG64(seed).

    Up to 3x3: n of the enumerated ids without replacement. Larger boxes: uniform random
    matrices, kept when valid and new (rejection sampling: uniform over the valid bodies), in
    batches of a size fixed by `n`, so the draw depends on (size, n, seed) only.
    """
    rng = np.random.Generator(np.random.PCG64(int(seed)))
    if box_matrices(size) <= MAX_ENUMERATED:
        every = enumerate_bodies(size)
        if n > len(every):
            raise ValueError(f"--sample {n} is more than the {len(every):,} valid {size}x{size} bodies")
        return np.sort(every[rng.choice(len(every), size=n, replace=False)])
    found: dict[int, None] = {}
    batch = max(1024, 4 * n)
    for _ in range(10_000):
        cand = rng.integers(0, N_MATERIALS, size=(batch, size, size), dtype=np.int64)
        for i in body_ids(cand[valid_mask(cand)]).tolist():
            found.setdefault(i)
            if len(found) == n:
                return np.sort(np.fromiter(found, dtype=np.int64, count=n))
    raise RuntimeError(f"drew fewer than {n} valid {size}x{size} bodies")  # pragma: no cover


def body_features(ids, size: int) -> dict[str, np.ndarray]:
    """Per body: voxels, actuators, rigid, soft, width and height of the filled cells' box."""
    b = bodies_of(ids, size)
    filled = b > 0
    rows, cols = filled.any(axis=2), filled.any(axis=1)
    span = lambda m: m.shape[1] - np.argmax(m, axis=1) - np.argmax(m[:, ::-1], axis=1)  # noqa: E731
    return {"voxels": filled.sum(axis=(1, 2)), "actuators": np.isin(b, (3, 4)).sum(axis=(1, 2)),
            "rigid": (b == 1).sum(axis=(1, 2)), "soft": (b == 2).sum(axis=(1, 2)),
            "width": span(cols), "height": span(rows)}


# ---------------------------------------------------------------- shards

def parse_shard(text) -> tuple[int, int]:
    """'2/3' -> (2, 3): the second of three shards (1 <= K <= N). ValueError otherwise."""
    raw = str(text).strip()
    k, sep, n = raw.partition("/")
    if not sep or not k.strip().isdigit() or not n.strip().isdigit():
        raise ValueError(f"--shard {raw!r} is not like 2/3 (shard K of N, 1 <= K <= N)")
    k, n = int(k), int(n)
    if not 1 <= k <= n:
        raise ValueError(f"--shard {raw!r}: K must be in 1..N (here 1..{n})" if n >= 1
                         else f"--shard {raw!r}: N must be >= 1")
    return k, n


# ---------------------------------------------------------------- the plan

@dataclass(frozen=True)
class LandscapePlan:
    """What a landscape run evaluates; stored in landscape.json and compared on rerun.

    sample None: every valid body (size**2 <= 9 only); else `sample` bodies drawn with `seed`.
    bodies: instead, these body ids (e.g. co-optimisation champions, to rank them in a landscape).
    generations: AFPO generations after the initial population (the study's 300 recorded
    generations are generations=299).
    """

    env: str = "walker"
    size: int = 3
    controller: str = "global"
    generations: int = 299
    population: int = 16
    steps: int | None = None  # None: the env's default (500 for walker)
    sample: int | None = None
    seed: int = 0
    chunk_size: int = 1024
    precision: str = "f64"
    weight_sigma: float = 0.1
    bodies: tuple[int, ...] | None = None

    def __post_init__(self):
        check_env(self.env)
        if self.controller not in LEARNABLE_CONTROLLERS:
            raise ValueError(f"the landscape evolves controllers: --controller must be one of "
                             f"{', '.join(LEARNABLE_CONTROLLERS)}, got {self.controller!r}")
        if isinstance(self.size, bool) or not isinstance(self.size, int) or not MIN_SIZE <= self.size <= MAX_ID_SIZE:
            why = (f"runs evolve bodies in boxes of at least {MIN_SIZE}x{MIN_SIZE}, as evolve does"
                   if isinstance(self.size, int) and self.size < MIN_SIZE else
                   f"a body id must fit 64 bits up to {MAX_ID_SIZE}x{MAX_ID_SIZE}")
            raise ValueError(f"landscape size must be in {MIN_SIZE}..{MAX_ID_SIZE} ({why}), got {self.size!r}")
        check_size_fits(self.env, self.size)
        if self.bodies is not None:
            self._check_bodies()
        elif self.sample is None and box_matrices(self.size) > MAX_ENUMERATED:
            raise ValueError(_too_many(self.size))
        if self.sample is not None and (isinstance(self.sample, bool) or int(self.sample) < 1):
            raise ValueError(f"--sample must be >= 1, got {self.sample!r}")
        if self.chunk_size < 1:
            raise ValueError(f"chunk size must be >= 1, got {self.chunk_size!r}")
        if self.steps is None:
            object.__setattr__(self, "steps", self.base_config(1).steps)
        self.base_config(1)  # generations, population, steps, precision, sigma: EvolutionConfig's checks

    def _check_bodies(self) -> None:
        if self.sample is not None:
            raise ValueError("give either --sample or the bodies to evolve, not both")
        ids = sorted({int(i) for i in self.bodies})
        if not ids:
            raise ValueError("no bodies to evolve")
        bad = [i for i in ids if not 0 <= i < box_matrices(self.size)]
        if not bad:
            ok = valid_mask(bodies_of(ids, self.size))
            bad = [i for i, good in zip(ids, ok) if not good]
        if bad:
            raise ValueError(f"body id {bad[0]} is not a valid {self.size}x{self.size} landscape body (4-connected, "
                             f">= {MIN_VOXELS} voxels, >= {MIN_ACTUATORS} actuators)")
        object.__setattr__(self, "bodies", tuple(ids))

    def base_config(self, checkpoint_every: int, arch: str = "cpu") -> EvolutionConfig:
        """The retrain-mode EvolutionConfig every chunk shares (seeds filled in per chunk)."""
        return EvolutionConfig(env=self.env, size=self.size, controller=self.controller,
                               generations=self.generations, seeds=(0,), population=self.population,
                               checkpoint_every=checkpoint_every, arch=arch, precision=self.precision,
                               mode="retrain", steps=self.steps, weight_sigma=self.weight_sigma)

    def comparable(self) -> dict:
        d = asdict(self)
        d["format"] = LANDSCAPE_FORMAT
        if self.bodies is None:  # plans without explicit bodies are stored as before
            del d["bodies"]
        else:
            d["bodies"] = list(self.bodies)
        task = custom_task_record(self.env).get("task")
        if task is not None:  # a registered task: its definition, which a resumed run must match
            d["task"] = task
        return d

    def body_ids(self) -> np.ndarray:
        """The plan's bodies, sorted by id."""
        if self.bodies is not None:
            return np.asarray(self.bodies, dtype=np.int64)
        if self.sample is None:
            return enumerate_bodies(self.size)
        return sample_bodies(self.size, int(self.sample), self.seed)

    def chunks(self) -> list[np.ndarray]:
        ids = self.body_ids()
        return [ids[i:i + self.chunk_size] for i in range(0, len(ids), self.chunk_size)]


def shard_chunks(n_chunks: int, shard: tuple[int, int]) -> list[int]:
    """Chunk indices of shard (K, N): K-1, K-1+N, ..."""
    k, n = shard
    return list(range(k - 1, n_chunks, n))


# ---------------------------------------------------------------- running

@dataclass(frozen=True)
class LandscapeProgress:
    """What the progress callback receives after every generation of a chunk."""

    bodies_done: float  # bodies of this shard finished, counting a running chunk's fraction
    bodies_total: int  # bodies of this shard
    bodies_skipped: int  # bodies of this shard finished before this call (not counted in rates)
    chunk: int  # running chunk's index
    chunks_left: int
    generation: int
    generations: int
    evaluations_per_second: float
    elapsed: float


def landscape_frame(results, generations: int):
    """Long table of a chunk's runs: body_id, generation, best_fitness (see `storage`)."""
    import pandas as pd

    parts = []
    for r in results:
        h = r.history
        if len(h) != generations + 1:
            raise ValueError(f"run of body {r.seed} has {len(h)} generations, expected {generations + 1}")
        parts.append(pd.DataFrame({"body_id": np.full(len(h), r.seed, dtype=np.int64),
                                   "generation": h["generation"].to_numpy(np.int64),
                                   "best_fitness": h["best_fitness"].to_numpy(np.float64)}))
    return pd.concat(parts, ignore_index=True)


def run_landscape(plan: LandscapePlan, out, *, shard: tuple[int, int] = (1, 1), arch: str = "cpu",
                  checkpoint_every: int = 10, evaluate: Callable | None = None,
                  progress: Callable[[LandscapeProgress], None] | None = None,
                  should_stop: Callable[[], bool] | None = None) -> dict:
    """Run (or resume) the chunks of `shard` under `out`; returns counts and seconds.

    Finished chunks are skipped; the others resume from their checkpoints. `evaluate` is
    passed to `run_evolution` (default taichi_vox.evaluate). With `should_stop` returning True
    the running chunk is checkpointed and the call returns ({'stopped': True, ...}).
    When every chunk of the plan is finished (all shards), `landscape.parquet` is written.
    """
    import time

    from .loop import run_evolution
    from .storage import LandscapeDir, lock_dir

    store = LandscapeDir(out)
    store.open(plan.comparable())  # refuses another plan's directory before anything is written
    chunks = plan.chunks()
    mine = shard_chunks(len(chunks), shard)
    total = int(sum(len(chunks[c]) for c in mine))
    todo = [c for c in mine if not store.has_chunk(c)]
    done = float(total - sum(len(chunks[c]) for c in todo))
    skipped = int(done)
    store.write_plan(plan.comparable())
    base = plan.base_config(checkpoint_every, arch)
    started, stopped, ran = time.perf_counter(), False, 0
    for k, c in enumerate(todo):
        ids = chunks[c]
        cfg = base.replace(seeds=tuple(int(i) for i in ids))
        dirs = [store.work_dir(c) / f"body{int(i)}" for i in ids]

        def on_generation(p, ids=ids, c=c, k=k):
            if progress is not None:
                frac = (p.generation + 1) / (plan.generations + 1)
                progress(LandscapeProgress(done + len(ids) * frac, total, skipped, c, len(todo) - k, p.generation,
                                           plan.generations, p.evaluations_per_second,
                                           time.perf_counter() - started))

        store.work_dir(c).mkdir(parents=True, exist_ok=True)
        with lock_dir(store.work_dir(c), "landscape chunk"):  # one writer per chunk, also across shards
            if store.has_chunk(c):  # another process finished it meanwhile
                continue
            results = run_evolution(cfg, dirs, bodies=list(bodies_of(ids, plan.size)), evaluate=evaluate,
                                    progress=on_generation, should_stop=should_stop)
            if any(r.generation < plan.generations for r in results):
                stopped = True
                break
            store.write_chunk(c, landscape_frame(results, plan.generations))
        shutil.rmtree(store.work_dir(c), ignore_errors=True)
        done += len(ids)
        ran += 1
    finished = sum(store.has_chunk(c) for c in range(len(chunks)))
    complete = finished == len(chunks)
    if complete and not store.has_merged():
        store.write_merged(range(len(chunks)))
    if complete:
        store.remove_empty_work()
    return {"stopped": stopped, "chunks_run": ran, "chunks_total": len(chunks), "chunks_finished": finished,
            "shard_bodies": total, "complete": complete, "seconds": time.perf_counter() - started}


def run_shards_on_ray(plan: LandscapePlan, out, n_shards: int, *, ray_address: str = "local",
                      arch: str = "cpu", checkpoint_every: int = 10, use_gpu: bool = False,
                      worker_setup: Callable[[], object] | None = None) -> list[dict]:
    """Run shards 1/N .. N/N as Ray tasks (retried up to 3 times; each resumes where a failed
    attempt stopped) into one `out` that every worker sees; returns their summaries.
    `worker_setup` (picklable) runs in each task first: a registered task's module, as in `grid.run_grid`."""
    try:
        import ray
    except ImportError:
        raise ValueError("--ray-address needs Ray: pip install 'taichi_vox[cluster]'") from None
    if not ray.is_initialized():
        if ray_address == "local":
            # address='local' starts a cluster of its own, even where another one runs on this machine
            ray.init(address="local", num_cpus=n_shards, include_dashboard=False, ignore_reinit_error=True,
                     log_to_driver=False)
        else:
            ray.init(address=ray_address, ignore_reinit_error=True, log_to_driver=False)
    from .storage import LandscapeDir

    LandscapeDir(out).open(plan.comparable())
    resources = {"num_gpus": 1} if use_gpu else {"num_cpus": 1}
    task = ray.remote(max_retries=3, **resources)(_run_shard)
    refs = [task.remote(asdict(plan), str(out), (k, n_shards), arch, checkpoint_every, worker_setup)
            for k in range(1, n_shards + 1)]
    summaries = ray.get(refs)
    return summaries + [run_landscape(plan, out, shard=(1, 1), arch=arch, checkpoint_every=checkpoint_every)]


def _run_shard(plan: dict, out: str, shard: tuple[int, int], arch: str, checkpoint_every: int,
               worker_setup: Callable[[], object] | None = None) -> dict:
    if worker_setup is not None:
        worker_setup()
    return run_landscape(LandscapePlan(**plan), out, shard=shard, arch=arch, checkpoint_every=checkpoint_every)


def champion_body_ids(sources, size: int) -> tuple[list[int], list[int]]:
    """(ids of the champion bodies of the co-optimisation runs under `sources` of this size that
    are landscape bodies, ids of those that are not: co-optimisation allows 2 voxels or actuators)."""
    from .champions import load_champions

    records = [r for r in load_champions(sources) if r.size == size]
    if not records:
        raise ValueError(f"no {size}x{size} co-optimisation champions under {', '.join(map(str, sources))}")
    ids = np.unique([int(body_ids(r.body)) for r in records])
    ok = valid_mask(bodies_of(ids, size))
    return ids[ok].tolist(), ids[~ok].tolist()


def evaluations_per_body(generations: int, population: int = 16) -> int:
    """Episodes one body's controller evolution scores: P initial, then P + 1 a generation."""
    return population + generations * (population + 1)


__all__ = ["LandscapePlan", "LandscapeProgress", "run_landscape", "run_shards_on_ray", "enumerate_bodies",
           "sample_bodies", "valid_mask", "body_ids", "bodies_of", "body_string", "body_features",
           "parse_shard", "shard_chunks", "champion_body_ids", "landscape_frame", "box_matrices", "evaluations_per_body",
           "MAX_ENUMERATED", "MIN_VOXELS", "MIN_ACTUATORS"]
