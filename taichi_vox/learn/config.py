"""PPO settings as one typed dataclass, and the two presets.

`EVOGYM_PRESET` is EvoGym 2.0.0's examples (`examples/ppo/args.py` and `run.py`: one env per
body, stable-baselines3's `MlpPolicy`, its defaults for everything the examples leave out).
`TVOX_PRESET` is taichi_vox's batched default: 16 environments per body step together, so a
rollout of 128 steps holds 2,048 samples per body, cut into minibatches of 128 (64 Adam steps
per update, 4 epochs) at lr 5e-4; gamma, GAE, clip, entropy, value and gradient-norm terms are
EvoGym's. Measured on Walker-v0 (2 shared vCPUs, random actions): the VectorEnv gives 2,092,
2,349, 2,127 and 1,766 env-steps/s at 16, 64, 128 and 256 environments (f32; f64 2,254 at 16),
so more environments per body buy no speed on a CPU and only cost updates per timestep: 16
per body keeps 195 updates in 400,000 timesteps, and 16 bodies fill 256 environments. The
learning-rate/minibatch pair was not tuned by measurement (the machine was too loaded for
400k-step sweeps when this was written); `bench/ppo_speed.py` shows what it reaches.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

PRESETS = ("tvox", "evogym")


@dataclass(frozen=True)
class PPOConfig:
    """Every setting of a PPO run (all bodies of a batch share it).

    Rollout: `envs_per_body` environments per body step together for `n_steps` steps.
    Update: `n_epochs` passes over the rollout in minibatches of `batch_size` samples per body
    (the whole rollout when it is smaller),
    Adam (eps 1e-5, as SB3) at `learning_rate`, gradients clipped to `max_grad_norm` per body.
    Loss (SB3's): -clipped surrogate + `ent_coef` * (-entropy) + `vf_coef` * MSE(value, return),
    advantages by GAE(`gamma`, `gae_lambda`) and normalised per minibatch.
    Networks: separate policy and value MLPs with `hidden` tanh layers (SB3 MlpPolicy: 64, 64),
    orthogonal initialisation, a state-independent log std starting at `log_std_init`.
    Evaluation: every `eval_interval` timesteps per body and at the end, `n_evals` episodes of
    the deterministic policy (mean action) unless `eval_deterministic` is False.
    """

    total_timesteps: int = 400_000  # per body
    envs_per_body: int = 16
    n_steps: int = 128
    batch_size: int = 128
    n_epochs: int = 4
    learning_rate: float = 5e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.1
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantage: bool = True
    hidden: tuple[int, ...] = (64, 64)
    log_std_init: float = 0.0
    adam_eps: float = 1e-5
    eval_interval: int = 100_000
    n_evals: int = 1
    eval_deterministic: bool = True
    precision: str = "f64"  # the simulation's (EvoGym's is f64); the networks' is `dtype`
    dtype: str = "float32"
    max_episode_steps: int | None = None  # None: the task's EvoGym limit (500 for Walker-v0)

    def __post_init__(self):
        positive = ("total_timesteps", "envs_per_body", "n_steps", "batch_size", "n_epochs", "eval_interval",
                    "n_evals")
        for name in positive:
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name.replace('_', '-')} must be positive, got {getattr(self, name)}")
        if self.max_episode_steps is not None and int(self.max_episode_steps) < 1:
            raise ValueError(f"max-episode-steps must be positive, got {self.max_episode_steps}")
        if not 0 < self.learning_rate:
            raise ValueError(f"learning-rate must be positive, got {self.learning_rate}")
        if self.precision not in ("f32", "f64"):
            raise ValueError(f"precision must be 'f32' or 'f64', got {self.precision!r}")
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"dtype must be 'float32' or 'float64', got {self.dtype!r}")
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))

    @property
    def rollout_size(self) -> int:
        """Samples per body per rollout."""
        return self.envs_per_body * self.n_steps

    def to_dict(self) -> dict:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "PPOConfig":
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown PPO settings: {', '.join(sorted(unknown))}")
        return cls(**{**d, "hidden": tuple(d.get("hidden", (64, 64)))})

    def replace(self, **changes) -> "PPOConfig":
        return replace(self, **changes)


# EvoGym 2.0.0 examples/ppo/args.py defaults (n_envs 1, eval every 1e5 timesteps, 1 eval episode),
# SB3 2.x PPO/MlpPolicy defaults for the rest (normalised advantages, no value clipping, Adam eps
# 1e-5, pi/vf [64, 64] tanh, log std 0). EvoGym's callback evaluates with eval_policy's default,
# the stochastic policy; this preset evaluates the deterministic one (eval_deterministic=False
# gives the callback's choice).
EVOGYM_PRESET = PPOConfig(total_timesteps=1_000_000, envs_per_body=1, n_steps=128, batch_size=4, n_epochs=4,
                          learning_rate=2.5e-4, gamma=0.99, gae_lambda=0.95, clip_range=0.1, ent_coef=0.01,
                          vf_coef=0.5, max_grad_norm=0.5, eval_interval=100_000, n_evals=1, precision="f64")

TVOX_PRESET = PPOConfig()


def preset(name: str) -> PPOConfig:
    if name == "tvox":
        return TVOX_PRESET
    if name == "evogym":
        return EVOGYM_PRESET
    raise ValueError(f"unknown PPO preset {name!r}: expected one of {', '.join(PRESETS)}")
