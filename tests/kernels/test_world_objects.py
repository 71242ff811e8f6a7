"""Worlds with several objects: movable rigid and soft objects, fixed cells, object contact,
and the per-object read-back (spec sections 1, 3, 4 and 7)."""
import numpy as np
import pytest

from reference.tasks.sensing import orientation

import taichi_vox as tv
from taichi_vox.envs.voxel_object import build_voxel_object
from taichi_vox.envs.worlds import make_world
from taichi_vox.evaluation import rollout_points, simulate
from taichi_vox.kernels.layout import POINT, READBACK, ROBOT_COUNT

GROUND = build_voxel_object(np.full((1, 40), 5), (0, 0))
ONE_VOXEL = np.array([[3]])
BOX = np.array([[1, 1], [1, 1]])


def world_with(*objects, robot_origin=(1, 1)):
    return make_world("test", [("ground", GROUND)] + [(n, build_voxel_object(g, xy)) for n, g, xy in objects],
                      robot_origin)


def object_index(world, name):
    return 1 + world.object_names.index(name)  # read-back row 0 is the robot


def test_world_objects_are_simulated_in_evogym_order():
    w = world_with(("zeta", BOX, (30, 1)), ("alpha", BOX, (20, 1)))
    assert w.object_names == ("alpha", "ground", "zeta")
    assert w.point_ranges[0] == (0, 9)
    np.testing.assert_array_equal(w.terrain.positions[w.object_points("zeta")],
                                  build_voxel_object(BOX, (30, 1)).positions)


def test_world_objects_with_actuators_or_duplicate_names_are_refused():
    with pytest.raises(ValueError, match="actuator"):
        world_with(("motor", np.array([[3, 1]]), (20, 1)))
    with pytest.raises(ValueError, match="duplicate"):
        make_world("w", [("a", GROUND), ("a", build_voxel_object(BOX, (5, 5)))], (1, 1))
    with pytest.raises(ValueError, match="reserved"):
        make_world("w", [("robot", GROUND)], (1, 1))


def test_box_at_rest_on_the_ground_stays_put():
    w = world_with(("box", BOX, (20, 1)))
    r = rollout_points([ONE_VOXEL], w, np.full((1, 300, 1), 1.0))
    com = r.objects[0, :, object_index(w, "box"), :2]
    # the initial contact offset gives the same small settling bounce EvoGym's robots show
    assert np.abs(com - com[0]).max() < 0.02
    assert np.abs(com[-50:] - com[-1]).max() < 0.002  # at rest again


def test_soft_box_dropped_on_the_ground_bounces_and_settles():
    w = world_with(("soft", np.full((2, 2), 2), (20, 6)))
    r = rollout_points([ONE_VOXEL], w, np.full((1, 300, 1), 1.0))
    k = object_index(w, "soft")
    y, vy = r.objects[0, :, k, 1], r.objects[0, :, k, 3]
    assert y[0] == pytest.approx(0.7)
    hit = int(np.argmax(vy < -5))  # falling fast ...
    assert (vy[hit:hit + 60] > 0.2).any()  # ... then thrown back up by the ground
    assert np.abs(y[-50:] - 0.2).max() < 0.005  # resting on the ground top (y = 0.1)
    assert not r.unstable[0]


def test_robot_pushing_a_box_moves_it_and_fixed_cells_never_move():
    w = world_with(("box", BOX, (4, 1)), ("peg", np.array([[5, 5]]), (30, 3)))
    robot = np.array([[3, 3, 3]])  # touches the box; expanding horizontally pushes it right
    pushed = rollout_points([robot], w, np.full((1, 200, 3), 1.6))
    still = rollout_points([robot], w, np.full((1, 200, 3), 1.0))
    k = object_index(w, "box")
    dx_pushed = pushed.objects[0, -1, k, 0] - pushed.objects[0, 0, k, 0]
    dx_still = still.objects[0, -1, k, 0] - still.objects[0, 0, k, 0]
    assert dx_pushed > 0.1 and abs(dx_still) < 0.01
    for name in ("ground", "peg"):
        pts = pushed.points[name][0]
        np.testing.assert_array_equal(pts, np.broadcast_to(pts[0], pts.shape))


def test_contact_between_objects_does_not_depend_on_their_names():
    """A soft box dropped on a rigid one: renaming them swaps their simulation order (which
    object's cells come first in each pair), not the physics. Both directions of every pair
    are tested, so the upper box comes to rest on the lower one either way. (Grid-aligned
    corners meeting flush make the landing itself sensitive to rounding, as in EvoGym, so
    the runs agree exactly only until the boxes touch.)"""
    top, bottom = np.full((2, 2), 2), BOX

    def run(name_top, name_bottom):
        w = world_with((name_top, top, (20, 5)), (name_bottom, bottom, (20, 1)))
        r = rollout_points([ONE_VOXEL], w, np.full((1, 200, 1), 1.0))
        return r.points[name_top][0], r.points[name_bottom][0]

    a_top, a_bottom = run("a", "b")
    b_top, b_bottom = run("b", "a")
    np.testing.assert_allclose(a_top[:15], b_top[:15], atol=1e-12)  # falling, not yet touching
    for upper, lower in ((a_top, a_bottom), (b_top, b_bottom)):
        assert upper[-1, :, 1].min() == pytest.approx(0.3, abs=0.01)  # resting on the lower box's top
        assert lower[-1, :, 1].min() == pytest.approx(0.1, abs=0.01)  # which rests on the ground


