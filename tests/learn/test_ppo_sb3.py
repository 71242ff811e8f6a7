"""Same math as stable-baselines3: on one rollout batch and the same weights, taichi_vox's GAE,
PPO loss terms, gradients and Adam updates equal SB3's own `PPO.train` to 1e-6.

SB3 runs in float64 here (its buffer subclassed to hold float64, its policy cast, its float32
cast of observations skipped), so that the comparison tests the formulas, not float32 rounding.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

sb3 = pytest.importorskip("stable_baselines3")
from stable_baselines3.common.buffers import RolloutBuffer  # noqa: E402
from stable_baselines3.common.logger import Logger  # noqa: E402

from taichi_vox.learn.config import PPOConfig  # noqa: E402
from taichi_vox.learn.losses import Minibatch, ppo_losses  # noqa: E402
from taichi_vox.learn.policy import StackedActorCritic  # noqa: E402
from taichi_vox.learn.rollout import gae  # noqa: E402
from taichi_vox.learn.update import ppo_update  # noqa: E402

OBS, ACT, T, ENVS = 7, 3, 16, 2
TOL = dict(rtol=1e-6, atol=1e-6)


class Float64Buffer(RolloutBuffer):
    def reset(self) -> None:
        super().reset()
        for name in ("rewards", "returns", "episode_starts", "values", "log_probs", "advantages"):
            setattr(self, name, getattr(self, name).astype(np.float64))


class BoxEnv(gym.Env):
    """Only the spaces matter: SB3 trains on a buffer filled by the test."""
    observation_space = gym.spaces.Box(-10.0, 10.0, (OBS,), dtype=np.float64)
    action_space = gym.spaces.Box(0.6, 1.6, (ACT,), dtype=np.float64)

    def reset(self, *, seed=None, options=None):
        return np.zeros(OBS), {}

    def step(self, action):
        return np.zeros(OBS), 0.0, False, False, {}


@pytest.fixture(autouse=True)
def sb3_in_float64(monkeypatch):
    """SB3 casts Box observations to float32 before its networks (preprocess_obs); keep them
    float64 so that its float64 policy runs (nothing else of SB3 changes)."""
    import stable_baselines3.common.policies as policies

    monkeypatch.setattr(policies, "preprocess_obs", lambda obs, space, normalize_images=True: obs.double())


def _sb3_model(batch_size: int, n_epochs: int, max_grad_norm: float):
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env(BoxEnv, n_envs=ENVS)
    model = PPO("MlpPolicy", env, n_steps=T, batch_size=batch_size, n_epochs=n_epochs, learning_rate=2.5e-4,
                gamma=0.99, gae_lambda=0.95, clip_range=0.1, ent_coef=0.01, vf_coef=0.5,
                max_grad_norm=max_grad_norm, rollout_buffer_class=Float64Buffer, seed=3, device="cpu")
    model.policy.to(torch.float64)
    with torch.no_grad():
        model.policy.log_std.fill_(-0.3)  # not SB3's 0, so the std enters every term
    model.policy.optimizer = torch.optim.Adam(model.policy.parameters(), lr=2.5e-4, eps=1e-5)
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def _fill(model, rng):
    """A rollout as SB3 would store it: actions from the policy (noise added), old log-probs a
    little off the current ones so that some ratios leave the clip range."""
    buf = model.rollout_buffer
    buf.reset()
    for t in range(T):
        obs = rng.normal(size=(ENVS, OBS))
        with torch.no_grad():
            dist = model.policy.get_distribution(torch.as_tensor(obs))
            actions = dist.sample()
            logp = dist.log_prob(actions) + torch.as_tensor(rng.normal(scale=0.15, size=ENVS))
            values = model.policy.predict_values(torch.as_tensor(obs))
        starts = (rng.random(ENVS) < 0.15).astype(np.float64) if t else np.ones(ENVS)
        buf.add(obs, actions.numpy(), rng.normal(size=ENVS), starts, values, logp)
    last_values = torch.as_tensor(rng.normal(size=(ENVS, 1)))
    dones = (rng.random(ENVS) < 0.5)
    return last_values, dones


def _tvox_policy(model) -> StackedActorCritic:
    """taichi_vox's networks for one body holding SB3's weights."""
    net = StackedActorCritic(torch.ones(1, OBS, dtype=torch.bool), torch.ones(1, ACT, dtype=torch.bool),
                             (64, 64), 0.0, torch.float64)
    p = model.policy
    pi = [m for m in p.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    vf = [m for m in p.mlp_extractor.value_net if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        for dst_w, dst_b, src in [*zip(net.pi_w, net.pi_b, pi), *zip(net.vf_w, net.vf_b, vf),
                                  (net.mean_w, net.mean_b, p.action_net), (net.value_w, net.value_b, p.value_net)]:
            dst_w[0] = src.weight.T
            dst_b[0, 0] = src.bias
        net.log_std[0] = p.log_std
    return net


def _tvox_params_as_sb3(net: StackedActorCritic) -> list[torch.Tensor]:
    """taichi_vox's parameters (body 0) in the order and layout of SB3's policy.parameters()."""
    out = []
    out.append(net.log_std[0])
    for w, b in zip(net.pi_w, net.pi_b):
        out += [w[0].T, b[0, 0]]
    for w, b in zip(net.vf_w, net.vf_b):
        out += [w[0].T, b[0, 0]]
    out += [net.mean_w[0].T, net.mean_b[0, 0], net.value_w[0].T, net.value_b[0, 0]]
    return out


def _grads_as_sb3(net: StackedActorCritic) -> list[torch.Tensor]:
    out = [net.log_std.grad[0]]
    for w, b in [*zip(net.pi_w, net.pi_b), *zip(net.vf_w, net.vf_b), (net.mean_w, net.mean_b),
                 (net.value_w, net.value_b)]:
        out += [w.grad[0].T, b.grad[0, 0]]
    return out


def _sb3_params(model) -> list[torch.Tensor]:
    named = dict(model.policy.named_parameters())
    order = ["log_std"] + [f"mlp_extractor.policy_net.{i}.{k}" for i in (0, 2) for k in ("weight", "bias")] + \
            [f"mlp_extractor.value_net.{i}.{k}" for i in (0, 2) for k in ("weight", "bias")] + \
            ["action_net.weight", "action_net.bias", "value_net.weight", "value_net.bias"]
    return [named[k].detach().clone() for k in order]


def _flat_data(buf) -> dict:
    """SB3's buffer after its train() (get() flattened it environment-major) as taichi_vox's batch."""
    assert buf.generator_ready
    f = lambda a: torch.as_tensor(a).reshape(T * ENVS, -1).squeeze(-1)[None]  # noqa: E731
    return dict(obs=f(buf.observations), actions=f(buf.actions), old_log_probs=f(buf.log_probs),
                advantages=f(buf.advantages), returns=f(buf.returns), valid=torch.ones(1, T * ENVS, dtype=torch.bool))


def _config(batch_size, n_epochs, max_grad_norm) -> PPOConfig:
    return PPOConfig(total_timesteps=T * ENVS, envs_per_body=ENVS, n_steps=T, batch_size=batch_size,
                     n_epochs=n_epochs, learning_rate=2.5e-4, clip_range=0.1, ent_coef=0.01, vf_coef=0.5,
                     max_grad_norm=max_grad_norm, dtype="float64")


def test_gae_equals_sb3():
    rng = np.random.default_rng(0)
    model = _sb3_model(T * ENVS, 1, 0.5)
    last_values, dones = _fill(model, rng)
    buf = model.rollout_buffer
    buf.compute_returns_and_advantage(last_values, dones)
    # SB3's episode_starts[t + 1] is "the episode ended at t"; its dones are the last step's
    ended = np.concatenate([buf.episode_starts[1:], dones[None].astype(np.float64)], 0).astype(bool)
    v = torch.as_tensor(buf.values)
    adv, ret = gae(torch.as_tensor(buf.rewards), v, torch.as_tensor(ended), last_values.flatten(), 0.99, 0.95)
    np.testing.assert_allclose(adv.numpy(), buf.advantages, **TOL)
    np.testing.assert_allclose(ret.numpy(), buf.returns, **TOL)


def test_loss_terms_and_gradients_equal_sb3(monkeypatch):
    """One minibatch holding the whole rollout: SB3's logged loss terms, its gradients before
    clipping and its parameters after one clipped Adam step, against taichi_vox's."""
    rng = np.random.default_rng(1)
    model = _sb3_model(T * ENVS, 1, max_grad_norm=0.05)  # small enough that the clip acts
    last_values, dones = _fill(model, rng)
    model.rollout_buffer.compute_returns_and_advantage(last_values, dones)
    net = _tvox_policy(model)
    records, grads = {}, []
    monkeypatch.setattr(model.logger, "record", lambda k, v, exclude=None: records.__setitem__(k, v))
    clip = torch.nn.utils.clip_grad_norm_

    def recording_clip(params, max_norm, *a, **kw):
        params = list(params)
        grads.append([p.grad.detach().clone() for p in params])
        return clip(params, max_norm, *a, **kw)

    monkeypatch.setattr(torch.nn.utils, "clip_grad_norm_", recording_clip)
    named = [n for n, _ in model.policy.named_parameters()]
    model.train()
    data = _flat_data(model.rollout_buffer)

    mb = Minibatch(**data)
    terms = ppo_losses(net, mb, 0.1, 0.01, 0.5)
    assert float(terms.policy[0]) == pytest.approx(records["train/policy_gradient_loss"], abs=1e-6)
    assert float(terms.value[0]) == pytest.approx(records["train/value_loss"], abs=1e-6)
    assert float(terms.entropy[0]) == pytest.approx(records["train/entropy_loss"], abs=1e-6)
    assert float(terms.loss[0]) == pytest.approx(records["train/loss"], abs=1e-6)
    assert float(terms.clip_fraction[0]) == pytest.approx(records["train/clip_fraction"], abs=1e-6)
    assert 0 < records["train/clip_fraction"] < 1  # both branches of the clipped surrogate are exercised
    assert float(terms.approx_kl[0]) == pytest.approx(float(records["train/approx_kl"]), abs=1e-6)
    terms.loss.sum().backward()
    sb3_grads = dict(zip(named, grads[0]))
    order = ["log_std"] + [f"mlp_extractor.policy_net.{i}.{k}" for i in (0, 2) for k in ("weight", "bias")] + \
            [f"mlp_extractor.value_net.{i}.{k}" for i in (0, 2) for k in ("weight", "bias")] + \
            ["action_net.weight", "action_net.bias", "value_net.weight", "value_net.bias"]
    for name, mine in zip(order, _grads_as_sb3(net)):
        np.testing.assert_allclose(mine.numpy(), sb3_grads[name].numpy(), err_msg=name, **TOL)
    total = torch.sqrt(sum((g ** 2).sum() for g in grads[0]))
    assert total > 0.05  # the clip scaled this step


