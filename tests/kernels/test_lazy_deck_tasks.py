"""The lazy deck under read-back and task scoring: every reward, episode length and object
read-back equals the whole deck's, bit for bit. Traverser-v0's stacked blocks touch each other,
so its deck is recorded with them merged."""
import numpy as np
import pytest

from taichi_vox.envs import get_world
from taichi_vox.evaluation import _prepare, episode_result, scoring_task
from taichi_vox.kernels.batch import pack_terrain
from taichi_vox.kernels.layout import INSTANCE, WORLD_COUNT
from taichi_vox.kernels.simulation import shared_deck

BODIES = [
    np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]]),
    np.array([[1, 3, 2], [4, 0, 3], [3, 1, 4]]),
    np.array([[4, 4, 4], [3, 0, 3], [3, 0, 3]]),
]


def scored(task, lazy, steps):
    sim, plan = _prepare(BODIES, task, "fixed", steps, "cpu", "f64", None, None, False, lazy_deck=lazy)
    sim.run(steps, plan, task=scoring_task(task))
    return sim, episode_result(sim)


@pytest.mark.parametrize("task", ["Climber-v1", "BeamSlider-v0"])
def test_scored_episodes_with_a_lazy_deck_equal_the_whole_deck(task):
    (lazy, res_l), (eager, res_e) = scored(task, True, 60), scored(task, False, 60)
    assert lazy.deck_mode == 1 and eager.deck_mode == 0
    np.testing.assert_array_equal(lazy.episode_return, eager.episode_return)
    np.testing.assert_array_equal(res_l.fitness, res_e.fitness)
    np.testing.assert_array_equal(lazy.object_state(), eager.object_state())
    np.testing.assert_array_equal(lazy.positions(), eager.positions())
    np.testing.assert_array_equal(lazy.istate[:, INSTANCE.t], eager.istate[:, INSTANCE.t])


def test_touching_groups_are_merged_for_the_shared_deck():
    world = get_world("Traverser-v0")
    plain = pack_terrain(world, 0)
    assert plain.n_groups == 27  # one per block
    deck = shared_deck(world, "f64", "cpu", 500)
    assert deck is not None and deck.coupled  # the blocks rest on each other
    merged = pack_terrain(world, 0, deck.coupled)
    assert merged.n_groups < plain.n_groups
    assert deck.state.shape[2] == int(merged.count[WORLD_COUNT.dynamic_points])
    # the same points move, only grouped differently; a merged group is a union of plain ones
    assert sorted(merged.dynamic) == sorted(plain.dynamic)
    dyn = plain.point_group >= 0
    for g in range(plain.n_groups):
        assert len(set(merged.point_group[plain.point_group == g])) == 1
    assert (merged.point_group[dyn] >= 0).all()
