"""Body search with a PPO inner loop: `tvox evolve --controller ppo` (EvoGym's co-design setup).

The search strategies of `evo` propose bodies; this module is their evaluation step
(`evo.loop.GenerationBatch` -> `GenerationScores`): every generation's new bodies, of every run,
are trained together by one `ppo.PPOTrainer` -- one `VoxelVectorEnv` across the bodies, each body
with its own stacked policy and value network -- for `ppo_timesteps` timesteps per body
(rounded up to whole rollouts, as stable-baselines3 does), and each body's fitness is its best
evaluation, as EvoGym's `run_ppo` returns (`callback.best_reward`). The policy evaluated is the
deterministic one (the mean action), as EvoGym's examples describe; EvoGym 2.0.0's callback in
fact calls eval_policy with its default, the stochastic policy (`learn.ppo`'s docstring). A body
is trained from scratch, as EvoGym's GA trains every child: a survivor keeps its score and
policy and is not trained again.

Which strategies: ga (EvoGym's), afpo and map-elites (each new individual trained from scratch;
their "controller mutation" offspring, which keep the parent's body, are that body trained again
from a new seed, i.e. a fresh sample of its trained fitness). innovation-protection is refused
(`evo.config.PPO_REFUSED`): there is no evolved controller left to protect.

Randomness: body k of run (seed, generation) trains from the generator seed
SeedSequence([seed, generation, k]) (weights, action noise, minibatch order), so its training
does not depend on the other bodies or runs in the batch; a run resumed from its checkpoint
retrains an unfinished generation exactly as an uninterrupted run trains it.

Storage (`PolicyLayout`): a trained policy is one float64 row of the population's weights, so the
run directory stores it as it stores an evolved controller (`evo.storage.RunDir`: the
checkpoint's weights.pt holds the kept individuals' policies, champion.pt the champion's) and
resumes exactly. The row is the body's `policy.StackedActorCritic` slice in a padded layout that
depends on the task and body size only: the first-layer rows of its real observation entries
(the rest 0) up to the widest observation an s x s body can have, and its real actuators' mean
columns and log stds up to s * s. `evaluate_rows` scores stored rows again.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch

from ..controllers.constants import PPO_CONTROLLER
from ..evo.config import EvolutionConfig
from ..evo.loop import GenerationBatch, GenerationScores, run_evolution
from .config import PRESETS, PPOConfig, preset

WEIGHT_DTYPE = torch.float64  # the population's weight rows (`evo.strategies.base.WEIGHT_DTYPE`)


def ppo_settings(config: EvolutionConfig) -> PPOConfig:
    """The PPO settings of a `--controller ppo` run: its preset, `ppo_timesteps` per body, the
    run's physics precision and episode length (`steps`, for training and evaluation)."""
    if config.controller != PPO_CONTROLLER:
        raise ValueError(f"controller {config.controller!r} is not trained by PPO")
    if config.ppo_preset not in PRESETS:  # pragma: no cover - EvolutionConfig checks the same names
        raise ValueError(f"unknown ppo-preset {config.ppo_preset!r}: expected one of {', '.join(PRESETS)}")
    changes = dict(precision=config.precision, max_episode_steps=config.steps)
    if config.ppo_timesteps is not None:
        changes["total_timesteps"] = int(config.ppo_timesteps)
    return preset(config.ppo_preset).replace(**changes)


def body_seed(seed: int, generation: int, k: int) -> int:
    """Generator seed of body k of run `seed`'s generation (module docstring)."""
    return int(np.random.SeedSequence([int(seed), int(generation), int(k)]).generate_state(1, dtype=np.uint64)[0] >> 1)


# ---------------------------------------------------------------- one policy as one row

