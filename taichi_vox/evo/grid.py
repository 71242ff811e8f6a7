"""The paper's whole protocol as one resumable plan: co-optimisation, retraining, cross-evaluation.

A grid directory holds ``grid.json`` (the plan and each task's state) and one folder per stage::

    OUT/coopt/{experiment}/seed{k}/                      stage 1: AFPO co-optimisation
    OUT/retrain/{experiment}-retrain-modular/seed{k}/     stage 2: frozen champion bodies
    OUT/evaluate/fixed-on-modular.csv                     stage 3: fixed controller on modular (AFPO) champions
    OUT/figures/, OUT/report.md, OUT/view.html            stage 4: figures, the headline table, the browser page

With `algorithms` (`tvox grid --algorithms afpo,map-elites`) every setting x controller group runs
once per search strategy; other strategies' experiments are named 'walker5-fixed-map-elites', their
champions are retrained (by AFPO) like AFPO's, and stage 3 takes AFPO's modular champions only.

Tasks of stages 1 and 2 are one setting x controller group each (all its seeds run in lockstep,
one kernel call per generation). They run locally one after another, or as Ray tasks. A task is
Settings are the paper's ('W5', 'B7') or any EvoGym task with a size ('Climber-v0:5'), named as
in `settings`; experiments are 'walker5-fixed' or 'Climber-v0-5-fixed'. Episodes last
`steps` env steps when it is given, else each setting's default: 500 for the paper's worlds,
the task's EvoGym limit for a task (400 for Climber-v0).

A task is marked done in grid.json only once all its runs reached their generation count, and runs resume
from their checkpoints, so rerunning the same command never redoes finished work.

One writer at a time: `run_grid` holds the grid directory's lock, and each group holds its run
directories' locks wherever it runs (`storage.lock_run_dirs`). `should_stop` (the CLI's SIGTERM,
SIGUSR1, Ctrl-C) stops every running group after its current generation, checkpointed: in this
process directly, on Ray through a file, OUT/stop-requested, that the groups poll once per
generation (the run directories are on a filesystem every worker sees anyway).
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

from ..controllers.constants import CONTROLLER_NAMES
from ..durable import atomic_write
from .config import EvolutionConfig, check_env, check_size_fits, default_run_dirs, default_steps
from .settings import ALGORITHM_NAMES, DEFAULT_ALGORITHM, normalise_setting, parse_setting
from .storage import RunDir, lock_dir, lock_run_dirs, write_table

GRID_FORMAT = 1
STOP_FILE = "stop-requested"
# A group rerun after its node was lost waits this long for the lost writer's lock to go stale
# when that writer was on another host (same host: taken over at once, its PID is gone).
LOCK_WAIT_S = 180.0


@dataclass(frozen=True)
class GridPlan:
    """Every parameter of a grid; stored in grid.json and compared on rerun."""

    settings: tuple[str, ...] = ("W5", "W7", "B5", "B7")
    controllers: tuple[str, ...] = ("fixed", "modular")
    seeds: tuple[int, ...] = tuple(range(1, 11))
    generations: int = 10000
    retrain_generations: int | None = None  # None: half of `generations` (the paper's 10000 / 5000), at least 1
    population: int = 16
    steps: int | None = None  # None: each setting's default (see `steps_for`)
    arch: str = "auto"
    precision: str = "f64"
    checkpoint_every: int = 50
    algorithms: tuple[str, ...] = (DEFAULT_ALGORITHM,)  # search strategies, one more grid axis

    def __post_init__(self):
        settings = tuple(normalise_setting(s) for s in self.settings)  # ValueError for a bad name
        if self.retrain_generations is None and isinstance(self.generations, int):
            object.__setattr__(self, "retrain_generations", max(1, self.generations // 2))
        object.__setattr__(self, "settings", settings)
        object.__setattr__(self, "controllers", tuple(self.controllers))
        object.__setattr__(self, "algorithms", tuple(self.algorithms))
        object.__setattr__(self, "seeds", tuple(int(s) for s in self.seeds))
        if not self.settings or not self.controllers:
            raise ValueError("a grid needs at least one setting and one controller")
        repeated = sorted({s for s in settings if settings.count(s) > 1})
        if repeated:
            raise ValueError(f"setting(s) {', '.join(repeated)} given more than once")
        for s in settings:
            env, size = parse_setting(s)
            try:
                check_env(env)
                check_size_fits(env, size)
            except ValueError as exc:
                raise ValueError(f"setting {s!r}: {exc}") from None
        if self.steps is None:
            # one default for every setting (all the paper's: 500) is stored as that number, so a
            # plan of the paper's settings is the same whether or not --steps 500 was given
            defaults = {default_steps(parse_setting(s)[0]) for s in settings}
            if len(defaults) == 1:
                object.__setattr__(self, "steps", defaults.pop())
        elif isinstance(self.steps, bool) or int(self.steps) != self.steps or self.steps < 1:
            raise ValueError(f"steps must be an integer >= 1, got {self.steps!r}")
        for c in self.controllers:
            if c not in CONTROLLER_NAMES:
                raise ValueError(f"unknown controller {c!r}: expected one of {', '.join(CONTROLLER_NAMES)}")
        if self.retrain_generations < 1 or self.generations < 1:
            raise ValueError("generations and retrain generations must be >= 1")
        for a in self.algorithms:
            if a not in ALGORITHM_NAMES:
                raise ValueError(f"unknown algorithm {a!r}: expected one of {', '.join(ALGORITHM_NAMES)}")
        if not self.algorithms or len(set(self.algorithms)) != len(self.algorithms):
            raise ValueError(f"algorithms must list distinct names, got {', '.join(self.algorithms) or 'none'}")
        self.coopt_configs()  # every group's configuration is valid (ga: population >= 3) before anything runs

    def steps_for(self, setting: str) -> int:
        """Episode length of `setting`'s runs: `steps` when set, else the setting's default."""
        if self.steps is not None:
            return int(self.steps)
        return default_steps(parse_setting(setting)[0])

    def comparable(self) -> dict:
        """The plan as stored in grid.json (JSON types), less what does not change results.
        A plan whose settings' default episode lengths differ (steps None) also stores each
        setting's length, so a changed task limit is not resumed into."""
        d = asdict(self)
        d.pop("checkpoint_every")
        d.pop("arch")  # where it runs does not change what is run
        if list(d["algorithms"]) == [DEFAULT_ALGORITHM]:  # AFPO-only plans are stored as before the axis existed
            d.pop("algorithms")
        if self.steps is None:
            d["steps_per_setting"] = {s: self.steps_for(s) for s in self.settings}
        return json.loads(json.dumps(d))

    def coopt_configs(self) -> list[EvolutionConfig]:
        out = []
        for s in self.settings:
            env, size = parse_setting(s)
            for a in self.algorithms:
                for c in self.controllers:
                    out.append(EvolutionConfig(env=env, size=size, controller=c, generations=self.generations,
                                               seeds=self.seeds, population=self.population,
                                               steps=self.steps_for(s),
                                               arch=self.arch, precision=self.precision,
                                               checkpoint_every=self.checkpoint_every, algorithm=a))
        return out