@pytest.mark.parametrize("batch_size,n_epochs", [(T * ENVS, 1), (4, 2), (10, 2)])
def test_updates_equal_sb3(batch_size, n_epochs):
    """Whole optimisation phases (SB3's minibatch order replayed): parameters after every
    clipped Adam step of `ppo_update` equal SB3's after its `train()`; batch 4 is EvoGym's and
    10 leaves a short last minibatch."""
    rng = np.random.default_rng(2)
    model = _sb3_model(batch_size, n_epochs, max_grad_norm=0.5)
    last_values, dones = _fill(model, rng)
    model.rollout_buffer.compute_returns_and_advantage(last_values, dones)
    net = _tvox_policy(model)
    np.random.seed(11)
    orders = [torch.as_tensor(np.random.permutation(T * ENVS))[None] for _ in range(n_epochs)]
    np.random.seed(11)  # SB3's buffer draws its orders from np.random
    model.train()
    data = _flat_data(model.rollout_buffer)
    cfg = _config(batch_size, n_epochs, 0.5)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.learning_rate, eps=cfg.adam_eps)
    ppo_update(net, opt, data, cfg, [torch.Generator()], orders=orders)
    for mine, theirs in zip(_tvox_params_as_sb3(net), _sb3_params(model)):
        np.testing.assert_allclose(mine.detach().numpy(), theirs.numpy(), **TOL)
    moved = _tvox_params_as_sb3(_tvox_policy(_sb3_model(batch_size, n_epochs, 0.5)))
    assert not all(torch.equal(a, b) for a, b in zip(moved, _tvox_params_as_sb3(net)))
