"""PPO (Schulman et al. 2017) on `VoxelVectorEnv`, batched over environments and over bodies.

One `PPOTrainer` trains B bodies at once, each with `envs_per_body` environments and its own
policy and value networks (`policy.StackedActorCritic`, weights stacked over bodies). All
B x E environments step in one kernel call per env step; the networks run once per step for
every body (batched matmuls), and each update draws every body's minibatch at once. Body b's
randomness (initial weights, action noise, minibatch order) comes from its own generator, its
loss is its own mean, its gradient is clipped on its own norm, and Adam is element-wise, so a
body trains as it would alone.

The math is stable-baselines3's PPO (tests/learn/test_ppo_sb3.py checks it term by term): GAE,
advantages normalised per minibatch, the clipped surrogate, an unclipped value loss, the
entropy bonus, gradient clipping, Adam with eps 1e-5, sampled actions clipped to the action
limits before the env sees them (the unclipped ones are what the policy is scored on).

Evaluation follows EvoGym's examples (`ppo/callback.py`, `ppo/eval.py`): every
`eval_interval` timesteps and at the end, `n_evals` episodes per body from `reset(seed=42)`,
summing rewards until the episode ends -- eval_policy zeroes the reward of the step that ends
it, and so does this -- and the run's result is the best evaluation. The policy evaluated is
the deterministic one (the mean action; EvoGym's callback uses eval_policy's default, the
stochastic one: `eval_deterministic=False`).

Exact resume: a checkpoint after every update holds the networks, Adam, every generator and the
actions applied since the last step at which every environment started an episode together
(for Walker-like tasks with fixed-length episodes, at most one episode's worth). Resuming
rebuilds the environments by replaying those actions from `reset(seed)` -- the simulation is
deterministic -- and checks that it reaches the very observations the checkpoint recorded.
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import torch

from .config import PPOConfig
from .policy import StackedActorCritic
from .rollout import Rollout, bootstrap_truncated, gae
from .update import ppo_update

EVAL_SEED = 42  # EvoGym's eval_policy default
# minibatch rows (bodies x batch_size) from which the update runs on all of torch's threads on CPU
# (16 bodies x 128: 7 % more env-steps/s than one thread; 1 x 128: 4 % fewer; 2 cores)
PARALLEL_UPDATE_ROWS = 1024


@contextmanager
def torch_threads(n: int | None):
    """Run torch on `n` threads inside the block (None: leave as is). The networks' work per env
    step and per minibatch is tiny; torch's idle threads spinning beside Taichi's made each
    forward pass cost 3-16 ms on 2 cores (measured, 64 envs), one thread makes it negligible."""
    if n is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def resolve_device(device: str, precision: str = "f64") -> tuple[str, torch.device]:
    """The Taichi backend of an arch name (`kernels.devices.ARCHES`: auto, cpu, cuda, vulkan, metal,
    gpu) and the torch device of the policy beside it: CUDA's memory is shared with the kernel,
    the other backends' outputs come through host memory, so the policy stays on the CPU."""
    from ..kernels.devices import resolve_arch, torch_device

    backend = resolve_arch(device, precision)
    return backend, torch.device(torch_device(backend))


def body_seeds(seed: int, n_bodies: int) -> list[int]:
    """Body b's generator seed: a SeedSequence of (seed, b), so it does not depend on B."""
    return [int(np.random.SeedSequence([int(seed), b]).generate_state(1, dtype=np.uint64)[0] >> 1)
            for b in range(n_bodies)]


@dataclass
class Progress:
    timesteps: int  # per body
    total: int
    env_steps_per_s: float
    mean_return: float  # over bodies, of each body's latest finished training episodes (NaN before any)


@dataclass
class PPOResult:
    eval_return: np.ndarray  # (B,) best evaluation per body
    final_eval_return: np.ndarray  # (B,) the last evaluation
    history: pd.DataFrame
    timesteps: int
    env_steps: int
    train_seconds: float  # rollouts and updates
    eval_seconds: float
    setup_seconds: float  # environments built (kernel compile or load included) + reset
    num_envs: int
    policy: dict = field(repr=False, default_factory=dict)

    @property
    def env_steps_per_s(self) -> float:
        return self.env_steps / self.train_seconds if self.train_seconds > 0 else float("nan")


