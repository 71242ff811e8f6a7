"""An env step launched in parts (what a loop-capped Vulkan device gets: `devices.loop_capped`)
gives the whole step's results bit for bit, here on the CPU: parts of a few substeps, and a
part that reports it did not run whole, which is undone and retried in smaller parts."""
import numpy as np
import pytest

import taichi_vox.kernels.buffers as buffers
from taichi_vox.evaluation import _prepare, episode_result
from taichi_vox.kernels.layout import INSTANCE

BODIES = [
    np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]]),
    np.array([[1, 3, 2], [4, 0, 3], [3, 1, 4]]),
    np.array([[4, 4, 4], [3, 0, 3]]),
]
STEPS = 25


def run(env: str, controller: str = "fixed", capped: bool = False, parts: int = 30, lose: frozenset = frozenset(),
        monkeypatch=None):
    """Evaluate BODIES for STEPS steps; `capped`: launch steps in parts of `parts` substeps; with
    `lose`, the launches of those numbers report that they did not run whole (as if a loop had been cut)."""
    weights = None
    if controller == "modular":
        from taichi_vox.controllers import get_controller

        weights = np.random.default_rng(3).normal(0, 0.5, (len(BODIES), get_controller("modular").n_params))
    sim, plan = _prepare(BODIES, env, controller, STEPS, "cpu", "f64", None, weights, False, lazy_deck=not capped)
    if capped:
        monkeypatch.setattr(buffers, "loop_capped", lambda arch: True)
        sim.substeps_per_launch = parts
        if lose:
            launches = {"n": 0}
            kernel = sim.__class__._call

            def lossy_call(self, reset, n_steps):
                real = self.advance_kernel

                def advance(*args):
                    real(*args)
                    launches["n"] += 1
                    if n_steps and launches["n"] in lose:
                        self.istate[0, INSTANCE.launch_whole] = 0  # as if a loop had been cut short
                self.advance_kernel = advance
                try:
                    kernel(self, reset, n_steps)
                finally:
                    self.advance_kernel = real

            monkeypatch.setattr(sim.__class__, "_call", lossy_call)
    sim.run(STEPS, plan, chunk=1)
    return sim, episode_result(sim)


@pytest.mark.parametrize("env,controller", [("walker", "modular"), ("bridge", "fixed")])
def test_parts_of_a_step_equal_the_whole_step(monkeypatch, env, controller):
    whole_sim, whole = run(env, controller)
    part_sim, parts = run(env, controller, capped=True, parts=7, monkeypatch=monkeypatch)
    np.testing.assert_array_equal(parts.com, whole.com)
    np.testing.assert_array_equal(parts.steps, whole.steps)
    np.testing.assert_array_equal(part_sim.positions(), whole_sim.positions())
    assert part_sim.substeps_per_launch == 7


def test_a_part_that_did_not_run_whole_is_undone_and_split(monkeypatch):
    _, whole = run("walker")
    sim, parts = run("walker", capped=True, parts=30, lose=frozenset({3, 4, 10}), monkeypatch=monkeypatch)
    np.testing.assert_array_equal(parts.com, whole.com)
    np.testing.assert_array_equal(parts.steps, whole.steps)
    assert sim.substeps_per_launch == 3  # halved at each lost launch: 30, 15, 7, 3