@dataclass
class Task:
    """One unit of work: a stage-1 or stage-2 group, or a single later stage."""

    key: str
    stage: str
    state: str = "pending"  # pending | done
    seconds: float = 0.0
    info: dict = field(default_factory=dict)


class GridState:
    """grid.json: the plan plus the state of every task, rewritten atomically after each change."""

    def __init__(self, out: Path, plan: GridPlan):
        self.out = Path(out)
        self.path = self.out / "grid.json"
        self.plan = plan
        self.tasks: dict[str, Task] = {}
        if self.path.exists():
            try:
                stored = json.loads(self.path.read_text())
            except ValueError as exc:
                raise ValueError(f"corrupt grid file {self.path}: {exc}") from None
            if stored.get("plan_compare") != plan.comparable():
                diff = [k for k, v in plan.comparable().items() if stored.get("plan_compare", {}).get(k) != v]
                raise ValueError(f"{self.out} holds a grid with a different plan (differs in: "
                                 f"{', '.join(diff) or 'format'}); use another --out")
            self.tasks = {k: Task(**t) for k, t in stored.get("tasks", {}).items()}
        elif self.out.exists() and any(p.name not in (RunDir.LOCK, STOP_FILE) for p in self.out.iterdir()):
            raise ValueError(f"{self.out} is not empty and holds no grid.json; use another --out")

    def task(self, key: str, stage: str) -> Task:
        if key not in self.tasks:
            self.tasks[key] = Task(key, stage)
        return self.tasks[key]

    def save(self) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        data = {"format": GRID_FORMAT, "plan": asdict(self.plan), "plan_compare": self.plan.comparable(),
                "tasks": {k: asdict(t) for k, t in self.tasks.items()}}
        atomic_write(self.path, json.dumps(data, indent=1).encode(), lock_file=self.out / RunDir.LOCK)

    def counts(self) -> dict[str, tuple[int, int]]:
        out: dict[str, list[int]] = {}
        for t in self.tasks.values():
            c = out.setdefault(t.stage, [0, 0])
            c[0] += t.state == "done"
            c[1] += 1
        return {k: (v[0], v[1]) for k, v in out.items()}


