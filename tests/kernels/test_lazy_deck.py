"""The lazy deck: bridge spans no robot is near follow one shared trajectory, bit for bit."""
import numpy as np
import pytest
import torch

from taichi_vox.controllers import get_controller
from taichi_vox.envs import get_world
from taichi_vox.evaluation import _prepare, episode_result, shared_deck
from taichi_vox.kernels.layout import CELL, INSTANCE, WORLD_COUNT, group_table_offsets
from taichi_vox.kernels.batch import pack_terrain

BODIES = [
    np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]]),
    np.array([[1, 3, 2], [4, 0, 3], [3, 1, 4]]),
    np.array([[3, 3], [3, 3]]),
    np.array([[4], [4], [1]]),
    np.array([[4, 4, 4, 4, 4, 4, 4], [3, 0, 0, 0, 0, 0, 3], [3, 0, 0, 0, 0, 0, 3]]),
]
ALL_GROUPS = (1 << 6) - 1


def run(bodies, lazy, steps, controller="fixed", weights=None, origin=None, record=False):
    sim, plan = _prepare(bodies, "bridge", controller, steps, "cpu", "f64", origin, weights, record,
                         lazy_deck=lazy)
    sim.run(steps, plan)
    return sim, episode_result(sim)


def assert_same(a, b):
    (sim_a, res_a), (sim_b, res_b) = a, b
    np.testing.assert_array_equal(res_a.com, res_b.com)
    np.testing.assert_array_equal(res_a.steps, res_b.steps)
    np.testing.assert_array_equal(sim_a.positions(), sim_b.positions())


def test_bridge_deck_splits_into_its_six_spans():
    world = get_world("bridge")
    t = pack_terrain(world, 0)
    assert t.n_groups == 6
    groups = t.group_slices()
    dyn = t.dynamic
    seen = np.concatenate([dyn[p] for p, _, _ in groups])
    assert sorted(seen) == sorted(dyn) and len(set(seen)) == len(seen)  # a partition
    for k, (ordinals, edges, cells) in enumerate(groups):
        assert (t.point_group[dyn[ordinals]] == k).all()
        assert (t.point_group[t.edge[edges]] == k).all()  # an edge never joins two groups
        assert (t.cell[cells, CELL.group] == k).all()
        # a span lies between two pillars
        x = world.terrain.positions[dyn[ordinals], 0]
        assert x.max() - x.min() < 1.8
    _, _, _, cl = group_table_offsets(t.n_groups)
    static = t.groups[cl + t.groups[cl - 1]:]
    assert len(static) == t.groups[1] and (t.cell[static, CELL.group] == -1).all()
    x0 = world.terrain.positions[world.terrain.cell_corners[static]][:, :, 0].min(axis=1)
    assert (np.diff(x0) >= 0).all()  # sorted for the kernel's binary search


def test_untouched_deck_has_no_contact_between_spans():
    deck = shared_deck(get_world("bridge"), "f64", "cpu", 500)
    assert deck is not None
    assert deck.state.shape == (501, 3, int(pack_terrain(get_world("bridge"), 0).count[WORLD_COUNT.dynamic_points]), 2)
    assert np.isfinite(deck.boxes).all()
    assert (deck.boxes[:, :, 4] <= deck.boxes[:, :, 0]).all()  # activation box contains the cells' box
    assert shared_deck(get_world("walker"), "f64", "cpu", 500) is None  # nothing deforms


def test_lazy_deck_is_bit_identical_to_the_whole_deck():
    lazy = run(BODIES, True, 60)
    eager = run(BODIES, False, 60)
    assert_same(lazy, eager)
    active = lazy[0].istate[:, INSTANCE.active_groups]
    assert (active != ALL_GROUPS).all()  # far spans stayed on the shared trajectory
    assert lazy[0].eager_reruns == 0
    assert (eager[0].istate[:, INSTANCE.active_groups] == ALL_GROUPS).all()


def test_lazy_deck_with_modular_controller_and_recorded_decisions():
    spec = get_controller("modular")
    w = spec.init_weights(len(BODIES), torch.Generator().manual_seed(3)) * 4
    lazy = run(BODIES, True, 30, "modular", w, record=True)
    eager = run(BODIES, False, 30, "modular", w, record=True)
    assert_same(lazy, eager)
    np.testing.assert_array_equal(lazy[1].observations, eager[1].observations)
    np.testing.assert_array_equal(lazy[1].actions, eager[1].actions)


@pytest.mark.parametrize("controller", ["fixed", "open-loop"])
def test_robot_falling_faster_than_foreseen_is_rerun_with_the_whole_deck(controller):
    # dropped from 4 units above a far span, the robot moves more than the activation margin
    # in one env step and meets the span's cells before the span was taken over (two robots:
    # the re-run takes a sub-batch, with its controller's rows)
    body = np.array([[1, 3, 1], [1, 1, 1]])
    ctrl = controller
    if controller == "open-loop":
        ctrl = np.linspace(0.7, 1.5, 2 * 200).reshape(2, 200, 1)
    results = []
    for lazy in (True, False):
        sim, plan = _prepare([body, body], "bridge", ctrl, 200, "cpu", "f64", (34, 42), None, False,
                             lazy_deck=lazy)
        sim.run(200, plan)
        results.append((sim, episode_result(sim)))
    assert results[0][0].eager_reruns == 2  # both fell from the height
    assert_same(*results)
    assert results[0][1].com[0, -1, 1] < 1.0  # it did land on the bridge


@pytest.mark.parametrize("origin", [(34, 30), (2, 5)])
def test_lazy_deck_when_nothing_goes_wrong_needs_no_rerun(origin):
    body = np.array([[1, 3, 1], [1, 1, 1]])
    lazy = run([body], True, 120, origin=origin)
    assert lazy[0].eager_reruns == 0
    assert_same(lazy, run([body], False, 120, origin=origin))