@dataclass(frozen=True)
class PolicyLayout:
    """How one body's trained policy is laid out in a float64 row (module docstring).

    `obs_width`: the widest observation of any `size` x `size` body on the task (its
    (size + 1)^2 points); `act_width`: size * size actuators; `hidden`: the MLP widths.
    """

    obs_width: int
    act_width: int
    hidden: tuple[int, ...]

    @classmethod
    def of(cls, task_id: str, size: int, hidden: Sequence[int]) -> "PolicyLayout":
        from ..envs.tasks.registry import get_task

        task = get_task(task_id)
        return cls(sum(p.size((size + 1) ** 2) for p in task.observation), size * size, tuple(int(h) for h in hidden))

    def entries(self) -> list[tuple[str, tuple[int, ...], int | None, int | None]]:
        """(state_dict name, padded per-body shape, observation axis, actuator axis) in row order."""
        D, A, hidden = self.obs_width, self.act_width, self.hidden
        widths = (D, *hidden)
        out = []
        for net in ("pi", "vf"):
            for k, (i, o) in enumerate(zip(widths, widths[1:])):
                out.append((f"{net}_w.{k}", (i, o), 0 if k == 0 else None, None))
                out.append((f"{net}_b.{k}", (1, o), None, None))
        out += [("mean_w", (hidden[-1], A), None, 1), ("mean_b", (1, A), None, 1),
                ("value_w", (hidden[-1], 1), None, None), ("value_b", (1, 1), None, None),
                ("log_std", (A,), None, 0)]
        return out

    @property
    def n_params(self) -> int:
        return sum(math.prod(shape) for _, shape, _, _ in self.entries())

    @staticmethod
    def _widths(obs_mask: torch.Tensor, act_mask: torch.Tensor) -> list[tuple[int, int]]:
        """Each body's real (observation, actuator) counts; the real entries come first (`gym.vector`)."""
        out = []
        for om, am in zip(torch.as_tensor(obs_mask, dtype=torch.bool), torch.as_tensor(act_mask, dtype=torch.bool)):
            d, a = int(om.sum()), int(am.sum())
            if not (om[:d].all() and am[:a].all()):
                raise ValueError("observation and action masks must mark a prefix of the padded entries")
            out.append((d, a))
        return out

    @staticmethod
    def _real(shape, obs_axis, act_axis, d: int, a: int) -> tuple:
        """The index of a body's real entries in a padded block: its first d observation and a actuator entries."""
        index = [slice(None)] * len(shape)
        if obs_axis is not None:
            index[obs_axis] = slice(0, d)
        if act_axis is not None:
            index[act_axis] = slice(0, a)
        return tuple(index)

    def _check(self, d: int, a: int) -> None:
        if d > self.obs_width or a > self.act_width:
            raise ValueError(f"a body with {d} observation entries and {a} actuators does not fit the layout "
                             f"({self.obs_width}, {self.act_width})")

    def rows(self, state: dict) -> torch.Tensor:
        """(B, n_params) float64 rows of a `StackedActorCritic` state_dict of B bodies."""
        widths = self._widths(state["obs_mask"], state["act_mask"])
        rows = torch.zeros(len(widths), self.n_params, dtype=WEIGHT_DTYPE)
        for b, (d, a) in enumerate(widths):
            self._check(d, a)
            start = 0
            for name, shape, obs_axis, act_axis in self.entries():
                block = torch.zeros(shape, dtype=WEIGHT_DTYPE)
                index = self._real(shape, obs_axis, act_axis, d, a)
                block[index] = state[name][b][index].detach().to("cpu", WEIGHT_DTYPE)
                n = block.numel()
                rows[b, start:start + n] = block.reshape(-1)
                start += n
        return rows

    @torch.no_grad()
    def load(self, policy, rows: torch.Tensor) -> None:
        """Write (B, n_params) rows into `policy` (a `StackedActorCritic` of B bodies, any padding)."""
        widths = self._widths(policy.obs_mask.cpu(), policy.act_mask.cpu())
        rows = torch.as_tensor(rows, dtype=WEIGHT_DTYPE)
        if tuple(rows.shape) != (len(widths), self.n_params):
            raise ValueError(f"rows of shape {tuple(rows.shape)}, expected {(len(widths), self.n_params)}")
        params = dict(policy.named_parameters())
        for b, (d, a) in enumerate(widths):
            self._check(d, a)
            start = 0
            for name, shape, obs_axis, act_axis in self.entries():
                n = math.prod(shape)
                block = rows[b, start:start + n].reshape(shape)
                start += n
                target = params[name][b]
                target.zero_()
                index = self._real(shape, obs_axis, act_axis, d, a)
                target[index] = block[index].to(target.device, target.dtype)


class PPOSpec:
    """The controller spec the loop needs for 'ppo': `n_params` (the layout's row) and
    `init_weights`, zeros (PPO initialises each body's networks itself, from the body's seed)."""

    def __init__(self, layout: PolicyLayout):
        self.layout = layout
        self.n_params = layout.n_params

    def init_weights(self, n: int, generator=None, dtype=WEIGHT_DTYPE) -> torch.Tensor:
        return torch.zeros((n, self.n_params), dtype=dtype)