def run_group(config_dict: dict, run_dirs: list[str], bodies: list | None = None, stop_file: str | None = None,
              should_stop: Callable[[], bool] | None = None, worker_setup: Callable[[], object] | None = None) -> dict:
    """Run one setting x controller group to completion (in this process or a Ray worker),
    holding its run directories' locks; it stops early, checkpointed, once `should_stop()` is
    true or `stop_file` exists ("complete" is then False). `worker_setup` runs first (on Ray:
    registering the tasks of `tvox grid --env-module` in the worker)."""
    import numpy as np

    from .afpo import run_evolution

    if worker_setup is not None:
        worker_setup()
    cfg = EvolutionConfig(**config_dict)
    frozen = None if bodies is None else [np.asarray(b) for b in bodies]
    if should_stop is None and stop_file is not None:
        should_stop = Path(stop_file).exists
    t0 = time.perf_counter()
    dirs = [Path(d) for d in run_dirs]
    with lock_run_dirs(dirs, wait_s=LOCK_WAIT_S):
        results = run_evolution(cfg, dirs, bodies=frozen, should_stop=should_stop)
    return {"generations": [r.generation for r in results], "seconds": time.perf_counter() - t0,
            "champions": [float(r.champion.fitness) for r in results],
            "complete": all(r.generation >= cfg.generations for r in results)}


def _config_dict(cfg: EvolutionConfig) -> dict:
    d = asdict(cfg)
    d["seeds"] = list(cfg.seeds)
    return d


class Executor:
    """Runs group tasks: locally (in order) or on Ray (in parallel, with retries)."""

    def __init__(self, ray_address: str | None = None, max_parallel: int | None = None, use_gpu: bool = False,
                 worker_setup: Callable[[], object] | None = None):
        self.ray = None
        self.max_parallel = max_parallel
        self.worker_setup = worker_setup  # run by each Ray task before its group (this process needs none)
        if ray_address is not None:
            try:
                import ray
            except ImportError:
                raise ValueError("--ray-address needs Ray: pip install 'taichi_vox[cluster]'") from None
            if not ray.is_initialized():
                if ray_address == "local":  # a cluster of its own, even where another one runs here
                    ray.init(address="local", num_cpus=max_parallel or os.cpu_count(), include_dashboard=False,
                             ignore_reinit_error=True, log_to_driver=False)
                else:
                    ray.init(address=ray_address, ignore_reinit_error=True, log_to_driver=False)
            self.ray = ray
            resources = {"num_gpus": 1} if use_gpu else {"num_cpus": 1}
            self.remote = ray.remote(max_retries=3, **resources)(run_group)

    def map(self, jobs: list[tuple[str, dict, list[str], list | None]], on_done: Callable[[str, dict], None],
            should_stop: Callable[[], bool] | None = None, stop_file: Path | None = None) -> bool:
        """Run `jobs`, calling `on_done(key, info)` for each that completes; False when stopped
        by `should_stop` (no further job is started, the running ones checkpoint and return)."""
        stopping = should_stop or (lambda: False)
        if self.ray is None:
            for key, cfg, dirs, bodies in jobs:
                if stopping():
                    return False
                info = run_group(cfg, dirs, bodies, should_stop=should_stop)
                if not info["complete"]:
                    return False
                on_done(key, info)
            return not stopping()
        pending = {}
        queue = list(jobs)
        limit = self.max_parallel or len(jobs) or 1
        stopped = False
        while queue or pending:
            if not stopped and stopping():
                stopped = True
                queue.clear()
                stop_file.write_text("stop\n")
            while queue and len(pending) < limit:
                key, cfg, dirs, bodies = queue.pop(0)
                pending[self.remote.remote(cfg, dirs, bodies, str(stop_file), None, self.worker_setup)] = key
            if not pending:
                break
            ready, _ = self.ray.wait(list(pending), num_returns=1, timeout=1.0)
            for ref in ready:
                key = pending.pop(ref)
                try:
                    info = self.ray.get(ref)
                except Exception as exc:  # a group's own error (bad input, full disk) as itself
                    cause = getattr(exc, "cause", None)
                    if isinstance(cause, (ValueError, OSError)):
                        raise cause from None
                    raise
                if info["complete"]:
                    on_done(key, info)
        return not stopped


