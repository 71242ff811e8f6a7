"""Many bodies in one batch train as each would alone, and a resumed run equals an uninterrupted one.

Tiny budgets on Walker-v0: 2 environments per body, 8-step rollouts, 5-step episodes (so that
episodes end, environments autoreset and every environment restarts together inside a run).
"""
from __future__ import annotations

import numpy as np
import pytest
import torch

from taichi_vox.learn.config import PPOConfig
from taichi_vox.learn.losses import clip_grad_norm_per_body
from taichi_vox.learn.policy import StackedActorCritic
from taichi_vox.learn.ppo import PPOTrainer, body_seeds
from taichi_vox.learn.update import ppo_update

BIG = np.array([[3, 3, 3], [3, 0, 3]])  # 6 voxels
SMALL = np.array([[4, 3], [3, 0]])  # 3 voxels: fewer points and actuators (padded in a batch)
TINY = PPOConfig(total_timesteps=48, envs_per_body=2, n_steps=8, batch_size=4, n_epochs=2, learning_rate=3e-3,
                 eval_interval=32, max_episode_steps=5, dtype="float64", precision="f64")


def _stacked(obs_masks, act_masks, seeds) -> StackedActorCritic:
    net = StackedActorCritic(torch.as_tensor(obs_masks), torch.as_tensor(act_masks), (16, 16), 0.0, torch.float64)
    net.initialise([torch.Generator().manual_seed(s) for s in seeds])
    return net


def _batch(B, N, D, A, seed):
    g = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.randn(*s, generator=g, dtype=torch.float64)  # noqa: E731
    return dict(obs=r(B, N, D), actions=r(B, N, A), old_log_probs=r(B, N) - 3, advantages=r(B, N), returns=r(B, N),
                valid=torch.rand(B, N, generator=g) > 0.1)