def policy_layout(config: EvolutionConfig, settings: PPOConfig | None = None) -> PolicyLayout:
    settings = settings if settings is not None else ppo_settings(config)
    return PolicyLayout.of(config.env, config.size, settings.hidden)


# ---------------------------------------------------------------- the evaluation step

def ppo_evaluation(config: EvolutionConfig, settings: PPOConfig | None = None, on_trained=None):
    """The loop's evaluation step for controller 'ppo' (module docstring). `on_trained(batch,
    result)` is called after each generation's training (a `ppo.PPOResult`), e.g. for timings."""
    from .ppo import PPOTrainer

    settings = settings if settings is not None else ppo_settings(config)
    layout = policy_layout(config, settings)
    device = config.arch  # kernels.devices.ARCHES: the networks follow the physics (CUDA) or stay on the CPU

    def evaluate_generation(batch: GenerationBatch) -> GenerationScores:
        seeds = [0] * len(batch.bodies)
        for seed, generation, rows in batch.runs:
            for k in range(rows.start, rows.stop):
                seeds[k] = body_seed(seed, generation, k - rows.start)
        first_seed, generation, _ = batch.runs[0]  # seeds the tasks' random starts at reset (none on Walker-v0)
        env_seed = int(np.random.SeedSequence([int(first_seed), int(generation)]).generate_state(1)[0])
        trainer = PPOTrainer(config.env, list(batch.bodies), settings, seed=env_seed, device=device, seeds=seeds)
        try:
            result = trainer.learn()
        finally:
            trainer.close()
        if on_trained is not None:
            on_trained(batch, result)
        # fitness: each body's best deterministic evaluation; its row: the weights that scored it
        return GenerationScores(np.asarray(result.eval_return, dtype=np.float64), layout.rows(result.policy["best"]))

    return evaluate_generation


def codesign_kwargs(config: EvolutionConfig, on_trained=None) -> dict:
    """What `evo.loop.run_evolution` needs for controller 'ppo': the evaluation step, the spec and
    the PPO settings recorded in every run's config.json (a resume under others is refused)."""
    settings = ppo_settings(config)
    layout = policy_layout(config, settings)
    return dict(evaluate_generation=ppo_evaluation(config, settings, on_trained), controller_spec=PPOSpec(layout),
                run_config_extra={"ppo": settings.to_dict(),
                                  "ppo_policy_row": {"obs_width": layout.obs_width, "act_width": layout.act_width,
                                                     "n_params": layout.n_params}})


def run_codesign(config: EvolutionConfig, run_dirs, *, progress=None, should_stop=None, on_trained=None):
    """`evo.loop.run_evolution` with the PPO inner loop (one run per seed, resumable)."""
    return run_evolution(config, run_dirs, progress=progress, should_stop=should_stop,
                         **codesign_kwargs(config, on_trained))


@torch.no_grad()
def evaluate_rows(config: EvolutionConfig, bodies, rows: torch.Tensor, deterministic: bool = True) -> np.ndarray:
    """The evaluation return of stored policy rows (e.g. champion.pt) on their bodies: the
    deterministic policy, as the training scored them, or (`deterministic` False) one sample of
    the stochastic policy, as EvoGym 2.0.0's callback scores (noise from generators seeded 0..B-1
    as `ppo.body_seeds(0, B)`)."""
    from .ppo import PPOTrainer

    settings = ppo_settings(config)
    layout = policy_layout(config, settings)
    rows = torch.as_tensor(rows, dtype=WEIGHT_DTYPE).reshape(len(bodies), -1)
    trainer = PPOTrainer(config.env, [np.asarray(b) for b in bodies], settings, seed=0, device=config.arch)
    try:
        layout.load(trainer.policy, rows)
        from .ppo import torch_threads

        with torch_threads(1 if trainer.device.type == "cpu" else None):
            return trainer.evaluate(deterministic=deterministic)
    finally:
        trainer.close()


__all__ = ["ppo_settings", "PolicyLayout", "PPOSpec", "policy_layout", "ppo_evaluation", "codesign_kwargs",
           "run_codesign", "evaluate_rows", "body_seed"]