class PPOTrainer:
    """PPO for `bodies` (a list of material matrices) on one task; see the module docstring."""

    def __init__(self, task_id: str, bodies, config: PPOConfig, seed: int = 0, connections=None,
                 device: str = "auto", seeds: list[int] | None = None):
        from ..gym.vector import VoxelVectorEnv

        t0 = time.perf_counter()
        self.config, self.task_id, self.seed = config, task_id, int(seed)
        self.arch, self.device = resolve_device(device, config.precision)
        self.dtype = getattr(torch, config.dtype)
        self.bodies = [np.asarray(b, dtype=np.int64) for b in bodies]
        B, E = len(self.bodies), config.envs_per_body
        if connections is None:
            connections = [None] * B
        self.connections = list(connections)
        self._env_args = dict(bodies=[b for b in self.bodies for _ in range(E)],
                              connections=[c for c in self.connections for _ in range(E)],
                              arch=self.arch, precision=config.precision, max_episode_steps=config.max_episode_steps)
        self.env = VoxelVectorEnv(task_id, B * E, **self._env_args)
        self.B, self.E = B, E
        self.low = torch.as_tensor(self.env.single_action_space.low, dtype=self.dtype, device=self.device)
        self.high = torch.as_tensor(self.env.single_action_space.high, dtype=self.dtype, device=self.device)
        obs, info = self.env.reset(seed=self.seed)
        D, A = self.env.single_observation_space.shape[0], self.env.single_action_space.shape[0]
        obs_mask = np.asarray(info.get("observation_mask", np.ones((B * E, D), dtype=bool)))[::E]
        act_mask = np.asarray(info.get("action_mask", np.ones((B * E, A), dtype=bool)))[::E]
        self.seeds = list(seeds) if seeds is not None else body_seeds(seed, B)
        if len(self.seeds) != B:
            raise ValueError(f"seeds has {len(self.seeds)} entries for {B} bodies")
        self.generators = [torch.Generator().manual_seed(s) for s in self.seeds]
        self.eval_generators = [torch.Generator().manual_seed(s ^ 0x5EED) for s in self.seeds]
        self.policy = StackedActorCritic(torch.as_tensor(obs_mask), torch.as_tensor(act_mask), config.hidden,
                                         config.log_std_init, self.dtype)
        # centred: the deterministic policy starts mid-range, not clipped at the low limit
        self.policy.initialise(self.generators, ((self.low + self.high) / 2).cpu() if config.centre_actions else None)
        self.policy.to(self.device)
        self.optimizer = torch.optim.Adam(self.policy.parameters(), lr=config.learning_rate, eps=config.adam_eps)
        self.rollout = Rollout.empty(config.n_steps, B, E, D, A, self.dtype, self.device)
        # torch threads on CPU (None: torch's own): rollouts on one, so that idle pool threads do not
        # spin beside the kernel; a big update (many bodies' minibatches at once) on every core
        on_cpu = self.device.type == "cpu"
        self._rollout_threads = 1 if on_cpu else None
        self._update_threads = 1 if on_cpu and B * config.batch_size < PARALLEL_UPDATE_ROWS else None
        self._eval_env = None
        # the run's position
        self.timesteps = 0  # per body
        self.updates = 0
        self.train_seconds = 0.0
        self.eval_seconds = 0.0
        self._obs = self._torch_obs(obs)
        self._resetting = np.zeros(B * E, dtype=bool)
        self._episode_return = np.zeros(B * E)
        self._action_log: list[np.ndarray] = []  # actions since every env last started together
        self._replay_from_start = self.env.task.init_state is not None  # the task draws at resets
        self.history: list[dict] = []
        self.best_eval = np.full(B, -np.inf)
        self.last_eval = np.full(B, np.nan)
        self.best_state = {k: v.detach().clone() for k, v in self.policy.state_dict().items()}
        self._next_eval = config.eval_interval
        self.setup_seconds = time.perf_counter() - t0

    # --- helpers ------------------------------------------------------------------------------
    def _torch_obs(self, obs) -> torch.Tensor:
        return torch.as_tensor(np.asarray(obs), dtype=self.dtype).to(self.device).view(self.B, self.E, -1)

    @property
    def num_envs(self) -> int:
        return self.B * self.E

    # --- rollout -------------------------------------------------------------------------------
    @torch.no_grad()
    def collect_rollout(self) -> list[list[float]]:
        """Step every environment `n_steps` times; returns each body's finished episode returns."""
        ro, B, E = self.rollout, self.B, self.E
        finished: list[list[float]] = [[] for _ in range(B)]
        for t in range(self.config.n_steps):
            mean, value = self.policy(self._obs)
            actions = self.policy.sample(mean, self.generators)
            ro.obs[t], ro.actions[t], ro.values[t] = self._obs, actions, value
            ro.log_probs[t] = self.policy.log_prob(mean, actions)
            applied = torch.maximum(torch.minimum(actions, self.high), self.low).reshape(B * E, -1).cpu().numpy()
            self._action_log.append(applied)
            obs, reward, terminated, truncated, _ = self.env.step(applied.astype(np.float64))
            valid = ~self._resetting
            if self._resetting.all() and not self._replay_from_start:
                self._action_log = []  # every env restarted at this step, as after reset(): replay from here
            ended = np.asarray(terminated) | np.asarray(truncated)
            self._episode_return += np.asarray(reward) * valid
            for i in np.flatnonzero(ended):
                finished[i // E].append(float(self._episode_return[i]))
            self._episode_return[ended | ~valid] = 0.0
            self._resetting = ended
            as_t = lambda x, dt=self.dtype: torch.as_tensor(np.asarray(x)).to(self.device, dt).view(B, E)  # noqa: E731
            ro.rewards[t], ro.truncated[t] = as_t(reward), as_t(truncated, torch.bool)
            ro.valid[t] = as_t(valid, torch.bool)
            ro.dones[t] = as_t(ended | ~valid, torch.bool)
            self._obs = self._torch_obs(obs)
        self.timesteps += self.config.n_steps * E
        return finished

    # --- update -------------------------------------------------------------------------------
    def _flat(self, x: torch.Tensor) -> torch.Tensor:
        """(T, B, E, ...) -> (B, E*T, ...), environment-major like SB3's buffer."""
        x = x.transpose(0, 1).transpose(1, 2)  # (B, E, T, ...)
        return x.reshape(self.B, self.E * x.shape[2], *x.shape[3:])

    def update(self) -> dict:
        """Advantages, then `n_epochs` passes of per-body minibatches; the per-body mean terms."""
        cfg, ro = self.config, self.rollout
        with torch.no_grad():
            last_values = self.policy(self._obs)[1]
            rewards = bootstrap_truncated(ro.rewards, ro.values, ro.truncated, last_values, cfg.gamma)
            advantages, returns = gae(rewards, ro.values, ro.dones, last_values, cfg.gamma, cfg.gae_lambda)
        data = dict(obs=self._flat(ro.obs), actions=self._flat(ro.actions), old_log_probs=self._flat(ro.log_probs),
                    advantages=self._flat(advantages), returns=self._flat(returns), valid=self._flat(ro.valid))
        return self.train_on(data)

    def train_on(self, data: dict) -> dict:
        """The optimisation phase on a flattened batch {name: (B, N, ...)} (`update.ppo_update`)."""
        terms = ppo_update(self.policy, self.optimizer, data, self.config, self.generators)
        self.updates += 1
        return terms

    # --- evaluation ---------------------------------------------------------------------------
    @torch.no_grad()
    def evaluate(self, deterministic: bool | None = None) -> np.ndarray:
        """Mean return per body over `n_evals` episodes (EvoGym's eval_policy; module docstring)."""
        from ..gym.vector import VoxelVectorEnv

        deterministic = self.config.eval_deterministic if deterministic is None else deterministic
        n = self.config.n_evals
        if self._eval_env is None:
            self._eval_env = VoxelVectorEnv(self.task_id, self.B * n, bodies=[b for b in self.bodies for _ in range(n)],
                                            connections=[c for c in self.connections for _ in range(n)],
                                            arch=self.arch, precision=self.config.precision,
                                            max_episode_steps=self.config.max_episode_steps)
        env = self._eval_env
        obs, _ = env.reset(seed=EVAL_SEED)
        done = np.zeros(self.B * n, dtype=bool)
        total = np.zeros(self.B * n)
        while not done.all():
            x = torch.as_tensor(np.asarray(obs), dtype=self.dtype).to(self.device).view(self.B, n, -1)
            mean, _ = self.policy(x)
            actions = mean if deterministic else self.policy.sample(mean, self.eval_generators)
            applied = torch.maximum(torch.minimum(actions, self.high), self.low).reshape(self.B * n, -1)
            obs, reward, terminated, truncated, _ = env.step(applied.cpu().numpy().astype(np.float64))
            done |= np.asarray(terminated) | np.asarray(truncated)
            total += np.where(done, 0.0, np.asarray(reward))  # eval_policy: zeroed from the ending step on
        return total.reshape(self.B, n).mean(1)

    def _evaluate_and_keep_best(self) -> np.ndarray:
        t0 = time.perf_counter()
        with torch_threads(self._rollout_threads):
            ret = self.evaluate()
        self.eval_seconds += time.perf_counter() - t0
        self.last_eval = ret
        better = ret > self.best_eval
        if better.any():
            self.best_eval = np.where(better, ret, self.best_eval)
            state = self.policy.state_dict()
            for k, v in state.items():
                if v.dim() > 0 and v.shape[0] == self.B:
                    self.best_state[k][torch.as_tensor(better)] = v.detach()[torch.as_tensor(better)].clone()
        return ret

    def close(self) -> None:
        """Close the training environment and, once one was built, the evaluation environment."""
        for env in (self.env, self._eval_env):
            if env is not None:
                env.close()

    # --- the loop -----------------------------------------------------------------------------
    def done(self) -> bool:
        return self.timesteps >= self.config.total_timesteps

    def step(self) -> None:
        """One rollout and one update (and an evaluation when one is due); history rows appended."""
        t0 = time.perf_counter()
        with torch_threads(self._rollout_threads):
            finished = self.collect_rollout()
        with torch_threads(self._update_threads):  # its spinning threads overlap one kernel call at most
            terms = self.update()
        self.train_seconds += time.perf_counter() - t0
        evaluated = None
        if self.timesteps >= self._next_eval or self.done():
            evaluated = self._evaluate_and_keep_best()
            while self._next_eval <= self.timesteps:
                self._next_eval += self.config.eval_interval
        with torch.no_grad():
            std = (torch.exp(self.policy.log_std) * self.policy.act_mask).sum(1) / self.policy.act_mask.sum(1)
        for b in range(self.B):
            self.history.append(dict(
                body=b, update=self.updates, timesteps=self.timesteps, wall_time=self.train_seconds + self.eval_seconds,
                episodes=len(finished[b]), episode_return=float(np.mean(finished[b])) if finished[b] else np.nan,
                policy_loss=terms["policy"][b], value_loss=terms["value"][b], entropy_loss=terms["entropy"][b],
                approx_kl=terms["approx_kl"][b], clip_fraction=terms["clip_fraction"][b], std=float(std[b]),
                eval_return=float(evaluated[b]) if evaluated is not None else np.nan))

    def progress(self) -> Progress:
        recent = pd.DataFrame(self.history[-4 * self.B:]) if self.history else pd.DataFrame()
        ret = float("nan")
        if len(recent) and recent["episode_return"].notna().any():
            ret = float(recent.dropna(subset=["episode_return"]).groupby("body")["episode_return"].last().mean())
        sps = self.timesteps * self.B / self.train_seconds if self.train_seconds else 0.0
        return Progress(self.timesteps, self.config.total_timesteps, sps, ret)

    def learn(self, progress=None, should_stop=None, checkpoint=None, checkpoint_every_s: float = 0.0) -> PPOResult:
        """Train to `total_timesteps`; `progress(Progress)` after every update; `checkpoint(state)`
        (a state_dict) after an update once `checkpoint_every_s` seconds have passed since the
        last one (0: after every update), and always after the last update and before stopping
        early when `should_stop()` (a rerun then finds the job finished or resumes it exactly)."""
        last_checkpoint = time.perf_counter()
        while not self.done():
            self.step()
            stop = should_stop is not None and should_stop()
            due = stop or self.done() or time.perf_counter() - last_checkpoint >= checkpoint_every_s
            if checkpoint is not None and due:
                checkpoint(self.state_dict())
                last_checkpoint = time.perf_counter()
            if progress is not None:
                progress(self.progress())
            if stop:
                break
        return self.result()

    def result(self) -> PPOResult:
        return PPOResult(
            eval_return=self.best_eval.copy(), final_eval_return=self.last_eval.copy(),
            history=pd.DataFrame(self.history), timesteps=self.timesteps,
            env_steps=self.timesteps * self.B, train_seconds=self.train_seconds, eval_seconds=self.eval_seconds,
            setup_seconds=self.setup_seconds, num_envs=self.num_envs,
            policy={"final": {k: v.detach().cpu().clone() for k, v in self.policy.state_dict().items()},
                    "best": {k: v.cpu().clone() for k, v in self.best_state.items()},
                    "config": self.config.to_dict(), "task_id": self.task_id,
                    "obs_mask": self.policy.obs_mask.cpu(), "act_mask": self.policy.act_mask.cpu()})

    # --- checkpoints --------------------------------------------------------------------------
    def state_dict(self) -> dict:
        log = np.stack(self._action_log) if self._action_log else np.zeros((0, self.num_envs, 0))
        return {
            "policy": {k: v.detach().cpu().clone() for k, v in self.policy.state_dict().items()},
            "optimizer": self.optimizer.state_dict(),
            "generators": [g.get_state() for g in self.generators],
            "eval_generators": [g.get_state() for g in self.eval_generators],
            "timesteps": self.timesteps, "updates": self.updates, "next_eval": self._next_eval,
            "train_seconds": self.train_seconds, "eval_seconds": self.eval_seconds,
            "obs": self._obs.detach().cpu().clone(), "resetting": self._resetting.copy(),
            "episode_return": self._episode_return.copy(), "action_log": log,
            "history": list(self.history), "best_eval": self.best_eval.copy(), "last_eval": self.last_eval.copy(),
            "best_state": {k: v.cpu().clone() for k, v in self.best_state.items()},
        }

    def load_state_dict(self, state: dict) -> None:
        """Go on from `state` exactly: networks, Adam, generators, and the environments rebuilt
        by replaying the logged actions (checked against the recorded observations)."""
        self.policy.load_state_dict(state["policy"])
        self.optimizer.load_state_dict(state["optimizer"])
        for g, s in zip(self.generators, state["generators"]):
            g.set_state(s)
        for g, s in zip(self.eval_generators, state["eval_generators"]):
            g.set_state(s)
        self.timesteps, self.updates, self._next_eval = state["timesteps"], state["updates"], state["next_eval"]
        self.train_seconds, self.eval_seconds = state["train_seconds"], state["eval_seconds"]
        self.history, self.best_eval, self.last_eval = list(state["history"]), state["best_eval"], state["last_eval"]
        self.best_state = {k: v.to(self.device) for k, v in state["best_state"].items()}
        obs, _ = self.env.reset(seed=self.seed)
        log = state["action_log"]
        for applied in log:
            obs, *_ = self.env.step(np.asarray(applied, dtype=np.float64))
        self._action_log = list(log)
        self._obs = self._torch_obs(obs)
        if not torch.equal(self._obs.cpu(), state["obs"]):
            raise RuntimeError("resume: replaying the logged actions did not reach the checkpoint's observations")
        self._resetting = state["resetting"].copy()
        self._episode_return = state["episode_return"].copy()
