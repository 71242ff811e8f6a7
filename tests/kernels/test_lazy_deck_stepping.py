"""The lazy deck behind the stepping API (gymnasium's VectorEnv): every call's observations,
rewards, flags, object read-back and points equal the whole deck's, bit for bit, also when a
robot reaches a group faster than foreseen (the instance is replayed from its reset)."""
import numpy as np
import pytest

from taichi_vox.envs import get_world
from taichi_vox.evaluation import scoring_task
from taichi_vox.kernels.layout import INSTANCE
from taichi_vox.kernels.simulation import BatchSimulation

BODIES = [
    np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]]),
    np.array([[1, 3, 2], [4, 0, 3], [3, 1, 4]]),
]

DROPPED = np.array([[1, 3, 1], [1, 1, 1]])


def stepped(task, lazy, steps, origin=None, resets=()):
    world = get_world(task)
    bodies = BODIES if origin is None else [DROPPED, DROPPED]
    sim = BatchSimulation.from_bodies(bodies, world, robot_origin=origin, lazy_deck=lazy)
    rules = scoring_task(task) if task in ("Climber-v1", "Traverser-v0") else None
    sim.start(steps, readback=True, task=rules)
    rng = np.random.default_rng(0)
    rows = []
    for s in range(steps):
        reset = np.array([s in resets, False])
        sim.step(rng.uniform(0.6, 1.6, size=(2, sim._actions.shape[2])), reset=reset)
        rows.append((np.array(sim.step_out, copy=True), sim.object_state(), sim.istate[:, INSTANCE.t].copy(),
                     sim.positions()))
    return sim, rows


@pytest.mark.parametrize("task, steps, origin, resets", [
    ("Traverser-v0", 25, None, (12,)),
    ("bridge", 160, (34, 42), (150,)),  # dropped onto a far span: reaches it faster than foreseen
])
def test_stepping_with_a_lazy_deck_equals_the_whole_deck(task, steps, origin, resets):
    lazy, rows_l = stepped(task, True, steps, origin, resets)
    eager, rows_e = stepped(task, False, steps, origin, resets)
    assert lazy.deck_mode == 1
    if origin is not None:
        assert lazy.eager_reruns > 0
    for (out_l, obj_l, t_l, pos_l), (out_e, obj_e, t_e, pos_e) in zip(rows_l, rows_e):
        np.testing.assert_array_equal(out_l, out_e)
        np.testing.assert_array_equal(obj_l, obj_e)
        np.testing.assert_array_equal(t_l, t_e)
        np.testing.assert_array_equal(pos_l, pos_e)
