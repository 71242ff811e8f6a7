"""A whole PPO job: bodies in, an output directory out (`storage.PPODir`), resumable.

Every input is checked before anything is written: the task id, each body (a simulable matrix
that the task's world can hold at its robot cell) and the settings. Rerunning the same job on
the same directory resumes from its checkpoint, bit for bit; a finished job is not redone.
"""
from __future__ import annotations

import time

from .. import __version__
from ..envs.body_files import BodyFile
from .config import PPOConfig
from .storage import PPODir

PROGRESS_EVERY_S = 2.0
# a crash loses at most this much training (a stop nothing); a tvox-preset checkpoint is ~2 MB,
# mostly the action log, and one after each of a run's 195 updates cost 4 % of the run
CHECKPOINT_EVERY_S = 30.0


def check_task_and_bodies(task_id: str, bodies: list[BodyFile]) -> None:
    """ValueError (one line) for an unknown task or a body the task's world cannot place."""
    from ..envs.task_worlds import task_world
    from ..envs.tasks.registry import get_task

    get_task(task_id)
    if not bodies:
        raise ValueError("no bodies given")
    for b in bodies:
        try:
            task_world(task_id, body=b.structure, connections=b.connections)
        except ValueError as exc:
            raise ValueError(f"{b.name}: {task_id} cannot place this body ({exc})") from None


def run_config(task_id: str, bodies: list[BodyFile], config: PPOConfig, seed: int) -> dict:
    """What config.json records (and what a resumed run must match; a registered task adds its
    env_module and definition, `evo.config.custom_task_record`)."""
    from ..evo.config import custom_task_record

    return {"task_id": task_id, "seed": int(seed), "ppo": config.to_dict(), "version": __version__,
            "bodies": [{"name": b.name, "structure": b.structure.tolist(),
                        "connections": None if b.connections is None else b.connections.tolist()} for b in bodies],
            **custom_task_record(task_id)}


def train_ppo(task_id: str, bodies: list[BodyFile], out, config: PPOConfig, seed: int = 0, device: str = "auto",
              progress=None, should_stop=None) -> dict:
    """Train every body of `bodies` together; write `out`; return the summary (module docstring).

    `progress(trainer.progress())` is called at most every PROGRESS_EVERY_S seconds;
    `should_stop()` true ends the job after a checkpoint (summary["stopped"] True); otherwise a
    checkpoint is written every CHECKPOINT_EVERY_S seconds of training. The directory's writer
    lock is held throughout: a second job on the same `out` is refused (RunLockedError)."""
    from .ppo import resolve_device

    check_task_and_bodies(task_id, bodies)
    resolve_device(device, config.precision)  # an arch this machine lacks: one line, before the directory
    t0 = time.perf_counter()
    run_dir = PPODir(out)
    with run_dir.lock():  # a second writer is refused here, naming this one
        return _train_in(run_dir, task_id, bodies, config, seed, device, progress, should_stop, t0)


def _train_in(run_dir: PPODir, task_id, bodies, config, seed, device, progress, should_stop, t0) -> dict:
    """`train_ppo`'s job, inside the directory's writer lock."""
    from .ppo import PPOTrainer

    resume = run_dir.prepare(run_config(task_id, bodies, config, seed))
    trainer = PPOTrainer(task_id, [b.structure for b in bodies], config, seed=seed,
                         connections=[b.connections for b in bodies], device=device)
    if resume:
        trainer.load_state_dict(run_dir.load_checkpoint())
    last = [0.0]

    def report(p):
        if progress is not None and (time.perf_counter() - last[0] >= PROGRESS_EVERY_S or trainer.done()):
            last[0] = time.perf_counter()
            progress(p)

    result = trainer.learn(progress=report, should_stop=should_stop, checkpoint=run_dir.save_checkpoint,
                           checkpoint_every_s=CHECKPOINT_EVERY_S)
    summary = {
        "task_id": task_id, "seed": int(seed), "bodies": [b.name for b in bodies],
        "eval_return": [float(x) for x in result.eval_return],
        "final_eval_return": [float(x) for x in result.final_eval_return],
        "eval_deterministic": config.eval_deterministic,
        "timesteps": int(result.timesteps), "env_steps": int(result.env_steps),
        "num_envs": int(result.num_envs), "envs_per_body": config.envs_per_body,
        "env_steps_per_s": float(result.env_steps_per_s),
        "train_seconds": float(result.train_seconds), "eval_seconds": float(result.eval_seconds),
        "setup_seconds_this_process": float(result.setup_seconds),
        "wall_seconds_this_process": float(time.perf_counter() - t0),
        "device": str(trainer.device), "resumed": bool(resume), "stopped": not trainer.done(),
    }
    if trainer.done():
        run_dir.write_results(summary, result.history, result.policy)
    return summary