def run_grid(plan: GridPlan, out, *, ray_address: str | None = None, max_parallel: int | None = None,
             report: Callable[[Path], None] | None = None, progress: Callable[[GridState], None] | None = None,
             use_gpu: bool = False, should_stop: Callable[[], bool] | None = None,
             worker_setup: Callable[[], object] | None = None) -> GridState:
    """Run (or resume) the four stages of `plan` under `out`; returns the final grid state
    (`state.stopped` when `should_stop` stopped it: rerunning resumes). Holds the grid's lock.
    `worker_setup` (picklable) runs in each Ray task before its group: registered tasks are
    per process, so a grid of them on Ray passes what registers them
    (`functools.partial(taichi_vox.evogym_api.tasks.load_env_modules, specs)`, as `tvox grid --env-module` does)."""
    out = Path(out)
    with lock_dir(out, "grid"):
        stop_file = out / STOP_FILE
        stop_file.unlink(missing_ok=True)  # left by a stopped run: this one starts afresh
        try:
            return _run_grid(plan, out, ray_address, max_parallel, report, progress, use_gpu, should_stop, stop_file,
                             worker_setup)
        finally:
            stop_file.unlink(missing_ok=True)


def _run_grid(plan, out, ray_address, max_parallel, report, progress, use_gpu, should_stop, stop_file,
              worker_setup) -> GridState:
    from .champions import cross_evaluate, load_champions, retrain_plans

    state = GridState(out, plan)
    state.stopped = False
    coopt = plan.coopt_configs()
    for cfg in coopt:
        state.task(f"coopt/{cfg.experiment}", "coopt")
    for cfg in coopt:
        state.task(f"retrain/{cfg.experiment}", "retrain")
    if "modular" in plan.controllers and DEFAULT_ALGORITHM in plan.algorithms:  # the paper's: AFPO's champions
        state.task("evaluate/fixed-on-modular", "evaluate")
    state.task("figures", "figures")
    state.save()
    executor = Executor(ray_address, max_parallel, use_gpu, worker_setup)

    def finish(key: str, info: dict):
        t = state.tasks[key]
        t.state, t.seconds, t.info = "done", float(info.get("seconds", 0.0)), info
        state.save()
        if progress:
            progress(state)

    # stage 1: co-optimisation, one group per setting x controller
    jobs = []
    for cfg in coopt:
        key = f"coopt/{cfg.experiment}"
        if state.tasks[key].state != "done":
            jobs.append((key, _config_dict(cfg), [str(d) for d in default_run_dirs(out / "coopt", cfg)], None))
    if not executor.map(jobs, finish, should_stop, stop_file):
        state.stopped = True
        return state

    # stage 2: fresh modular controllers on every co-optimised champion body
    jobs = []
    for cfg in coopt:
        key = f"retrain/{cfg.experiment}"
        if state.tasks[key].state == "done":
            continue
        records = load_champions([out / "coopt" / cfg.experiment])
        for rcfg, dirs, bodies in retrain_plans(records, out / "retrain", plan.retrain_generations,
                                                population=plan.population, steps=cfg.steps, arch=plan.arch,
                                                precision=plan.precision, checkpoint_every=plan.checkpoint_every):
            jobs.append((key, _config_dict(rcfg), [str(d) for d in dirs], [b.tolist() for b in bodies]))
    if not executor.map(jobs, finish, should_stop, stop_file):
        state.stopped = True
        return state

    # stage 3: the fixed controller on the modular champions
    key = "evaluate/fixed-on-modular"
    if key in state.tasks and state.tasks[key].state != "done":
        t0 = time.perf_counter()
        import pandas as pd

        records = [r for r in load_champions([out / "coopt"])
                   if r.controller == "modular" and r.algorithm == DEFAULT_ALGORITHM]
        by_steps: dict[int, list] = {}  # one batched call per episode length (and env, inside)
        for r in records:
            by_steps.setdefault(plan.steps_for(r.setting), []).append(r)
        table = pd.concat([cross_evaluate(recs, "fixed", steps=steps, arch=plan.arch, precision=plan.precision)
                           for steps, recs in by_steps.items()], ignore_index=True)
        write_table(out / "evaluate" / "fixed-on-modular.csv", table)
        finish(key, {"seconds": time.perf_counter() - t0, "rows": len(table)})

    # stage 4: figures and report (cheap: redone whenever an earlier stage changed)
    if state.tasks["figures"].state != "done":
        t0 = time.perf_counter()
        if report is not None:
            report(out)
        finish("figures", {"seconds": time.perf_counter() - t0})
    return state