def test_padded_body_updates_as_alone():
    """Body 0 (6 of 8 inputs real, 2 of 3 actuators) stacked beside body 1: its weights after
    an optimisation phase equal those of the same body trained alone at its own widths, and
    body 1's data do not move it."""
    obs_mask = torch.tensor([[1, 1, 0, 1, 1, 1, 1, 0], [1] * 8], dtype=torch.bool)
    act_mask = torch.tensor([[1, 0, 1], [1, 1, 1]], dtype=torch.bool)
    cfg = PPOConfig(total_timesteps=24, envs_per_body=3, n_steps=8, batch_size=5, n_epochs=3, max_grad_norm=0.3,
                    dtype="float64")
    data = _batch(2, 24, 8, 3, 0)
    data["obs"] = data["obs"] * obs_mask[:, None, :]  # padded entries are 0, as the env gives them

    def train(net, data, seeds):
        opt = torch.optim.Adam(net.parameters(), lr=1e-2, eps=1e-5)
        ppo_update(net, opt, data, cfg, [torch.Generator().manual_seed(s + 1) for s in seeds])
        return net

    both = train(_stacked(obs_mask, act_mask, [5, 6]), data, [5, 6])
    rows, acts = obs_mask[0].nonzero().flatten(), act_mask[0].nonzero().flatten()
    alone_data = {k: v[:1] for k, v in data.items()}
    alone_data["obs"], alone_data["actions"] = alone_data["obs"][..., rows], alone_data["actions"][..., acts]
    alone = train(_stacked(torch.ones(1, 6, dtype=torch.bool), torch.ones(1, 2, dtype=torch.bool), [5]), alone_data, [5])
    tol = dict(rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(both.pi_w[0][0][rows], alone.pi_w[0][0], **tol)
    torch.testing.assert_close(both.vf_w[0][0][rows], alone.vf_w[0][0], **tol)
    torch.testing.assert_close(both.mean_w[0][:, acts], alone.mean_w[0], **tol)
    torch.testing.assert_close(both.log_std[0][acts], alone.log_std[0], **tol)
    torch.testing.assert_close(both.value_w[0], alone.value_w[0], **tol)
    assert torch.all(both.pi_w[0][0][~obs_mask[0]] == 0)  # padded rows never move
    assert torch.all(both.mean_w[0][:, ~act_mask[0]] == 0) and both.log_std[0, 1] == 0

    other = {k: v.clone() for k, v in data.items()}
    other["returns"][1] += 100.0  # body 1 sees a very different batch
    moved = train(_stacked(obs_mask, act_mask, [5, 6]), other, [5, 6])
    for a, b in zip(both.parameters(), moved.parameters()):
        assert torch.equal(a[0], b[0])
    assert not torch.equal(both.value_b[1], moved.value_b[1])


def test_gradient_clip_per_body():
    """Each body's gradient is scaled by its own norm only (a body under the limit is untouched)."""
    p = torch.nn.Parameter(torch.zeros(3, 4))
    p.grad = torch.tensor([[3.0, 4.0, 0, 0], [0.1, 0, 0, 0], [0, 0, 0, 12.0]])
    norms = clip_grad_norm_per_body([p], 1.0)
    torch.testing.assert_close(norms, torch.tensor([5.0, 0.1, 12.0]))
    torch.testing.assert_close(p.grad.norm(dim=1), torch.tensor([1.0, 0.1, 1.0]), atol=1e-5, rtol=0)
    assert p.grad[1, 0] == pytest.approx(0.1)


@pytest.fixture(scope="module")
def pair_run():
    seeds = body_seeds(7, 2)
    tr = PPOTrainer("Walker-v0", [BIG, SMALL], TINY, seed=7, device="cpu")
    assert tr.seeds == seeds
    return tr, tr.learn()


def test_mixed_batch_equals_bodies_alone(pair_run):
    """Two different bodies trained in one batch end with the weights, learning curve and
    evaluation each gets trained alone with its own seed stream."""
    tr, res = pair_run
    assert res.num_envs == 4 and res.timesteps == 48
    for b, body in enumerate((BIG, SMALL)):
        alone = PPOTrainer("Walker-v0", [body], TINY, seed=7, device="cpu", seeds=[tr.seeds[b]])
        solo = alone.learn()
        obs, acts = tr.policy.obs_mask[b], tr.policy.act_mask[b]
        tol = dict(rtol=1e-6, atol=1e-8)
        torch.testing.assert_close(tr.policy.pi_w[0][b][obs], alone.policy.pi_w[0][0][alone.policy.obs_mask[0]], **tol)
        torch.testing.assert_close(tr.policy.mean_w[b][:, acts], alone.policy.mean_w[0], **tol)
        torch.testing.assert_close(tr.policy.value_b[b], alone.policy.value_b[0], **tol)
        np.testing.assert_allclose(res.eval_return[b], solo.eval_return[0], rtol=1e-6)
        mine = res.history[res.history.body == b].reset_index(drop=True)
        np.testing.assert_allclose(mine.value_loss, solo.history.value_loss, rtol=1e-6)
        assert list(mine.episodes) == list(solo.history.episodes)
    assert (res.history.episodes > 0).any()  # episodes ended and were autoreset inside the run


def test_resume_is_exact(pair_run, tmp_path):
    """Stopped after every update, checkpointed, rebuilt from the checkpoint in a new trainer:
    the same weights, Adam state, history and evaluations as the uninterrupted run, bit for bit."""
    tr, res = pair_run
    state = None
    resumed = None
    log_lengths = []
    while resumed is None or not resumed.done():
        resumed = PPOTrainer("Walker-v0", [BIG, SMALL], TINY, seed=7, device="cpu")
        if state is not None:
            path = tmp_path / "ckpt.pt"
            torch.save(state, path)
            resumed.load_state_dict(torch.load(path, weights_only=False))
        resumed.step()
        state = resumed.state_dict()
        log_lengths.append(len(state["action_log"]))
    # the replay starts where every environment last restarted together (5-step episodes + 1
    # autoreset step: at most 6 steps back), not at the start of the run
    assert 0 < max(log_lengths) <= 6
    for (name, a), b in zip(tr.policy.state_dict().items(), resumed.policy.state_dict().values()):
        assert torch.equal(a, b), name
    for a, b in zip(tr.optimizer.state_dict()["state"].values(), resumed.optimizer.state_dict()["state"].values()):
        assert torch.equal(a["exp_avg_sq"], b["exp_avg_sq"])
    out = resumed.result()
    np.testing.assert_array_equal(out.eval_return, res.eval_return)
    cols = ["body", "timesteps", "episodes", "episode_return", "policy_loss", "value_loss", "eval_return"]
    assert out.history[cols].equals(res.history[cols])


@pytest.mark.parametrize("centre", [True, False])
def test_mean_actions_start_at_the_centre_of_the_range_or_at_sb3s_zero(centre):
    """`centre_actions` (the tvox preset) starts every real actuator's mean at the middle of the
    action range, so the deterministic policy is not clipped at the low limit; without it (the
    evogym preset) the means start near SB3's 0. Padded actuators stay at 0 either way."""
    from dataclasses import replace

    cfg = replace(TINY, centre_actions=centre)
    trainer = PPOTrainer("Walker-v0", [BIG, SMALL], cfg, seed=0)
    try:
        with torch.no_grad():
            mean, _ = trainer.policy(trainer._obs)
        centre_value = float((trainer.low + trainer.high)[0] / 2)
        real = trainer.policy.act_mask[:, None, :].expand_as(mean)
        expected = centre_value if centre else 0.0
        assert torch.allclose(mean[real], torch.full_like(mean[real], expected), atol=0.05)
        assert (mean[~real] == 0).all()
    finally:
        trainer.close()


@pytest.mark.parametrize("every_s, expected", [(0.0, [1, 2, 3]), (1e9, [3])])
@pytest.mark.parametrize("ends_by", ["stop", "finish"])
def test_checkpoints_follow_their_interval_and_always_close_a_run(every_s, expected, ends_by):
    """`learn` checkpoints after every update with interval 0, and with an interval longer than
    the run only once: after the last update, whether `should_stop` ends the run (a stop loses
    no update) or the timesteps run out (a rerun finds the job finished)."""
    from dataclasses import replace

    total = 10_000 if ends_by == "stop" else 3 * TINY.rollout_size
    trainer = PPOTrainer("Walker-v0", [BIG], replace(TINY, total_timesteps=total), seed=0, device="cpu")
    try:
        saved = []
        trainer.learn(should_stop=lambda: ends_by == "stop" and trainer.updates >= 3,
                      checkpoint=lambda state: saved.append(state), checkpoint_every_s=every_s)
        assert [s["updates"] for s in saved] == expected
        assert trainer.updates == 3 and trainer.done() == (ends_by == "finish")
    finally:
        trainer.close()
