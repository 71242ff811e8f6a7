"""PPO settings as one typed dataclass, and the two presets.

`EVOGYM_PRESET` is EvoGym 2.0.0's examples (`examples/ppo/args.py` and `run.py`: one env per
body, stable-baselines3's `MlpPolicy`, its defaults for everything the examples leave out).
`TVOX_PRESET` is taichi_vox's batched default, chosen by measurement (2026-12-22, 2 vCPUs, the
biped on Walker-v0, 400,000 timesteps, seed 0; wall includes the warm-cache kernel load):

| envs x steps, minibatch | eval return | env-steps/s | wall |
|---|---|---|---|
| 16 x 128, 128 (the earlier default) | (not rerun) | 4,463 (over 6 updates) | 90 s of training alone |
| 64 x 32, 128 | 4.60 | 4,086 | 110 s |
| 64 x 32, 512 | 4.09 | 6,541 | 73 s |
| 64 x 32, 512, lr 1e-3 | 3.39 | 5,707 | 82 s |
| 128 x 16, 512 | 3.96 | 6,439 | 74 s |
| 64 x 32, 1,024 | 2.59 | 6,650 | 72 s |
| 64 x 32, 512, mean bias at the action centre (this default) | 4.43 (seed 1: 4.03, against 2.80) | 6,082 | 78 s |

A rollout of 64 environments for 32 steps holds 2,048 samples per body, as 16 x 128 did, so a
run keeps 195 updates in 400,000 timesteps; minibatches of 512 (16 Adam steps per update, 4
epochs) at lr 5e-4. Each Adam step costs about 2.5 ms of torch overhead whatever its size, so
the minibatch count sets the update's cost; the kernel's cost per env step falls up to about 64
environments. The mean head's bias starts at the centre of the action range (1.1), not at SB3's
0: from 0 every mean action is clipped to the 0.6 limit, so the deterministic policy that is
evaluated barely moves until the means have climbed into the range. gamma, GAE, clip,
entropy, value and gradient-norm terms are EvoGym's.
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
    envs_per_body: int = 64
    n_steps: int = 32
    batch_size: int = 512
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
    centre_actions: bool = True  # the mean head's bias starts at the action range's centre (SB3: 0)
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
                          centre_actions=False,
                          learning_rate=2.5e-4, gamma=0.99, gae_lambda=0.95, clip_range=0.1, ent_coef=0.01,
                          vf_coef=0.5, max_grad_norm=0.5, eval_interval=100_000, n_evals=1, precision="f64")

TVOX_PRESET = PPOConfig()


def preset_summary(name: str) -> str:
    """The preset's rollout and update in a few words (the CLI's help, so that it never goes stale)."""
    c = preset(name)
    return (f"{c.envs_per_body} env{'s' if c.envs_per_body > 1 else ''} x {c.n_steps} steps per body, "
            f"minibatch {c.batch_size}, lr {c.learning_rate:g}")


def preset(name: str) -> PPOConfig:
    if name == "tvox":
        return TVOX_PRESET
    if name == "evogym":
        return EVOGYM_PRESET
    raise ValueError(f"unknown PPO preset {name!r}: expected one of {', '.join(PRESETS)}")