def test_read_back_matches_numpy_from_the_points():
    w = world_with(("box", BOX, (20, 3)), ("soft", np.full((2, 3), 2), (10, 2)))
    rng = np.random.default_rng(3)
    bodies = [np.array([[3, 3], [4, 4]]), np.array([[1, 3, 2]])]
    r = rollout_points(bodies, w, rng.uniform(0.6, 1.6, size=(2, 40, 4)))
    names = ("robot",) + w.object_names
    for i in range(2):
        for k, name in enumerate(names):
            pts = r.points[name][i]
            pts = pts[:, ~np.isnan(pts[0, :, 0])]
            com = np.cumsum(pts, axis=1)[:, -1] / pts.shape[1]
            np.testing.assert_allclose(r.objects[i, :, k, :2], com, atol=1e-12)
            for t in (0, 17, 40):
                # a point whose offset has not turned has a dot product of 1 up to rounding,
                # which EvoGym's clamp maps to 0 or to acos(0.99999) = 0.0045 (and the sum of
                # crosses near 0 to either side of 2 pi): compare on the circle, within that
                diff = abs(r.objects[i, t, k, READBACK.orientation] - numpy_orientation(pts[0], pts[t]))
                assert min(diff, 2 * 3.1415926 - diff) < 5e-3
    # velocities: the mean of the points' RK4 velocities after the last step
    sim = r.simulation
    vel = sim.pstate_array()[:, POINT.vel]
    for k, (lo, hi) in enumerate([(0, None)] + [(sim.batch.pos0.shape[1] + a, sim.batch.pos0.shape[1] + b)
                                               for a, b in w.point_ranges]):
        for i in range(2):
            stop = sim.batch.count[i, ROBOT_COUNT.points] if k == 0 else hi
            np.testing.assert_allclose(r.objects[i, -1, k, 2:4], vel[i, lo:stop].mean(axis=0), atol=1e-12)


def numpy_orientation(p0: np.ndarray, p: np.ndarray) -> float:
    """EvoGym's orientation estimate by the NumPy reference (Environment.cpp's, checked against
    EvoGym's recorded states): COMs in Eigen's summation order, no reflection when a point sits
    exactly at its COM (EvoGym's unit vector is NaN there)."""
    return float(orientation(p[None], p0[None])[0])


def test_one_world_per_batch():
    """A batch shares its world's static terrain: instances in different worlds are separate
    batches, and asking for several at once is an error, not a silent mix."""
    with pytest.raises(ValueError):
        tv.evaluate([ONE_VOXEL], env=["walker", "bridge"], steps=5, arch="cpu")


def test_a_missing_connection_splits_the_body_there():
    """Cells 0 and 1 (the top row) are not connected: their common side is two coincident
    sides with their own points, and actuation opens the slit (spec section 1)."""
    from taichi_vox.envs.voxel_object import full_connections

    body = np.array([[3, 3], [3, 3]])
    full = full_connections(body)
    cut = full[:, [not ({int(a), int(b)} == {0, 1}) for a, b in full.T]]
    split = build_voxel_object(body, (20, 1), connections=cut)
    pos0 = split.positions
    twins = [(i, j) for i in range(len(pos0)) for j in range(i + 1, len(pos0)) if np.array_equal(pos0[i], pos0[j])]
    # the top-middle corner, and (through EvoGym's corner-candidate order) the centre, doubled
    assert len(twins) == 2 and build_voxel_object(body, (20, 1)).n_points == len(pos0) - len(twins)
    w = world_with(robot_origin=(20, 1))
    acts = np.tile(np.array([[1.6, 0.6, 1.6, 0.6]]), (1, 40, 1))
    r = rollout_points([body], w, acts, connections=[cut])
    i, j = twins[0]
    gap = np.linalg.norm(r.points["robot"][0, :, i] - r.points["robot"][0, :, j], axis=1)
    assert gap[0] == 0 and gap.max() > 1e-3
    whole = rollout_points([body], w, acts)
    assert not np.allclose(whole.points["robot"][0, -1].mean(axis=0), r.points["robot"][0, -1].mean(axis=0))
    # the public API takes the same connection lists
    res = tv.evaluate([body, body], env="walker", steps=20, arch="cpu", connections=[cut, None])
    assert res.steps.tolist() == [20, 20] and res.fitness[0] != res.fitness[1]
