"""Task placements of EvoGym 2.0.0's 32 baseline tasks (spec section 7)."""
import random

import numpy as np
import pytest

from taichi_vox.envs.task_worlds import (
    CATCHER_DEFAULT_OFFSETS, ROBOT_NAME, TASK_IDS, catcher_objects, draw_catcher_offsets, task_info, task_world,
)

EXAMPLE = np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]])

# evogym.BASELINE_ENV_NAMES, 2.0.0
BASELINE_ENV_NAMES = (
    "Walker-v0", "BridgeWalker-v0", "BidirectionalWalker-v0", "Carrier-v0", "Carrier-v1", "Pusher-v0",
    "Pusher-v1", "Thrower-v0", "Catcher-v0", "BeamToppler-v0", "BeamSlider-v0", "Lifter-v0", "Climber-v0",
    "Climber-v1", "Climber-v2", "UpStepper-v0", "DownStepper-v0", "ObstacleTraverser-v0",
    "ObstacleTraverser-v1", "Hurdler-v0", "PlatformJumper-v0", "GapJumper-v0", "Traverser-v0",
    "CaveCrawler-v0", "AreaMaximizer-v0", "AreaMinimizer-v0", "WingspanMazimizer-v0", "HeightMaximizer-v0",
    "Flipper-v0", "Jumper-v0", "Balancer-v0", "Balancer-v1",
)

# Total points of each task world with the example body, as EvoGym 2.0.0 reports them
# (`sim.pos_at_time(0).shape[1]`; every object's positions also matched bit for bit).
EVOGYM_TOTAL_POINTS = {
    "Walker-v0": 238, "BridgeWalker-v0": 356, "BidirectionalWalker-v0": 178, "Carrier-v0": 250,
    "Carrier-v1": 183, "Pusher-v0": 250, "Pusher-v1": 250, "Thrower-v0": 270, "Catcher-v0": 274,
    "BeamToppler-v0": 235, "BeamSlider-v0": 255, "Lifter-v0": 82, "Climber-v0": 416, "Climber-v1": 336,
    "Climber-v2": 304, "UpStepper-v0": 194, "DownStepper-v0": 206, "ObstacleTraverser-v0": 241,
    "ObstacleTraverser-v1": 326, "Hurdler-v0": 212, "PlatformJumper-v0": 210, "GapJumper-v0": 166,
    "Traverser-v0": 494, "CaveCrawler-v0": 370, "AreaMaximizer-v0": 132, "AreaMinimizer-v0": 132,
    "WingspanMazimizer-v0": 132, "HeightMaximizer-v0": 132, "Flipper-v0": 178, "Jumper-v0": 186,
    "Balancer-v0": 118, "Balancer-v1": 120,
}


def test_task_ids_follow_evogym():
    assert TASK_IDS == BASELINE_ENV_NAMES


@pytest.mark.parametrize("task_id", TASK_IDS)
def test_every_task_world_builds(task_id):
    world, origin = task_world(task_id, body=EXAMPLE)  # add_object refuses any overlap
    robot = world.object(ROBOT_NAME)
    assert robot.origin == origin == task_info(task_id).robot_origin
    order = world.simulation_order()
    assert order[0].name == ROBOT_NAME and not any(s.is_robot for s in order[1:])
    assert sum(s.build().n_points for s in world.objects) == EVOGYM_TOTAL_POINTS[task_id]


def test_world_without_body_leaves_the_robot_to_the_caller():
    world, origin = task_world("Walker-v0")
    assert world.names == ("ground",) and origin == (1, 1) and world.name == "Walker-v0"
    world.add_from_array(ROBOT_NAME, EXAMPLE, *origin)


def test_traverser_blocks():
    world, _ = task_world("Traverser-v0", body=EXAMPLE)
    blocks = [n for n in world.names if n.startswith("block_")]
    assert blocks == [f"block_{i}" for i in range(27)]
    assert world.names[:2] == ("ground", ROBOT_NAME)  # EvoGym's insertion order
    assert world.object("block_10").grid.shape == (1, 1) and world.object("block_10").origin == (26, 4)
    assert world.object("block_26").origin == (44, 7) and world.object("block_26").grid.shape == (2, 2)


def test_catcher_objects_follow_the_offsets():
    world, _ = task_world("Catcher-v0", body=EXAMPLE, catcher_offsets=(-6, 5))
    assert world.names == ("ground", ROBOT_NAME, "package", "peg1", "peg2")
    assert world.object("package").origin == (15, 46)
    assert world.object("peg1").origin == (11, 44) and world.object("peg2").origin == (13, 30)
    default, _ = task_world("Catcher-v0")
    assert CATCHER_DEFAULT_OFFSETS == (0, 0) and default.object("package").origin == (21, 41)
    with pytest.raises(ValueError, match="outside EvoGym's ranges"):
        catcher_objects((5, 0))


def test_catcher_draws_match_evogym():
    # EvoGym after random.seed(7) / random.seed(8) placed the package at offsets (-1, 1) / (-3, 2)
    assert draw_catcher_offsets(random.Random(7)) == (-1, 1)
    assert draw_catcher_offsets(random.Random(8)) == (-3, 2)
    rng = np.random.default_rng(0)
    draws = {draw_catcher_offsets(rng) for _ in range(2000)}
    assert {dx for dx, _ in draws} == set(range(-6, 5)) and {dy for _, dy in draws} == set(range(6))
    with pytest.raises(TypeError):
        draw_catcher_offsets(0)


def test_episode_limits():
    limits = {t: task_info(t).max_episode_steps for t in TASK_IDS}
    assert limits["Walker-v0"] == limits["BridgeWalker-v0"] == 500
    assert limits["Lifter-v0"] == limits["Thrower-v0"] == 300 and limits["Catcher-v0"] == 400
    assert limits["CaveCrawler-v0"] == limits["Traverser-v0"] + 400 == 1000


def test_unknown_task_lists_valid_ids():
    with pytest.raises(ValueError, match="unknown task 'Walker-v9'; valid ids: Walker-v0, BridgeWalker-v0"):
        task_world("Walker-v9")
