"""The work the CPU-against-GPU-backend tests compare, run on one arch and saved to an .npz.

Run as a child process (`python gpu_backend_probe.py ARCH OUT.npz CASES [STEPS]`; STEPS: every
evaluate case's episode length, 100 for the full comparison): a Taichi runtime is one per
process, so the Vulkan run does not re-initialise the test session's CPU runtime."""
from __future__ import annotations

import sys

import numpy as np
import torch

WORK_BODIES = 9  # the biped and 8 sampled bodies
STEPS = 100
# The bridge on lavapipe launches an env step in about five parts of ~0.45 s each (its loop cap,
# docs/concepts/determinism.md): CI compares 20 steps of it; 100 are compared by hand (STEPS argument).
BRIDGE_STEPS = 20
GYM_STEPS = 40


def bodies():
    from taichi_vox.envs.body_utils import sample_robot

    biped = np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]])
    rng = np.random.default_rng(11)  # sample_robot draws from Python's `random` unless given a Generator
    return [biped] + [sample_robot((5, 5), rng=rng)[0] for _ in range(WORK_BODIES - 1)]


def modular_weights(n: int) -> torch.Tensor:
    from taichi_vox.controllers.spec import get_controller

    g = torch.Generator().manual_seed(1)
    return torch.randn(n, get_controller("modular").n_params, generator=g, dtype=torch.float64) * 0.5


def evaluate_work(arch: str, precision: str, env: str, controller: str, steps: int) -> dict:
    from taichi_vox.evaluation import evaluate

    body_list = bodies()
    weights = modular_weights(len(body_list)) if controller == "modular" else None
    r = evaluate(body_list, env=env, controller=controller, steps=steps, arch=arch, precision=precision,
                 weights=weights)
    return {"fitness": np.asarray(r.fitness, np.float64), "steps": np.asarray(r.steps)}


def gym_work(arch: str, task: str) -> np.ndarray:
    """Observations, rewards and flags of 3 envs over GYM_STEPS seeded random steps (f64)."""
    import gymnasium as gym

    import taichi_vox  # noqa: F401 (registers the ids)

    env = gym.make_vec(f"taichi_vox/{task}", num_envs=3, body=bodies()[0], arch=arch, precision="f64")
    try:
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        rows = []
        for _ in range(GYM_STEPS):
            obs, rew, term, trunc, _ = env.step(rng.uniform(0.6, 1.6, size=env.action_space.shape))
            rows.append(np.concatenate([obs, rew[:, None], term[:, None], trunc[:, None]], axis=1))
        return np.stack(rows)
    finally:
        env.close()


CASES = {  # name -> (precision, env, controller, steps)
    "walker-fixed-f64": ("f64", "walker", "fixed", STEPS),
    "walker-fixed-f32": ("f32", "walker", "fixed", STEPS),
    "walker-modular-f64": ("f64", "walker", "modular", STEPS),
    "bridge-fixed-f64": ("f64", "bridge", "fixed", BRIDGE_STEPS),
    "bridge-modular-f64": ("f64", "bridge", "modular", BRIDGE_STEPS),
}
# one task of each family: walking, carrying, pushing, climbing, balancing, jumping, stepping, shape
GYM_TASKS = ("Walker-v0", "Carrier-v0", "Pusher-v0", "Climber-v0", "Balancer-v0", "Jumper-v0", "UpStepper-v0",
             "AreaMaximizer-v0")


def main(arch: str, out: str, cases: list[str], steps: int | None = None) -> None:
    saved = {}
    for name in cases:
        if name in GYM_TASKS:
            saved[name] = gym_work(arch, name)
        else:
            precision, env, controller, case_steps = CASES[name]
            res = evaluate_work(arch, precision, env, controller, steps or case_steps)
            saved[name + ":fitness"], saved[name + ":steps"] = res["fitness"], res["steps"]
    np.savez(out, **saved)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3].split(","), int(sys.argv[4]) if len(sys.argv) > 4 else None)
